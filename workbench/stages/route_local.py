"""One-level TSP (OLT), local search improvement, and the default route.

- ``route_olt``: the dissertation's one-level TSP, Hoogeveen's free-end path on all chosen
  viewpoints as one group (4.4.2). Its blossom matching is O(n^3): minutes at 800 points.
- ``route_joint``: travel *time* in joint space, ``max_j |dq_j| / qdot_max_j``, where the branch
  (and camera roll) of every viewpoint is chosen along the order by dynamic programming (Viterbi
  over the up to 16 options per viewpoint). Three orders are routed like ``route_best``: by the
  times between the reach stage's branches, by the least time between any two options, and by
  the spatial ``cost`` option (the default route's order). Each, quickest under the branch DP
  first, is improved by 2-opt and Or-opt moves scored by the DP of the whole order, sharing at
  most ``dp_moves`` scored moves per setup (a count, so plans replay byte for byte); the quickest
  result is the route.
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
from ..collision import SafetyShell, detour_costs
from ..hoogeveen import hoogeveen_path
from ..params import Param
from ..tsp import EPS, euclidean_matrix, greedy_edges, improve, path_length, tour_length
from ..model import Tour
from ..route import COST_PARAMS, TLT_PARAMS, clustered_problem, make_tour, problem_from, two_level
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


DP_MOVES_DEFAULT = 20000

JOINT_PARAMS = BEST_PARAMS + (
    Param("dp_moves", "int", DP_MOVES_DEFAULT, min=0, max=10_000_000,
          help="Most reorderings route_joint scores by the branch DP per setup (0: no reordering)."),
)

DP_WINDOW = 12
"""Farthest a 2-opt or Or-opt move of the joint search reaches along the order, in visits."""

LINK_TABLE_MAX = 1 << 22
"""Most floats, (n + 1)^2 m^2, of a tabulated option-to-option move time table (32 MB)."""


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
    prob, trivial = clustered_problem(inputs, params, progress, "best")
    if trivial is not None:
        return trivial
    n = len(prob.ids)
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


class BranchTimes:
    """Move times between the IK options of ``n`` viewpoints, for the branch DP of many orders.

    Parameters
    ----------
    options : list of (m_i, 6) float64
        IK solutions usable at each viewpoint (at least one each).
    move_time : callable
        As in :func:`choose_branches`.

    Node ``n`` is a virtual end whose moves take no time: an order is scored as ``[n, *order, n]``.
    Options are padded to ``m = max m_i``; a padded option is never chosen (infinite times).
    """

    def __init__(self, options: list[np.ndarray], move_time):
        self.n = n = len(options)
        self.m = m = max(len(o) for o in options)
        self.q = np.full((n + 1, m, 6), np.nan)
        for i, o in enumerate(options):
            self.q[i, :len(o)] = o
        self.q[n] = 0.0
        self.move_time = move_time
        self.table = None
        if (n + 1) ** 2 * m ** 2 <= LINK_TABLE_MAX:
            every = np.arange(n + 1)
            self.table = np.stack([self._compute(np.full(n + 1, a), every) for a in range(n + 1)])

    def _compute(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        t = self.move_time(self.q[a][:, :, None, :], self.q[b][:, None, :, :])
        t = np.where(np.isnan(t), np.inf, t)
        t[(a == self.n) | (b == self.n)] = 0.0
        return t

    def links(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(M, m, m) move times from every option of nodes ``a : (M,)`` to every option of ``b``."""
        return self.table[a, b] if self.table is not None else self._compute(a, b)

    def least(self) -> np.ndarray:
        """(n, n) least move time between any option of one viewpoint and any of another."""
        every = np.arange(self.n)
        return np.stack([self.links(np.full(self.n, a), every).min(axis=(1, 2)) for a in range(self.n)])

    def forward(self, ext: np.ndarray) -> np.ndarray:
        """(len(ext), m) least time from the start of ``ext`` to each option of each entry."""
        F = np.zeros((len(ext), self.m))
        for p in range(1, len(ext)):
            F[p] = (F[p - 1][:, None] + self.links(ext[p - 1:p], ext[p:p + 1])[0]).min(axis=0)
        return F

    def backward(self, ext: np.ndarray) -> np.ndarray:
        """(len(ext), m) least time from each option of each entry to the end of ``ext``."""
        B = np.zeros((len(ext), self.m))
        for p in range(len(ext) - 2, -1, -1):
            B[p] = (self.links(ext[p:p + 1], ext[p + 1:p + 2])[0] + B[p + 1][None, :]).min(axis=1)
        return B

    def total(self, order: np.ndarray) -> float:
        """Least time along ``order : (n,)`` over every branch choice."""
        return float(self.forward(np.concatenate([[self.n], order, [self.n]]))[-1].min())

    def spliced(self, F: np.ndarray, B: np.ndarray, ext: np.ndarray, lo: int, seqs: np.ndarray) -> np.ndarray:
        """(M,) least times of ``ext`` with ``ext[lo:lo + s]`` replaced by each row of ``seqs : (M, s)``.

        ``F``, ``B`` are :meth:`forward` and :meth:`backward` of ``ext``; ``0 < lo``, ``lo + s < len(ext)``.
        """
        M, s = seqs.shape
        cur = np.broadcast_to(F[lo - 1], (M, self.m))
        node = np.full(M, ext[lo - 1])
        for t in range(s):
            cur = (cur[:, :, None] + self.links(node, seqs[:, t])).min(axis=1)
            node = seqs[:, t]
        cur = (cur[:, :, None] + self.links(node, np.full(M, ext[lo + s]))).min(axis=1)
        return (cur + B[lo + s]).min(axis=1)


