"""One-level TSP (OLT), local search improvement, and the default route.

- ``route_olt``: the dissertation's one-level TSP, Hoogeveen's free-end path on all chosen
  viewpoints as one group (4.4.2). Its blossom matching is O(n^3): minutes at 800 points.
- ``route_joint``: travel *time* in joint space, ``max_j |dq_j| / qdot_max_j`` between the IK
  branches the reach stage chose, routed like ``route_best``; then, along that fixed order, the
  branch (and camera roll) of every viewpoint is re-chosen by dynamic programming (Viterbi over
  the up to 16 options per viewpoint) to minimise the total joint travel time.
- ``route_best`` (the default): the best of TLT, OLT (only while it fits the budget) and a
  greedy-edge path, then 2-opt + Or-opt with neighbour lists and iterated local search on
  the best of them for the rest of the time budget (:func:`workbench.tsp.improve`).

Both use the cost options of :mod:`workbench.stages.route_tlt` (Euclidean or collision-aware).
With several setups in the cell every stage routes each setup's viewpoints on its own and
visits the setups in turn (:func:`workbench.setup_route.per_setup`).
"""

from __future__ import annotations

import time

import numpy as np

from .. import hookimpl
from ..api import Stage
from ..errors import InputError
from ..hoogeveen import hoogeveen_path
from ..params import Param
from ..tsp import greedy_edges, improve, path_length, tour_length
from ..model import Tour
from ..route import COST_PARAMS, TLT_PARAMS, make_tour, problem_from, two_level
from ..setup_route import per_setup

OLT_MAX_DEFAULT = 100

BEST_PARAMS = TLT_PARAMS + (
    Param("budget", "float", 0.0, unit="s", min=0.0, max=3600.0,
          help="Time for the route search; 0 = 0.85 s per 500 viewpoints (at least 0.2 s)."),
    Param("olt_max", "int", OLT_MAX_DEFAULT, min=0, max=100000,
          help="Largest problem for which OLT (O(n^3)) is also tried."),
    Param("neighbours", "int", 10, min=2, max=50, help="Neighbour-list length of the local search."),
    Param("seed", "int", 0, min=0, help="Seed of the local search's random kicks."),
    Param("search", "choice", "reproducible", choices=("reproducible", "timed"),
          help="reproducible: a fixed number of kicks (3 per viewpoint), the same route on any "
               "machine; timed: kick until the budget runs out (what bench/route.py measures)."),
)


KICKS_PER_POINT, KICKS_MAX = 3, 3000
"""Kicks of the reproducible local search: about the time budget's on this machine."""


def auto_budget(n: int, budget: float) -> float:
    """The time budget in seconds: ``budget`` if positive, else 0.85 s per 500 points (>= 0.2 s).

    The local search gets what the constructions left, but at least 60 % of the budget, and its
    first descent always completes; so the stage may overrun a tight budget a little.
    """
    return budget if budget > 0 else max(0.2, 0.85 * n / 500.0)


def best_route(cost: np.ndarray, points: np.ndarray, params: dict, progress=None, closed: bool = False
               ) -> tuple[np.ndarray, np.ndarray, str, dict]:
    """The default route over ``points : (n, d)``: constructions, then improvement.

    With ``closed`` the same for a closed tour (TSPLIB benchmarks). Returns (order, groups
    of the order entries, method, stats with every candidate's length and time and the TLT
    bound terms).
    """
    n = len(cost)
    t0 = time.perf_counter()
    length = tour_length if closed else path_length
    budget = auto_budget(n, params.get("budget", 0.0))
    euclid = params.get("cost", "euclidean") == "euclidean"
    k = params.get("neighbours", 10)
    tlt, groups, stats = two_level(cost, points, params.get("n_g", 0), params.get("n_p", 24),
                                   params.get("n_step", 10), params.get("t0", 0.0), params.get("dp_max", 12))
    cands = {"tlt": tlt}
    stats["candidates"] = {"tlt": {"length": length(tlt, cost), "seconds": time.perf_counter() - t0}}
    t1 = time.perf_counter()
    cands["greedy"] = greedy_edges(cost, k, points if euclid else None)
    stats["candidates"]["greedy"] = {"length": length(cands["greedy"], cost),
                                     "seconds": time.perf_counter() - t1}
    if n <= params.get("olt_max", OLT_MAX_DEFAULT):
        t1 = time.perf_counter()
        cands["olt"] = hoogeveen_path(cost)
        stats["candidates"]["olt"] = {"length": length(cands["olt"], cost),
                                      "seconds": time.perf_counter() - t1}
    start = min(cands, key=lambda c: length(cands[c], cost))
    left = max(budget - (time.perf_counter() - t0), 0.6 * budget)  # the search keeps most of it
    kicks = min(KICKS_MAX, KICKS_PER_POINT * n) if params.get("search", "timed") == "reproducible" else None
    order = improve(cands[start], cost, budget=left, k=k, seed=params.get("seed", 0),
                    points=points if euclid else None, progress=progress, closed=closed, kicks=kicks)
    stats["start"] = start
    stats["budget"] = budget
    stats["improved_length"] = length(order, cost)
    pos = {int(v): i for i, v in enumerate(tlt)}
    labels = groups[[pos[int(v)] for v in order]]
    return order, labels, f"{start}+improved", stats


