"""Two-level TSP over clustered viewpoints (dissertation 4.3.4) and the Tour artifact.

Upper level: the *group graph* (Def. 4.3.5: the distance of two groups is their shortest
inter-group edge) and its shortest free-end Hamiltonian path, the inter-group path IP; exact
Held-Karp dynamic programming up to ``dp_max`` groups, beyond that Hoogeveen's path improved
by 2-opt / Or-opt. Lower level, per group, with the entry and exit vertices that IP gives, the
four cases of 4.3.4:

1. the first group: a one-end path ending at its leaving vertex;
2. the last group: a one-end path starting at its entering vertex;
3. entering != leaving: a two-end path between them;
4. entering == leaving: a two-end path from it to the *next group's* entering vertex,
   which replaces that inter-group edge.

Each group path is Hoogeveen's (:mod:`workbench.hoogeveen`), or the exact one for groups of
at most ``exact_group`` viewpoints, or the Lemma 4.3.1 / 4.3.2 / 4.3.3 construction from the
group's free-end path when that is shorter. So the result always satisfies Theorem 4.3.1 in
the form ``d(TLT) <= d(IP) + d(SFHP) + 2 sum D(g)`` with the IP and SFHP lengths computed
here, reported as ``Tour.bound`` (``stats['bound_exact']`` says whether IP and every SFHP
were solved exactly, i.e. whether the bound is the theorem's own).

The module also defines the route stages' shared pieces: :class:`Tour`, the cost options
(Euclidean or collision-aware, :mod:`workbench.collision`) and the per-segment flags.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .collision import DetourCosts, SafetyShell, detour_costs
from .errors import InputError
from .hoogeveen import hoogeveen_path, spanning_tree
from .params import Param
from .tsp import check_points, euclidean_matrix, held_karp_path, improve, path_length
from . import cluster as route_cluster
from .model import Tour

EXACT_GROUP = 7


COST_PARAMS = (
    Param("cost", "choice", "collision", choices=("collision", "euclidean"),
          help="collision: blocked straight segments cost a roadmap detour; euclidean: dissertation 4.2."),
    Param("margin", "float", 0.05, unit="m", min=0.001, max=1.0,
          help="Safety distance of the route from the part."),
    Param("check_clearance", "bool", False,
          help="Also measure every final segment's true distance to the part (slow, for statistics)."),
)

TLT_PARAMS = route_cluster.PARAMS + (
    Param("dp_max", "int", 12, min=1, max=16,
          help="Largest group graph solved exactly by dynamic programming; beyond, Hoogeveen + local search."),
) + COST_PARAMS


@dataclass
class Problem:
    """What the route stages share: chosen viewpoint ids, positions and the cost matrix."""

    ids: np.ndarray
    points: np.ndarray
    cost: np.ndarray
    detours: DetourCosts | None = None
    shell: SafetyShell | None = None
    seconds: float = 0.0
    too_close: np.ndarray | None = None


def problem_from(inputs: dict, params: dict, progress) -> Problem:
    """Chosen viewpoints and their travel costs; InputError for NaN or duplicate positions."""
    t0 = time.perf_counter()
    views, sel = inputs["viewpoints"], inputs["selection"]
    ids = np.asarray(sel.chosen, np.int64)
    if len(ids) and (ids.min() < 0 or ids.max() >= len(views)):
        raise InputError(f"selection refers to viewpoints outside 0..{len(views) - 1}")
    points = check_points(views.positions[ids])
    cost = euclidean_matrix(points)
    detours = shell = too_close = None
    if params.get("cost") == "collision" and len(ids) > 1:
        progress(0, 1, "collision tests")
        shell = SafetyShell.of(inputs["mesh"], params["margin"])
        detours = detour_costs(points, shell)
        cost = detours.cost
        too_close = shell.within(points, params["margin"])
        if too_close.any():
            close = np.flatnonzero(too_close)
            progress.warn(f"viewpoints {ids[close][:5].tolist()} lie within the {params['margin']} m "
                          "safety margin of the part; their segments are flagged")
    return Problem(ids, points, cost, detours, shell, time.perf_counter() - t0, too_close)


def clustered_problem(inputs: dict, params: dict, progress, method: str) -> tuple[Problem, Tour | None]:
    """:func:`problem_from` for a stage that clusters (N_p checked), and the trivial tour when
    fewer than 2 viewpoints leave nothing to route (else None)."""
    prob = problem_from(inputs, params, progress)
    if params["n_p"] < 2:
        raise InputError(f"N_p must be at least 2 viewpoints per group, got {params['n_p']}", path="route.n_p")
    n = len(prob.ids)
    trivial = make_tour(prob, np.arange(n), np.zeros(n, np.int64), method, params) if n < 2 else None
    return prob, trivial


def make_tour(prob: Problem, order: np.ndarray, groups: np.ndarray, method: str, params: dict,
              bound: float = float("nan"), stats: dict | None = None) -> Tour:
    """Tour over local indices ``order`` of ``prob`` with per-segment flags and detours."""
    order = np.asarray(order, np.int64)
    a, b = order[:-1], order[1:]
    seg = prob.cost[a, b] if len(order) > 1 else np.zeros(0)
    straight = np.linalg.norm(prob.points[b] - prob.points[a], axis=1) if len(order) > 1 else np.zeros(0)
    stats = dict(stats or {})
    stats["prepare_seconds"] = prob.seconds
    if prob.detours is not None:
        blocked = prob.detours.blocked[a, b].copy()
        flagged = prob.detours.unreachable[a, b].copy()
        margin = params["margin"]
        flagged |= prob.too_close[a] | prob.too_close[b]
        way = tuple(prob.detours.path(int(i), int(j)) for i, j in zip(a, b))
        n = len(prob.ids)
        iu = np.triu_indices(n, 1)
        stats["blocked_pairs"] = int(prob.detours.blocked[iu].sum())
        stats["pairs"] = len(iu[0])
        if params.get("check_clearance") and len(order) > 1:
            legs = [np.vstack([prob.points[i], w, prob.points[j]]) for i, j, w in zip(a, b, way)]
            starts = np.concatenate([leg[:-1] for leg in legs])
            ends = np.concatenate([leg[1:] for leg in legs])
            cl = prob.shell.clearance(starts, ends)
            owner = np.repeat(np.arange(len(legs)), [len(leg) - 1 for leg in legs])
            per_seg = np.full(len(legs), np.inf)
            np.minimum.at(per_seg, owner, cl)
            stats["min_clearance"] = float(per_seg.min())
            flagged |= per_seg < margin / 2
    else:
        blocked = np.zeros(len(seg), bool)
        flagged = np.zeros(len(seg), bool)
        way = tuple(np.zeros((0, 3)) for _ in range(len(seg)))
    return Tour(order=prob.ids[order], groups=np.asarray(groups, np.int64), length=float(seg.sum()),
                euclidean_length=float(straight.sum()), method=method, bound=bound, blocked=blocked,
                segment_lengths=seg.astype(np.float64), flagged=flagged, waypoints=way,
                cost="collision" if prob.detours is not None else "euclidean", stats=stats)


# -- the algorithm --------------------------------------------------------------------------

def group_graph(cost: np.ndarray, labels: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum inter-group distances (Def. 4.3.5).

    Returns
    -------
    dist : (g, g) float64
        ``D(g_a, g_b)``, zero on the diagonal.
    src, dst : (g, g) int64
        The edge that realises it: ``src[a, b]`` in ``g_a``, ``dst[a, b]`` in ``g_b``.
    """
    n = len(labels)
    perm = np.argsort(labels, kind="stable")
    starts = np.searchsorted(labels[perm], np.arange(count))
    dist = np.zeros((count, count))
    src = np.zeros((count, count), np.int64)
    dst = np.zeros((count, count), np.int64)
    cp = cost[:, perm]
    for a in range(count):
        rows = np.flatnonzero(labels == a)
        block = cp[rows]  # (|g_a|, n) columns grouped by label
        best_row = np.argmin(block, axis=0)
        best = block[best_row, np.arange(n)]
        col = np.minimum.reduceat(best, starts)
        for b in range(count):
            lo, hi = starts[b], starts[b + 1] if b + 1 < count else n
            j = lo + int(np.argmin(best[lo:hi]))
            dist[a, b] = col[b]
            src[a, b] = rows[best_row[j]]
            dst[a, b] = perm[j]
    np.fill_diagonal(dist, 0.0)
    return dist, src, dst