def _moves(a: int, s: int, window: int, ahead: bool) -> np.ndarray:
    """(M, s) rearrangements of positions ``0..s-1`` by moves anchored at ``a``.

    ``ahead``: 2-opt reversals of ``a..j`` and Or-opt moves of the 1 to 3 visits from ``a`` on,
    either way round, to at most ``window`` places later; else the Or-opt moves to earlier places.
    """
    base = list(range(s))
    out = [base[:a] + base[a:j + 1][::-1] + base[j + 1:] for j in range(a + 1, min(s, a + window))] if ahead else []
    for size in (1, 2, 3):
        if a + size > s:
            break
        seg, rest = base[a:a + size], base[:a] + base[a + size:]
        places = range(a + 1, min(len(rest), a + window) + 1) if ahead else range(max(0, a - window), a)
        for piece in ((seg, seg[::-1]) if size > 1 else (seg,)):
            out += [rest[:p] + piece + rest[p:] for p in places]
    return np.array(out, np.int64).reshape(-1, s)


def improve_joint_order(order: np.ndarray, times: BranchTimes, max_moves: int, window: int = DP_WINDOW,
                        progress=None) -> tuple[np.ndarray, int, int]:
    """2-opt / Or-opt on ``order : (n,)`` scored by the branch DP of the whole order.

    Anchors sweep the order cyclically; at each, the quickest of its moves is applied if it saves
    time. Stops after a sweep with no saving or ``max_moves`` scored moves (no clock involved).
    ``progress(done, total, message)`` hears of the moves scored. Returns (order (n,) int64,
    moves scored, moves applied).
    """
    n = len(order)
    ext = np.concatenate([[n], order, [n]]).astype(np.int64)
    if n < 2:
        return ext[1:-1], 0, 0
    F, B = times.forward(ext), times.backward(ext)
    best = float(F[-1].min())
    scored = applied = quiet = 0
    a = 1
    while quiet < n and scored < max_moves:
        quiet += 1
        found = None
        for lo, hi, ahead in ((a, min(n, a + window + 2), True), (max(1, a - window), min(n, a + 2), False)):
            perms = _moves(a - lo, hi - lo + 1, window, ahead)[:max(max_moves - scored, 0)]
            scored += len(perms)
            if len(perms):
                seqs = ext[lo:hi + 1][perms]
                vals = times.spliced(F, B, ext, lo, seqs)
                k = int(np.argmin(vals))
                if vals[k] < best - EPS * max(1.0, best) and (found is None or vals[k] < found[0]):
                    found = (float(vals[k]), lo, seqs[k])
        if found is not None:
            _, lo, seq = found
            ext[lo:lo + len(seq)] = seq
            F, B = times.forward(ext), times.backward(ext)
            best = float(F[-1].min())
            applied += 1
            quiet = 0
        a = a % n + 1
        if progress is not None:
            progress(min(scored, max_moves), max_moves, f"joint order search, {applied} moves")
    return ext[1:-1], scored, applied


