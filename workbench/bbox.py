"""Covering rectangles and bounding boxes for viewpoint planning (seed 2.5.1, 3.1.3).

- :func:`aspect_rectangle` — the smallest rectangle of a given aspect ratio (the image's)
  that covers planar points, over all orientations: the bounding box of seed 2.5.1.
- :func:`min_area_rectangle` — the minimum-area covering rectangle (seed 3.1.3 cells).
- :func:`bounding_box` — the 3-D box of a patch seen along ``front``: look-at, right, up.

Both rectangle searches work on the convex hull and find the extreme hull vertex for a
direction by binary search over the hull's edge-normal angles (rotating calipers, all
candidate orientations at once), so they cost O((h + c) log h) for h hull vertices and
c candidate angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import convex_hull_2d, tangent_basis

_TWO_PI = 2.0 * np.pi


def _unit(angles: np.ndarray) -> np.ndarray:
    """(c,) angles -> (c, 2) unit vectors."""
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def _starts(owner: np.ndarray, groups: int) -> np.ndarray:
    """(groups + 1,) where each group of the sorted ``owner`` (c,) begins, and c at the end."""
    return np.searchsorted(owner, np.arange(groups + 1))


class _Calipers:
    """Support functions of many convex polygons for many directions at once.

    hulls : list of (h_i, 2) float, each counter-clockwise, h_i >= 2

    The vertices are stored hull after hull (``vertices``, ``start``, ``count``); queries name
    their polygon by an ``owner`` index and must come grouped by owner.
    """

    def __init__(self, hulls: list[np.ndarray]):
        self.count = np.array([len(h) for h in hulls], dtype=np.int64)
        self.start = np.cumsum(self.count) - self.count
        self.vertices = np.concatenate(hulls)
        col = np.arange(int(self.count.max()))
        valid = col < self.count[:, None]
        here = np.where(valid, self.start[:, None] + col, 0)
        after = np.where(valid, self.start[:, None] + (col + 1) % self.count[:, None], 0)
        edges = self.vertices[after] - self.vertices[here]  # (m, width, 2), padded
        angles = np.arctan2(edges[..., 1], edges[..., 0]) % _TWO_PI
        self.edge_angles = angles[valid]
        self.edge_owner = np.repeat(np.arange(len(hulls)), self.count)
        normals = angles - np.pi / 2  # outward normal of each counter-clockwise edge
        turns = np.diff(normals, axis=1) % _TWO_PI
        turns[turns > 1.5 * np.pi] = 0.0  # a tiny negative turn of a nearly collinear vertex
        self._start_normal = normals[:, 0]
        self._cumulative = np.concatenate([np.zeros((len(hulls), 1)), np.cumsum(turns, axis=1)], axis=1)

    def extreme(self, angles: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """(c, r) index into ``vertices`` of the vertex of polygon ``owner`` (c,) maximising
        ``p . (cos a, sin a)`` for each angle of ``angles`` (c, r).

        Vertex ``j + 1`` is extreme for directions between the normals of edges j and j + 1.
        """
        t = (angles - self._start_normal[owner][:, None]) % _TWO_PI
        j = np.empty(t.shape, dtype=np.int64)
        bounds = _starts(owner, len(self.count))
        for h in np.flatnonzero(bounds[1:] > bounds[:-1]).tolist():
            a, b = bounds[h], bounds[h + 1]
            j[a:b] = np.searchsorted(self._cumulative[h, :self.count[h]], t[a:b], side="right")
        n = self.count[owner][:, None]
        return self.start[owner][:, None] + j % n  # (j - 1) + 1

    def extents(self, angles: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """(c, r) width of polygon ``owner`` (c,) along each direction of ``angles`` (c, r)."""
        ext = self.extreme(np.concatenate([angles, angles + np.pi], axis=1), owner)
        r = angles.shape[1]
        d = self.vertices[ext[:, :r]] - self.vertices[ext[:, r:]]
        u = _unit(angles)
        return d[..., 0] * u[..., 0] + d[..., 1] * u[..., 1]

    def rectangles(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Centre (m, 2), axis u (m, 2) and extents along u and v = u turned +90 deg (m,) of each
        polygon's covering rectangle with its side along ``angles`` (m,)."""
        u = _unit(angles)
        v = np.stack([-u[:, 1], u[:, 0]], axis=1)
        uo, vo = u[self.edge_owner], v[self.edge_owner]
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        pu, pv = x * uo[:, 0] + y * uo[:, 1], x * vo[:, 0] + y * vo[:, 1]
        u_hi, u_lo = np.maximum.reduceat(pu, self.start), np.minimum.reduceat(pu, self.start)
        v_hi, v_lo = np.maximum.reduceat(pv, self.start), np.minimum.reduceat(pv, self.start)
        center = u * ((u_hi + u_lo) / 2)[:, None] + v * ((v_hi + v_lo) / 2)[:, None]
        return center, u, u_hi - u_lo, v_hi - v_lo