def free_path(cost: np.ndarray, tree=None) -> np.ndarray:
    """(n,) shortest free-end path of a small set: exact up to EXACT_GROUP, else Hoogeveen."""
    if len(cost) <= EXACT_GROUP:
        return held_karp_path(cost)[0]
    return hoogeveen_path(cost, tree=tree)


def _lemma_paths(p: np.ndarray, start: int | None, end: int | None) -> list[np.ndarray]:
    """Lemma 4.3.1 / 4.3.3 constructions of a path with the given ends from free path ``p``."""
    p = list(p)
    if start is None and end is None:
        return [np.array(p)]
    if start is None:
        return [q[::-1] for q in _lemma_paths(np.array(p), end, None)]
    if end is not None and p.index(start) > p.index(end):
        p.reverse()
    a = p.index(start)
    if end is None:
        return [np.array(p[a::-1] + p[a + 1:]), np.array(p[a:] + p[:a][::-1])]
    b = p.index(end)
    return [np.array(p[a::-1] + p[a + 1:b] + p[b:][::-1])]


def group_route(cost: np.ndarray, free: np.ndarray, start: int | None, end: int | None,
                tree=None) -> np.ndarray:
    """Best of Hoogeveen (or exact) and the lemma constructions, with the given ends."""
    n = len(cost)
    if n <= EXACT_GROUP:
        return held_karp_path(cost, start, end)[0]
    cands = [hoogeveen_path(cost, start, end, tree)] + _lemma_paths(free, start, end)
    return min(cands, key=lambda o: path_length(o, cost))


