"""One viewpoint for a set of surface points: bounding box, exact standoff, occlusion (seed 2.5).

The planners build on two pieces:

- :func:`plan_view` — the bounding-box viewpoint of a set of surface points with their normals,
  seen along ``front``: the box of :func:`workbench.bbox.bounding_box` and the lowest standoff on
  its line of sight that meets field of view, focus and resolution
  (:func:`standoff_search`), or the failing constraint with its reason. No splitting here:
  that is the recursive planner's business.
- :func:`check_patches` and :func:`flatness_warning` — the input checks every planner makes.
- :class:`RayTest` — whether sample points are seen from a viewpoint, by ray casting against
  the whole mesh (trimesh; embree when installed), with :func:`polygon_samples` giving the
  samples of triangles or clipped polygons, and :func:`tilted_fronts` the lines of sight to try
  when the straight one is blocked.

The verifier shares none of this code on purpose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .bbox import Box, bounding_boxes
from .errors import InputError
from .model import Mesh, Patches, Viewpoints
from .raycast import part_rays
from .sensor import Sensor

RAY_CHUNK = 200_000
"""Rays per call to the ray caster, bounding memory."""
SAMPLE_PULL = 1e-6
"""Polygon corner samples are moved this far (metres) towards the polygon's centroid."""
HIT_TOLERANCE = 1e-5
"""A hit this close (metres) before the sample counts as the sample itself (embree is float32)."""

TILTS = np.radians([15.0, 30.0])
"""Tilts of the line of sight tried against occlusion."""
AZIMUTHS = 8
"""Directions of tilt tried, evenly spaced around the line of sight."""

CONSTRAINTS = ("fov", "focus", "resolution")
"""The constraints :func:`standoff_search` checks, in the order of its lower limits."""


@dataclass(frozen=True)
class Standoff:
    """Result of the line-of-sight search.

    standoff : float
        Lowest admissible standoff (metres), NaN when there is none.
    bound_by : str
        ``fov``, ``focus`` or ``resolution``: whose lower limit set the standoff.
    reason : str
        Why no standoff exists ("" when one does), starting with the failing constraint.
    """

    standoff: float
    bound_by: str = ""
    reason: str = ""


@dataclass(frozen=True)
class View:
    """An admissible viewpoint: ``position = box.center - standoff * box.front``.

    position, direction, up : (3,) float64
        Front nodal point; unit optical axis (``box.front``); unit image up (``box.up``).
    standoff : float
        Distance from the viewpoint to the look-at point along the axis, metres.
    bound_by : str
        The constraint whose lower limit set the standoff.
    box : Box
        The bounding box it was planned on.
    """

    position: np.ndarray
    direction: np.ndarray
    up: np.ndarray
    standoff: float
    bound_by: str
    box: Box


@dataclass(frozen=True)
class Failure:
    """No standoff on the box's line of sight meets every constraint.

    constraint : str
        ``fov``, ``focus`` or ``resolution``.
    reason : str
        One line starting with the constraint, with the numbers that failed.
    box : Box
        The bounding box that was tried (a planner may split at its centre plane).
    """

    constraint: str
    reason: str
    box: Box


