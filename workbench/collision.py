"""Collision-aware travel costs between viewpoints (the open problem of dissertation 4.5).

The dissertation assumes a straight segment between any two viewpoints. Here a segment is
tested against a *safety shell*: the part thickened by ``margin`` on both sides (vertices
moved along their normals, scaled so every face lies at least ``margin`` away even at
creases) and closed along open sheet borders by walls set ``margin`` beyond the border.
A segment that crosses no shell triangle stays at least about ``margin`` from the part;
embree casts one ray per segment, so all n(n-1)/2 pairs of a few hundred viewpoints take a
fraction of a second.

A blocked pair gets the length of a real detour: the shortest path in a *roadmap* whose
nodes are the viewpoints plus safe waypoints on a box around the part (the part's bounding
box grown by ``clearance``, a grid on each face) and whose edges are the unblocked straight
segments among them (Dijkstra). Costs stay metric, so the route algorithms apply unchanged.
A pair that no roadmap path joins keeps a large penalty and is flagged.

:meth:`SafetyShell.clearance` measures the true distance from sampled segment points to the
part (rtree closest points), an independent check of the shell test.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .model import Mesh
from .raycast import part_tree, part_trimesh

SHELLS_KEPT = 2
_shells: "OrderedDict[tuple[int, float], SafetyShell]" = OrderedDict()
_shells_lock = threading.Lock()


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


class SafetyShell:
    """The part grown by ``margin`` for segment tests.

    Parameters
    ----------
    mesh : Mesh
    margin : float
        Safety distance, metres (> 0).
    """

    def __init__(self, mesh: Mesh, margin: float):
        if margin <= 0:
            raise ValueError("margin must be positive")
        self.mesh = mesh
        self.margin = float(margin)
        self.part = part_trimesh(mesh)
        self.shell = self._build()
        self._ray = self.shell.ray

    @classmethod
    def of(cls, mesh: Mesh, margin: float) -> "SafetyShell":
        """The shell of ``mesh`` at ``margin``, shared with the last few callers (a re-plan
        after a parameter change reuses its part's shell and ray scene)."""
        key = (id(mesh), float(margin))
        with _shells_lock:
            shell = _shells.get(key)
            if shell is not None and shell.mesh is mesh:
                _shells.move_to_end(key)
                return shell
        shell = cls(mesh, margin)
        with _shells_lock:
            _shells[key] = shell  # the shell holds the mesh, so its id stays unique while kept
            while len(_shells) > SHELLS_KEPT:
                _shells.popitem(last=False)
        return shell

    def _build(self) -> trimesh.Trimesh:
        v, f, m = self.mesh.vertices, self.mesh.faces, self.margin
        fn = self.mesh.face_normals
        vn = np.zeros_like(v)
        np.add.at(vn, f.ravel(), np.repeat(fn * self.mesh.face_areas[:, None], 3, axis=0))
        vn = _unit(vn)
        # scale so that the offset of every face is at least m (creases)
        cos = np.ones(len(v))
        np.minimum.at(cos, f.ravel(), np.einsum("ij,ij->i", np.repeat(fn, 3, axis=0), vn[f.ravel()]))
        off = vn * (m / np.clip(cos, 0.3, 1.0))[:, None]
        # open borders: edges used by one face, pushed outwards by m
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        face_of_edge = np.tile(np.arange(len(f)), 3)
        _, inv, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
        border = np.flatnonzero(counts[inv.ravel()] == 1)
        be, bf = edges[border], face_of_edge[border]
        out = np.zeros_like(v)
        if len(be):
            centroid = self.mesh.triangles[bf].mean(axis=1)
            direction = np.cross(v[be[:, 1]] - v[be[:, 0]], fn[bf])
            mid = 0.5 * (v[be[:, 0]] + v[be[:, 1]])
            direction *= np.sign(np.einsum("ij,ij->i", direction, mid - centroid))[:, None]
            direction = _unit(direction)
            np.add.at(out, be.ravel(), np.repeat(direction, 2, axis=0))
            out = _unit(out) * m
        nv = len(v)
        verts = np.concatenate([v, v + off, v - off, v + off + out, v - off + out])
        faces = [f, f + nv, f + 2 * nv]
        if len(be):
            a, b = be[:, 0], be[:, 1]
            up, dn, upo, dno = nv, 2 * nv, 3 * nv, 4 * nv
            for p, q in ((up, upo), (upo, dno), (dno, dn)):
                faces.append(np.stack([a + p, b + p, b + q], axis=1))
                faces.append(np.stack([a + p, b + q, a + q], axis=1))
        return trimesh.Trimesh(verts, np.concatenate(faces), process=False)

    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) bool: the segment ``a[i] -> b[i]`` (both (m, 3)) crosses the safety shell."""
        a = np.asarray(a, np.float64).reshape(-1, 3)
        b = np.asarray(b, np.float64).reshape(-1, 3)
        d = b - a
        length = np.linalg.norm(d, axis=1)
        out = np.zeros(len(a), bool)
        ok = length > 0
        if not ok.any():
            return out
        idx = np.flatnonzero(ok)
        dirs = d[idx] / length[idx, None]
        for lo in range(0, len(idx), 200_000):
            sl = slice(lo, lo + 200_000)
            loc, ray, _ = self._ray.intersects_location(a[idx[sl]], dirs[sl], multiple_hits=False)
            if len(ray):
                rid = idx[sl][ray]
                t = np.einsum("ij,ij->i", loc - a[rid], dirs[sl][ray])
                out[rid[t < length[rid] - 1e-9]] = True
        return out

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(m,) float64 distance from ``points : (m, 3)`` to the part surface."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        out = np.empty(len(points))
        for lo in range(0, len(points), 256):  # trimesh caps the rtree candidates per call
            out[lo:lo + 256] = trimesh.proximity.closest_point(self.part, points[lo:lo + 256])[1]
        return out

    def within(self, points: np.ndarray, radius: float) -> np.ndarray:
        """(m,) bool: the part surface comes closer than ``radius`` to ``points : (m, 3)``.

        Only triangles whose bounding boxes meet the point's box of half-size ``radius`` are
        measured, so points far from the part cost one rtree query each.
        """
        points = np.asarray(points, np.float64).reshape(-1, 3)
        out = np.zeros(len(points), bool)
        if len(points) == 0:
            return out
        tri, counts = part_tree(self.mesh).intersection_v(points - radius, points + radius)
        if len(tri) == 0:
            return out
        owner = np.repeat(np.arange(len(points)), counts.astype(np.int64))
        tri = tri.astype(np.int64)
        nearest = trimesh.triangles.closest_point(self.mesh.triangles[tri], points[owner])
        near = np.linalg.norm(nearest - points[owner], axis=1) < radius
        out[np.unique(owner[near])] = True
        return out

    def clearance(self, a: np.ndarray, b: np.ndarray, spacing: float | None = None) -> np.ndarray:
        """(m,) float64 smallest part distance of sample points along each segment.

        Samples are at most ``spacing`` apart (default margin / 2), so the true clearance is
        at least the result minus ``spacing / 2``.
        """
        a = np.asarray(a, np.float64).reshape(-1, 3)
        b = np.asarray(b, np.float64).reshape(-1, 3)
        if len(a) == 0:
            return np.zeros(0)
        spacing = spacing or self.margin / 2
        counts = np.maximum(2, np.ceil(np.linalg.norm(b - a, axis=1) / spacing).astype(int) + 1)
        seg = np.repeat(np.arange(len(a)), counts)
        s = np.concatenate([np.linspace(0.0, 1.0, c) for c in counts])
        pts = a[seg] + s[:, None] * (b - a)[seg]
        d = self.distance(pts)
        out = np.full(len(a), np.inf)
        np.minimum.at(out, seg, d)
        return out


@dataclass(frozen=True)
class DetourCosts:
    """Travel costs among viewpoints with detours around the part.

    cost : (n, n) float64
        Straight length for clear pairs, roadmap shortest-path length for blocked ones.
    blocked : (n, n) bool
        The straight segment crosses the safety shell.
    unreachable : (n, n) bool
        Blocked and no roadmap path: cost is a penalty, the segment is flagged.
    waypoints : (w, 3) float64
        Safe roadmap nodes beyond the viewpoints (roadmap node ``n + i``).
    predecessors : (n, n + w) int64
        Dijkstra predecessors from every viewpoint, for :meth:`path`.
    """

    cost: np.ndarray
    blocked: np.ndarray
    unreachable: np.ndarray
    waypoints: np.ndarray
    predecessors: np.ndarray

    def path(self, i: int, j: int) -> np.ndarray:
        """(p, 3) intermediate waypoints of the detour from viewpoint ``i`` to ``j`` (empty if straight)."""
        if not self.blocked[i, j] or self.unreachable[i, j]:
            return np.zeros((0, 3))
        n = len(self.cost)
        nodes = []
        v = int(self.predecessors[i, j])
        while v != i and v >= 0:
            nodes.append(v)
            v = int(self.predecessors[i, v])
        return np.array([self.waypoints[k - n] for k in nodes[::-1]]).reshape(-1, 3)


def box_waypoints(mesh: Mesh, grow: float, per_side: int = 4) -> np.ndarray:
    """(w, 3) grid points on the surface of the part's bounding box grown by ``grow``."""
    lo = mesh.vertices.min(axis=0) - grow
    hi = mesh.vertices.max(axis=0) + grow
    g = np.linspace(0.0, 1.0, per_side + 1)
    u, w = np.meshgrid(g, g, indexing="ij")
    u, w = u.ravel(), w.ravel()
    pts = []
    for axis in range(3):
        o = [k for k in range(3) if k != axis]
        for side in (0.0, 1.0):
            p = np.empty((len(u), 3))
            p[:, axis] = side
            p[:, o[0]], p[:, o[1]] = u, w
            pts.append(p)
    unit = np.unique(np.round(np.concatenate(pts), 9), axis=0)
    return lo + unit * (hi - lo)