SFHP_KICKS_PER_GROUP = 5
"""Kicks of the local search on the group graph beyond ``dp_max`` groups. Random 300-800
point sets: the same inter-group path as 20 per group or within 0.6 %, in half the time."""


def two_level(cost: np.ndarray, points: np.ndarray, n_g: int = 0, n_p: int = 24, n_step: int = 10,
              t0: float = 0.0, dp_max: int = 12, progress=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The two-level TSP path over ``points : (n, d)`` with costs ``cost : (n, n)``.

    Returns (order (n,) int64, group of each order entry (n,) int64, stats with the bound
    terms ``ip``, ``sfhp``, ``sum_diameter``, ``bound``, ``bound_exact`` and the clustering).
    """
    clus = route_cluster.cluster(points, cost, n_g, n_p, n_step, t0)
    groups = clus.groups()
    k = len(groups)
    gd, src, dst = group_graph(cost, clus.labels, k)
    if k <= dp_max:
        seq, ip = held_karp_path(gd)
        ip_exact = True
    else:
        seq = improve(hoogeveen_path(gd), gd, k=min(10, k - 1), kicks=SFHP_KICKS_PER_GROUP * k)
        ip, ip_exact = path_length(seq, gd), False
    entry = [None] * k
    exit_ = [None] * k
    for pos in range(k - 1):
        a, b = seq[pos], seq[pos + 1]
        exit_[pos], entry[pos + 1] = int(src[a, b]), int(dst[a, b])
    order: list[int] = []
    labels: list[int] = []
    sfhp = diam = 0.0
    exact = ip_exact
    cases = [0, 0, 0, 0]
    for pos, g in enumerate(seq):
        ids = groups[g]
        sub = cost[np.ix_(ids, ids)]
        local = {int(v): i for i, v in enumerate(ids)}
        tree = spanning_tree(sub) if len(ids) > EXACT_GROUP else None
        free = free_path(sub, tree)
        sfhp += path_length(free, sub)
        diam += float(sub.max()) if len(ids) > 1 else 0.0
        exact &= len(ids) <= EXACT_GROUP
        if k == 1:
            path = free
        elif pos == 0:
            cases[0] += 1
            path = group_route(sub, free, None, local[exit_[pos]], tree)
        elif pos == k - 1:
            cases[1] += 1
            path = group_route(sub, free, local[entry[pos]], None, tree)
        elif entry[pos] != exit_[pos]:
            cases[2] += 1
            path = group_route(sub, free, local[entry[pos]], local[exit_[pos]], tree)
        else:
            cases[3] += 1
            path = _extended(cost, ids, free, local[entry[pos]], entry[pos + 1])
        order += [int(ids[i]) for i in path]
        labels += [int(g)] * len(path)
        if progress is not None:
            progress(pos + 1, k, f"group {pos + 1} of {k}")
    stats = {"groups": k, "groups_before_split": clus.before_split, "threshold": clus.threshold,
             "cluster_runs": clus.runs, "ip": float(ip), "sfhp": sfhp, "sum_diameter": diam,
             "bound": float(ip + sfhp + 2 * diam), "bound_exact": bool(exact),
             "cases": {"start": cases[0], "end": cases[1], "through": cases[2], "coincide": cases[3]}}
    return np.array(order, np.int64), np.array(labels, np.int64), stats


def _extended(cost: np.ndarray, ids: np.ndarray, free: np.ndarray, start: int, nxt: int) -> np.ndarray:
    """Case 4: path through the group from ``start`` that ends next to the next group's entry.

    Solved on the group plus ``nxt`` as a two-end path; ``nxt`` itself is dropped again
    (it starts the next group). Includes the Lemma 4.3.2 construction from the free path.
    """
    m = len(ids)
    if m == 1:
        return np.zeros(1, np.int64)
    ext = np.append(ids, nxt)
    sub = cost[np.ix_(ext, ext)]
    cands = []
    if m + 1 <= EXACT_GROUP:
        cands.append(held_karp_path(sub, start, m)[0][:-1])
    else:
        cands.append(hoogeveen_path(sub, start, m)[:-1])
        f = list(free)
        a = f.index(start)
        cycle = f[a:] + f[:a]
        cands += [np.array(cycle), np.array([cycle[0]] + cycle[1:][::-1])]
    return min(cands, key=lambda o: path_length(np.append(o, m), sub))