def standoff_search(box: Box, points: np.ndarray, normals: np.ndarray, sensor: Sensor) -> Standoff:
    """Lowest standoff s on ``box.center - s * box.front`` meeting FOV, focus and resolution.

    points : (k, 3) float
        Surface points to see (the corners of every triangle, or of every clipped polygon).
    normals : (k, 3) float
        Unit normal of the face each point belongs to (a vertex shared by several faces
        appears once per face).

    With x, y, z the coordinates of a point p relative to the look-at point along right, up,
    front, its depth from the viewpoint is ``z + s``, and

    - FOV (perspective; eq. 2.19 is the flat case): ``max(|x|, aspect |y|) <= tan(alpha/2)(z + s)``
      gives ``s >= max(|x|, aspect |y|) / tan(alpha/2) - z``;
    - focus: ``D2 <= z + s <= D1`` gives ``D2 - min z <= s <= D1 - max z``;
    - resolution, for every point-normal pair (p, n): ``|O(s) - (p + H n)| <= R`` is
      ``s^2 - 2 b s + |w|^2 - R^2 <= 0`` with ``w = look_at - p - H n``, ``b = w . front``, an
      interval around b. The corners suffice: for one planar polygon the admissible p form a
      ball, which is convex.

    The intervals are intersected exactly; no discrete search is needed.
    """
    rel = points - box.center
    x, y, z = rel @ box.right, rel @ box.up, rel @ box.front
    fov_lo = float((np.maximum(np.abs(x), sensor.aspect * np.abs(y)) / sensor.tan_half - z).max())
    focus_lo, focus_hi = sensor.D2 - float(z.min()), sensor.D1 - float(z.max())
    if focus_lo > focus_hi:
        return Standoff(math.nan, reason=f"focus: depth {z.max() - z.min():.3g} m exceeds "
                                         f"D1 - D2 = {sensor.D1 - sensor.D2:.3g} m")
    w = box.center - points - sensor.H * normals
    b = w @ box.front
    disc = b * b - np.einsum("ij,ij->i", w, w) + sensor.R ** 2
    if (disc < 0).any():
        return Standoff(math.nan, reason="resolution: the line of sight misses the resolution ball "
                                         f"(R = {sensor.R:.3g} m) of {int((disc < 0).sum())} "
                                         "surface point(s)")
    root = np.sqrt(disc)
    res_lo, res_hi = float((b - root).max()), float((b + root).min())
    if res_lo > res_hi:
        return Standoff(math.nan, reason="resolution: the points' resolution balls share no "
                                         "point of the line of sight")
    lows = (fov_lo, focus_lo, res_lo)
    lo, hi = max(lows), min(focus_hi, res_hi)
    if lo > hi + 1e-12 * max(1.0, abs(hi)):
        if fov_lo > focus_hi:
            reason = (f"fov: the box ({box.length:.3g} x {box.width:.3g} m) needs standoff "
                      f"{fov_lo:.3g} m, beyond the far focus limit {focus_hi:.3g} m")
        elif fov_lo > res_hi:
            reason = (f"fov: the box ({box.length:.3g} x {box.width:.3g} m) needs standoff "
                      f"{fov_lo:.3g} m, beyond the resolution limit {res_hi:.3g} m")
        else:
            reason = (f"resolution: the resolution balls allow standoffs [{res_lo:.3g}, "
                      f"{res_hi:.3g}] m, focus needs [{focus_lo:.3g}, {focus_hi:.3g}] m")
        return Standoff(math.nan, reason=reason)
    return Standoff(lo, bound_by=CONSTRAINTS[int(np.argmax(lows))])


def plan_views(items, sensor: Sensor) -> list[View | Failure]:
    """:func:`plan_view` of many ``(points, normals, front)`` at once (the boxes in one batch)."""
    items = [(np.asarray(p, dtype=np.float64).reshape(-1, 3), np.asarray(n, dtype=np.float64).reshape(-1, 3), f)
             for p, n, f in items]
    boxes = bounding_boxes([p for p, _, _ in items], [f for _, _, f in items], sensor.aspect)
    out: list[View | Failure] = []
    for box, (points, normals, _) in zip(boxes, items):
        found = standoff_search(box, points, normals, sensor)
        if found.reason:
            out.append(Failure(found.reason.split(":", 1)[0], found.reason, box))
        else:
            out.append(View(box.center - found.standoff * box.front, box.front, box.up, found.standoff,
                            found.bound_by, box))
    return out


def plan_view(points: np.ndarray, normals: np.ndarray, front: np.ndarray,
              sensor: Sensor) -> View | Failure:
    """The bounding-box viewpoint of ``points`` seen along ``front``, with no split.

    points : (k, 3) float, k >= 1
        Surface points that must all be seen (polygon corners).
    normals : (k, 3) float
        Unit normal of the face of each point.
    front : (3,) float, unit
        Viewing direction, usually minus the area-weighted average normal.

    Returns a :class:`View` at the lowest admissible standoff, or a :class:`Failure` naming the
    constraint (``fov``, ``focus``, ``resolution``) and why.
    """
    return plan_views([(points, normals, front)], sensor)[0]