def _spatial_cost(inputs: dict, points: np.ndarray, params: dict, progress) -> np.ndarray:
    """(n, n) travel cost of the stage's ``cost`` option, as the default route uses it."""
    if params.get("cost", "collision") == "euclidean" or len(points) < 2:
        return euclidean_matrix(points)
    progress(0, 1, "collision tests")
    return detour_costs(points, SafetyShell.of(inputs["mesh"], params["margin"])).cost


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
    # the tour's geometry is Euclidean: joint-interpolated moves take no Cartesian detours
    prob = problem_from({"viewpoints": views, "selection": sub, "mesh": inputs["mesh"]},
                        {**params, "cost": "euclidean"}, progress)
    n = len(prob.ids)
    q = reach.q[prob.ids]
    fixed = robot.move_time(q[:, None, :], q[None, :, :])
    options = [reach.branch_q[i][reach.branch_within[i] & (np.nan_to_num(reach.branch_w[i]) >=
                                                             reach.min_manipulability)] for i in prob.ids]
    if n < 2:
        order, groups, method, stats = np.arange(n), np.zeros(n, np.int64), "best", {}
    else:
        times = BranchTimes(options, robot.move_time)
        joint = {**params, "cost": "joint"}
        routes = {"reach_branches": best_route(fixed, prob.points, joint, progress),
                  "least_times": best_route(times.least(), prob.points, joint, progress),
                  "spatial": best_route(_spatial_cost(inputs, prob.points, params, progress), prob.points,
                                        params, progress)}
        dp_times = {name: times.total(r[0]) for name, r in routes.items()}
        # improve every start, quickest first, until the shared budget of scored moves is spent
        left, scored, applied = params.get("dp_moves", DP_MOVES_DEFAULT), 0, 0
        improved = {}
        for name in sorted(dp_times, key=dp_times.get):
            improved[name], used, moves = improve_joint_order(routes[name][0], times, left, progress=progress)
            left, scored, applied = left - used, scored + used, applied + moves
        improved_times = {name: times.total(o) for name, o in improved.items()}
        start = min(improved_times, key=improved_times.get)
        first, labels, method, stats = routes[start]
        order = improved[start]
        group_of = np.empty(n, np.int64)
        group_of[first] = labels
        groups = group_of[order]
        stats["joint_candidates"] = dp_times
        stats["joint_improved"] = improved_times
        stats["joint_start"] = start
        stats["joint_moves_scored"] = scored
        stats["joint_moves_applied"] = applied
    choice, total = choose_branches([options[i] for i in order], robot.move_time)
    q_tour = np.array([options[i][c] for i, c in zip(order, choice)]).reshape(-1, 6)
    stats["time_chosen_branches"] = float(fixed[order[:-1], order[1:]].sum())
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
                   requires=("viewpoints", "selection", "mesh", "reach", "cell"), params=JOINT_PARAMS,
                   help="Joint-space travel time: IK branches chosen along the route by DP, the order "
                        "improved under that DP."))
    register(Stage(kind="route", name="route_olt", run=run_olt, requires=req, params=COST_PARAMS,
                   help="One-level TSP: Hoogeveen's path on all viewpoints (dissertation 4.4.2)."))