def detour_costs(points: np.ndarray, shell: SafetyShell, clearance: float | None = None,
                 per_side: int = 4) -> DetourCosts:
    """Collision-aware cost matrix of ``points : (n, 3)`` (see the module docstring).

    ``clearance`` (default 10 margins) is how far the roadmap box stands off the part's
    bounding box.
    """
    points = np.asarray(points, np.float64)
    n = len(points)
    grow = clearance if clearance is not None else 10 * shell.margin
    way = box_waypoints(shell.mesh, grow, per_side)
    if grow <= shell.margin:  # otherwise the box is farther than the margin from every point of the part
        way = way[~shell.within(way, shell.margin)]
    nodes = np.concatenate([points, way])
    N = len(nodes)
    i, j = np.triu_indices(N, 1)
    hit = shell.blocked(nodes[i], nodes[j])
    length = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    straight = np.linalg.norm(points[:, None] - points[None], axis=2)
    blocked = np.zeros((N, N), bool)
    blocked[i, j] = hit
    blocked |= blocked.T
    free = ~hit
    graph = csr_matrix((length[free], (i[free], j[free])), shape=(N, N))
    rows = np.flatnonzero(blocked[:n, :n].any(axis=1))
    cost = straight.copy()
    preds = np.full((n, N), -9999, np.int64)
    unreachable = np.zeros((n, n), bool)
    if len(rows):
        dist, pred = dijkstra(graph, directed=False, indices=rows, return_predecessors=True)
        preds[rows] = pred
        sub = blocked[np.ix_(rows, np.arange(n))]
        d = dist[:, :n]
        penalty = straight[rows] + 4.0 * np.linalg.norm(np.ptp(nodes, axis=0))
        cost[rows] = np.where(sub, np.where(np.isfinite(d), d, penalty), straight[rows])
        unreachable[rows] = sub & ~np.isfinite(d)
        cost = np.minimum(cost, cost.T)
    return DetourCosts(cost, blocked[:n, :n], unreachable | unreachable.T, way, preds)