def polygon_samples(polygons: np.ndarray, count: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of convex polygons: the vertex centroid, then every corner pulled
    ``SAMPLE_PULL`` (at most half-way) towards it, so each sample lies inside its polygon.

    polygons : (k, v, 3) float
        Corners; polygon i uses the first ``count[i]`` of them (all v when ``count`` is None).
    count : (k,) int or None

    Returns points : (q, 3) float64, polygon i's ``count[i] + 1`` samples in a row, and
    polygon : (q,) int64, the polygon of each sample.
    """
    k, v = polygons.shape[:2]
    count = np.full(k, v, dtype=np.int64) if count is None else np.asarray(count, dtype=np.int64)
    used = np.arange(v)[None, :] < count[:, None]
    c = (polygons * used[..., None]).sum(axis=1, keepdims=True) / count[:, None, None]
    to_c = c - polygons
    dist = np.linalg.norm(to_c, axis=2, keepdims=True)
    step = np.minimum(SAMPLE_PULL, dist / 2) / np.where(dist > 0, dist, 1.0)
    samples = np.concatenate([c, polygons + to_c * step], axis=1)
    keep = np.concatenate([np.ones((k, 1), dtype=bool), used], axis=1)
    return samples[keep], np.repeat(np.arange(k, dtype=np.int64), count + 1)


def tilted_fronts(box: Box, hidden_at: np.ndarray, normals: np.ndarray, sensor: Sensor) -> list[np.ndarray]:
    """Lines of sight tilted from ``box.front`` by each of ``TILTS``, in ``AZIMUTHS`` directions.

    Only tilts moving the viewpoint towards ``hidden_at`` (the centre of what is occluded,
    (3,)) are returned, nearest first; all of them when it lies within 5 % of the box length
    of the box's axis (no side to prefer). A front is kept only if every normal in ``normals``
    (k, 3) stays within pi/2 - alpha/2 of it (eq. 2.20).
    """
    g = hidden_at - box.center
    g = g - (g @ box.front) * box.front
    az = 2 * np.pi * np.arange(AZIMUTHS) / AZIMUTHS
    lateral = np.cos(az)[:, None] * box.right + np.sin(az)[:, None] * box.up
    gn = np.linalg.norm(g)
    # the viewpoint moves by -s sin(tilt) lateral: towards g when lateral . g < 0
    toward = -(lateral @ g) / gn if gn > 0.05 * box.length else np.zeros(AZIMUTHS)
    order = [i for i in np.argsort(-toward, kind="stable") if toward[i] >= -1e-9]
    cone_cos = math.sin(sensor.alpha / 2)  # cos(pi/2 - alpha/2), eq. 2.20
    fronts = []
    for tilt in TILTS:
        for i in order:
            f = math.cos(tilt) * box.front + math.sin(tilt) * lateral[i]
            if (-(normals @ f)).min() >= cone_cos:
                fronts.append(f)
    return fronts


class RayTest:
    """Occlusion test against the whole mesh (trimesh; embree when installed).

    ``engine`` names the ray caster; ``rays`` counts the rays cast so far.
    """

    def __init__(self, mesh: Mesh):
        intersector = part_rays(mesh)
        self._ray = intersector
        self.engine = type(intersector).__module__.rsplit(".", 1)[-1]
        self._v0 = mesh.triangles[:, 0]
        self._normals = mesh.face_normals
        self.rays = 0

    def visible(self, origins: np.ndarray, points: np.ndarray, owner: np.ndarray) -> np.ndarray:
        """(q,) bool: the ray from the origin to each point meets no other face before it.

        origins : (3,) or (q, 3) float
            One viewpoint for all points, or one per point.
        points : (q, 3) float
            Samples, each inside its face ``owner``.
        owner : (q,) int
            Mesh face of each sample; a hit on it, or no nearer than ``HIT_TOLERANCE`` before
            the sample (on another face's plane), does not occlude.
        """
        origins = np.broadcast_to(np.asarray(origins, dtype=np.float64), points.shape)
        ok = np.empty(len(points), dtype=bool)
        for start in range(0, len(points), RAY_CHUNK):
            stop = min(start + RAY_CHUNK, len(points))
            o = origins[start:stop]
            d = points[start:stop] - o
            dist = np.linalg.norm(d, axis=1)
            d /= dist[:, None]
            hit = self._ray.intersects_first(np.ascontiguousarray(o), d)
            self.rays += len(d)
            clear = (hit < 0) | (hit == owner[start:stop])
            other = np.flatnonzero(~clear)
            if len(other):
                h = hit[other]
                n = self._normals[h]
                denom = np.einsum("ij,ij->i", d[other], n)
                num = np.einsum("ij,ij->i", self._v0[h] - o[other], n)
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = np.where(np.abs(denom) > 1e-12, num / denom, -np.inf)
                clear[other] = t >= dist[other] - HIT_TOLERANCE
            ok[start:stop] = clear
        return ok


def view_inputs(inputs: dict, progress) -> tuple[Mesh, Patches, Sensor]:
    """A view stage's mesh, patches and sensor, after :func:`check_patches`, with the eq. 2.20
    :func:`flatness_warning` reported through ``progress``."""
    mesh, patches, sensor = inputs["mesh"], inputs["patches"], inputs["sensor"]
    check_patches(mesh, patches)
    warning = flatness_warning(patches, sensor)
    if warning:
        progress.warn(warning)
    return mesh, patches, sensor


def viewpoints_of(views: list[tuple[int, View, np.ndarray]], sensor: Sensor, method: str,
                  uncovered_faces: np.ndarray, uncovered_reasons: tuple, stats: dict,
                  **fields) -> Viewpoints:
    """The Viewpoints artifact of planned ``(patch id, View, faces : (f,) int)`` in order;
    ``fields`` are the method's own (``cells``, ``cell_patch``)."""
    k = len(views)
    return Viewpoints(
        positions=np.array([v.position for _, v, _ in views], dtype=np.float64).reshape(k, 3),
        directions=np.array([v.direction for _, v, _ in views], dtype=np.float64).reshape(k, 3),
        ups=np.array([v.up for _, v, _ in views], dtype=np.float64).reshape(k, 3),
        standoffs=np.array([v.standoff for _, v, _ in views], dtype=np.float64).reshape(k),
        patch=np.array([pid for pid, _, _ in views], dtype=np.int64).reshape(k),
        faces=tuple(np.asarray(f, dtype=np.int64) for _, _, f in views),
        bound_by=tuple(v.bound_by for _, v, _ in views),
        sensor=sensor,
        uncovered_faces=np.asarray(uncovered_faces, dtype=np.int64),
        uncovered_reasons=tuple(uncovered_reasons),
        method=method,
        stats=stats,
        **fields,
    )


def check_patches(mesh: Mesh, patches: Patches) -> None:
    """Raise InputError naming the patch when it has no faces, bad face indices, a NaN normal,
    zero area or a zero normal sum.

    Such a patch cannot come out of a correct merge stage (degenerate faces are dropped when the
    mesh is built, and a flat patch's normal sum is never zero), so it signals a broken upstream
    artifact that an "uncovered" entry would hide.
    """
    m = len(mesh.faces)
    for p in patches.patches:
        where = f"patch {p.id}"
        if len(p.faces) == 0:
            raise InputError("patch has no faces", path="patches", where=where)
        if p.faces.min() < 0 or p.faces.max() >= m:
            raise InputError(f"face index out of range 0..{m - 1}", path="patches", where=where)
        if not np.isfinite(p.normal_sum).all():
            raise InputError("patch normal is NaN", path="patches", where=where)
        area = float(mesh.face_areas[p.faces].sum())
        if not (area > 0 and np.linalg.norm(p.normal_sum) > 0):
            raise InputError(f"patch has zero area or a zero normal sum (area {area:.3g} m^2); "
                             "it has no viewing direction", path="patches", where=where)


def flatness_warning(patches: Patches, sensor: Sensor) -> str:
    """The eq. 2.20 warning when ``theta_th`` exceeds pi/2 - alpha/2, else ""."""
    limit = math.pi / 2 - sensor.alpha / 2
    if patches.theta_th <= limit + 1e-12:
        return ""
    return (f"flatness threshold theta_th = {math.degrees(patches.theta_th):.1f} deg exceeds "
            f"pi/2 - alpha/2 = {math.degrees(limit):.1f} deg (eq. 2.20): faces tilted by more "
            "than that from the line of sight may face away from or graze the camera at the "
            "image border, so their visibility is no longer guaranteed")