def _hull(points2d: np.ndarray) -> np.ndarray:
    pts = np.asarray(points2d, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("no points to cover")
    if not np.isfinite(pts).all():
        raise ValueError("points hold NaN or infinity")
    return pts[convex_hull_2d(pts)]


def _grouped_unique(values: np.ndarray, owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each owner's distinct values, sorted, grouped by owner: (values, owner)."""
    order = np.lexsort((values, owner))
    values, owner = values[order], owner[order]
    keep = np.ones(len(values), dtype=bool)
    keep[1:] = (owner[1:] != owner[:-1]) | (values[1:] != values[:-1])
    return values[keep], owner[keep]


def _grouped_argmin(values: np.ndarray, owner: np.ndarray, groups: int) -> np.ndarray:
    """(groups,) index of each group's first smallest value; ``owner`` sorted, no group empty."""
    starts = _starts(owner, groups)[:-1]
    low = np.minimum.reduceat(values, starts)
    hits = np.flatnonzero(values == low[owner])
    return hits[np.searchsorted(owner[hits], np.arange(groups))]


def _rectangle_sets(point_sets, solve) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``solve(calipers)`` -> (centre, axis, along, across) for the sets of two or more distinct
    points; a single distinct point gives itself, axis x and zero sides."""
    hulls = [_hull(p) for p in point_sets]
    m = len(hulls)
    center, axis = np.zeros((m, 2)), np.tile([1.0, 0.0], (m, 1))
    along, across = np.zeros(m), np.zeros(m)
    many = np.array([len(h) >= 2 for h in hulls], dtype=bool)
    for i in np.flatnonzero(~many).tolist():
        center[i] = hulls[i][0]
    if many.any():
        center[many], axis[many], along[many], across[many] = solve(
            _Calipers([h for h, big in zip(hulls, many) if big]))
    return center, axis, along, across


def aspect_rectangles(point_sets, aspect: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`aspect_rectangle` of many point sets at once: (centre (m, 2), long axis (m, 2),
    length (m,), width (m,)); the same arithmetic, set by set."""
    if not aspect > 0:
        raise ValueError(f"aspect must be > 0, got {aspect!r}")

    def solve(cal: _Calipers):
        groups = len(cal.count)
        ea = cal.edge_angles
        flush, owner = _grouped_unique(np.concatenate([ea, ea + np.pi / 2]) % np.pi,
                                       np.concatenate([cal.edge_owner, cal.edge_owner]))
        first = _starts(owner, groups)
        lo = flush
        hi = np.empty_like(flush)
        hi[:-1] = flush[1:]
        hi[first[1:] - 1] = flush[first[:-1]] + np.pi
        mid = (lo + hi) / 2
        ext = cal.extreme(np.stack([mid, mid + np.pi, mid + np.pi / 2, mid - np.pi / 2], axis=1), owner)
        d1 = cal.vertices[ext[:, 0]] - cal.vertices[ext[:, 1]]
        d2 = cal.vertices[ext[:, 2]] - cal.vertices[ext[:, 3]]
        # f(t) = d1 . (cos t, sin t); aspect g(t) = aspect d2 . (-sin t, cos t)
        P = d1[:, 0] - aspect * d2[:, 1]
        Q = d1[:, 1] + aspect * d2[:, 0]
        root = np.arctan2(-P, Q) % np.pi
        root = np.where(root < lo, root + np.pi, root)
        inside = (root > lo) & (root < hi) & ((P != 0) | (Q != 0))
        candidates = np.concatenate([flush, root[inside]])
        cand_owner = np.concatenate([owner, owner[inside]])
        order = np.argsort(cand_owner, kind="stable")  # a polygon's flush angles, then its roots
        candidates, cand_owner = candidates[order], cand_owner[order]
        ext = cal.extents(np.stack([candidates, candidates + np.pi / 2], axis=1), cand_owner)
        length = np.maximum(ext[:, 0], aspect * ext[:, 1])
        center, u, along, across = cal.rectangles(candidates[_grouped_argmin(length, cand_owner, groups)])
        size = np.maximum(along, aspect * across)
        return center, u, size, size / aspect

    return _rectangle_sets(point_sets, solve)


def aspect_rectangle(points2d: np.ndarray, aspect: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Smallest rectangle with ``length / width == aspect`` that covers the points.

    For the long axis at angle t the covering rectangle of that aspect has length
    ``L(t) = max(E(t), aspect * E(t + pi/2))`` where E is the hull's extent along a direction;
    the rectangle minimising L minimises the area ``L^2 / aspect`` too.

    Why the candidates below are enough: between two consecutive *edge-flush* angles (a hull
    edge parallel to the long side or to the short side) the extreme vertices in the four
    directions u, -u, v, -v do not change, so E(t) and E(t + pi/2) are each ``|d| cos(t - phi)``,
    positive, hence concave on the interval. A concave function has no interior minimum, so the
    minimum of ``max(f, g)`` over the interval lies at an end point (an edge-flush angle) or
    where ``f = g``. The crossing is NOT always an edge-flush angle — two points are covered best
    with the segment along the rectangle's diagonal — so each interval's crossing is solved in
    closed form as well (``f - g = P cos t + Q sin t = 0``) and every candidate is evaluated.

    Parameters
    ----------
    points2d : (k, 2) float, k >= 1
    aspect : float > 0
        Long side over short side of the image (4/3 for the KP-D50).

    Returns
    -------
    center : (2,) float64
    long_axis : (2,) float64, unit; the side of length ``length`` runs along it
    length, width : float, ``length == aspect * width``
    """
    center, axis, length, width = aspect_rectangles([points2d], aspect)
    return center[0], axis[0], float(length[0]), float(width[0])


def min_area_rectangle(points2d: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Minimum-area rectangle covering the points (rotating calipers).

    A minimum-area enclosing rectangle has a side flush with a hull edge (Freeman and
    Shapira 1975): between edge-flush angles the area is a product of two positive concave
    sinusoids, whose minimum lies at an end point. So only the h edge directions are tried.

    Parameters
    ----------
    points2d : (k, 2) float, k >= 1

    Returns
    -------
    center : (2,) float64
    long_axis : (2,) float64, unit, along the longer side
    length, width : float, ``length >= width``
    """
    def solve(cal: _Calipers):
        candidates, owner = _grouped_unique(cal.edge_angles % (np.pi / 2), cal.edge_owner)
        ext = cal.extents(np.stack([candidates, candidates + np.pi / 2], axis=1), owner)
        best = _grouped_argmin(ext[:, 0] * ext[:, 1], owner, len(cal.count))
        return cal.rectangles(candidates[best])

    center, u, along, across = (x[0] for x in _rectangle_sets([points2d], solve))
    if across > along:
        u, along, across = np.array([-u[1], u[0]]), across, along
    return center, u, float(along), float(across)


@dataclass(frozen=True)
class Box:
    """The bounding box of a patch seen along ``front`` (seed 2.5.1, Fig. 2.16).

    center : (3,) float64
        Look-at point: the centre of the covering rectangle, at mid-depth along ``front``.
    front, right, up : (3,) float64
        Unit viewing direction, long side of the rectangle, short side; right-handed as the
        camera needs it: ``right == cross(front, up)``.
    length, width : float
        Rectangle sides along ``right`` and ``up``, ``length == aspect * width``.
    depth : float
        Extent of the points along ``front``.
    """

    center: np.ndarray
    front: np.ndarray
    right: np.ndarray
    up: np.ndarray
    length: float
    width: float
    depth: float


def bounding_boxes(point_sets, fronts, aspect: float) -> list[Box]:
    """:func:`bounding_box` of many point sets (k_i, 3), each seen along its front (3,)."""
    bases = [tangent_basis(np.asarray(f, dtype=np.float64)) for f in fronts]
    sets = [np.asarray(p, dtype=np.float64) for p in point_sets]
    centers, axes, lengths, widths = aspect_rectangles(
        [np.stack([p @ e1, p @ e2], axis=1) for p, (e1, e2) in zip(sets, bases)], aspect)
    boxes = []
    for pts, front, (e1, e2), center2, axis2, length, width in zip(
            sets, fronts, bases, centers, axes, lengths.tolist(), widths.tolist()):
        front = np.asarray(front, dtype=np.float64)
        along = pts @ front
        right = axis2[0] * e1 + axis2[1] * e2
        center = center2[0] * e1 + center2[1] * e2 + front * (along.max() + along.min()) / 2
        boxes.append(Box(center=center, front=front, right=right, up=np.cross(right, front),
                         length=length, width=width, depth=float(along.max() - along.min())))
    return boxes


def bounding_box(points: np.ndarray, front: np.ndarray, aspect: float) -> Box:
    """Box of ``points`` seen along ``front`` whose cross-section is the smallest rectangle of
    ``aspect`` covering the projected points.

    points : (k, 3) float
    front : (3,) float, unit
    aspect : float > 0
    """
    return bounding_boxes([points], [front], aspect)[0]