def run_best(inputs, params, progress) -> Tour:
    return per_setup(_best, inputs, params, progress)


def _best(inputs, params, progress) -> Tour:
    prob = problem_from(inputs, params, progress)
    n = len(prob.ids)
    if params["n_p"] < 2:
        raise InputError(f"N_p must be at least 2 viewpoints per group, got {params['n_p']}", path="route.n_p")
    if n < 2:
        return make_tour(prob, np.arange(n), np.zeros(n, np.int64), "best", params)
    t0 = time.perf_counter()
    order, groups, method, stats = best_route(prob.cost, prob.points, params, progress)
    stats["seconds"] = time.perf_counter() - t0
    stats["initial_length"] = path_length(np.arange(n), prob.cost)
    return make_tour(prob, order, groups, method, params, stats=stats)


def choose_branches(options: list[np.ndarray], move_time) -> tuple[np.ndarray, float]:
    """Joint vectors along a fixed order minimising the total move time (dynamic programming).

    Parameters
    ----------
    options : list of (m_i, 6) float64
        IK solutions available at each visit, in visiting order.
    move_time : callable
        ``move_time(q_from (..., 6), q_to (..., 6)) -> (...,)`` seconds.

    Returns
    -------
    choice : (k,) int64 index into each ``options[i]``
    total : float, seconds
    """
    k = len(options)
    if k == 0:
        return np.zeros(0, np.int64), 0.0
    best = np.zeros(len(options[0]))
    back = []
    for prev, cur in zip(options[:-1], options[1:]):
        total = best[:, None] + move_time(prev[:, None, :], cur[None, :, :])
        back.append(np.argmin(total, axis=0))
        best = total[back[-1], np.arange(len(cur))]
    choice = np.empty(k, np.int64)
    choice[-1] = int(np.argmin(best))
    for i in range(k - 2, -1, -1):
        choice[i] = back[i][choice[i + 1]]
    return choice, float(best.min())


def run_joint(inputs, params, progress) -> Tour:
    return per_setup(_joint, inputs, params, progress)


def _joint(inputs, params, progress) -> Tour:
    from ..robot import robot_of  # the robot model is only needed for this stage

    reach, views = inputs["reach"], inputs["viewpoints"]
    robot = robot_of(inputs["cell"])
    sel = inputs["selection"]
    chosen = np.asarray(sel.chosen, np.int64)
    ok = reach.reachable[chosen]
    if not ok.all():
        progress.warn(f"{int((~ok).sum())} chosen viewpoints are not reachable and are left out of "
                      f"the route: {chosen[~ok][:10].tolist()}")
    sub = type(sel)(chosen=chosen[ok], method=sel.method, status=sel.status)
    prob = problem_from({"viewpoints": views, "selection": sub, "mesh": inputs["mesh"]},
                        {**params, "cost": "euclidean"}, progress)
    n = len(prob.ids)
    q = reach.q[prob.ids]
    times = robot.move_time(q[:, None, :], q[None, :, :])
    if n < 2:
        order, groups, method, stats = np.arange(n), np.zeros(n, np.int64), "best", {}
    else:
        order, groups, method, stats = best_route(times, prob.points, {**params, "cost": "joint"}, progress)
    ids = prob.ids[order]
    options = [reach.branch_q[i][reach.branch_within[i] & (np.nan_to_num(reach.branch_w[i]) >=
                                                             reach.min_manipulability)] for i in ids]
    choice, total = choose_branches(options, robot.move_time)
    q_tour = np.array([opt[c] for opt, c in zip(options, choice)]).reshape(-1, 6)
    stats["time_chosen_branches"] = float(times[order[:-1], order[1:]].sum())
    stats["time_rechosen_branches"] = total
    tour = make_tour(prob, order, groups, method, params, stats=stats)
    return Tour(**{**tour.__dict__, "cost": "joint", "joint_time": total, "q": q_tour})


def run_olt(inputs, params, progress) -> Tour:
    return per_setup(_olt, inputs, params, progress)


def _olt(inputs, params, progress) -> Tour:
    prob = problem_from(inputs, params, progress)
    n = len(prob.ids)
    if n < 2:
        return make_tour(prob, np.arange(n), np.zeros(n, np.int64), "olt", params)
    t0 = time.perf_counter()
    progress(0, 1, f"Hoogeveen path on {n} viewpoints")
    order = hoogeveen_path(prob.cost)
    stats = {"seconds": time.perf_counter() - t0, "initial_length": path_length(np.arange(n), prob.cost)}
    return make_tour(prob, order, np.zeros(n, np.int64), "olt", params, stats=stats)


@hookimpl
def workbench_register_stages(register):
    req = ("viewpoints", "selection", "mesh", "reach")
    register(Stage(kind="route", name="route_best", run=run_best, requires=req, params=BEST_PARAMS,
                   help="Best of TLT, OLT and greedy, improved by 2-opt/Or-opt local search within a budget."))
    register(Stage(kind="route", name="route_joint", run=run_joint,
                   requires=("viewpoints", "selection", "mesh", "reach", "cell"), params=BEST_PARAMS,
                   help="Joint-space travel time with the IK branches re-chosen along the route by DP."))
    register(Stage(kind="route", name="route_olt", run=run_olt, requires=req, params=COST_PARAMS,
                   help="One-level TSP: Hoogeveen's path on all viewpoints (dissertation 4.4.2)."))
