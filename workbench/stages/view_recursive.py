"""Recursive bounding-box viewpoints for flat patches (seed 2.5), plus an occlusion check.

For each flat patch, and recursively for its sub-patches (steps 1-2 are the single-viewpoint
solver :func:`workbench.viewpoint.plan_view`, shared with the cell planner):

1. Bounding box (:func:`workbench.bbox.bounding_box`): front = -(unit area-weighted normal sum
   of the sub-patch's faces); right/up so that the smallest rectangle of the sensor's aspect
   covers the vertices projected on the plane perpendicular to front, right along its long
   side. The look-at point is the rectangle's centre at **mid-depth** of the box along front.
2. Line of sight ``O(s) = look_at - s front``: each constraint gives an interval of standoffs
   in closed form (:func:`workbench.viewpoint.standoff_search`), evaluated over every vertex at once; the lowest s
   in their intersection is taken (seed: "we choose the lowest solution position").
3. No admissible s: split the faces (by centroid) at the box's centre plane across its length
   and recurse; a single face that still fails, or a sub-patch at ``max_depth``, is reported
   uncovered with the failing constraint.
4. Occlusion (the dissertation assumes flatness implies visibility; it does not for stepped or
   channel-like parts): rays from the viewpoint to four sample points per own face (centroid
   and the corners pulled 1e-6 m inwards). A face is occluded when any of its rays meets the
   mesh more than 1e-5 m before its sample. Then up to 16 tilted lines of sight (15 and 30 deg,
   8 azimuths; only those moving the viewpoint towards the occluded faces, nearest first, or
   all 8 when the occluded faces lie around the box centre; every face normal kept within
   pi/2 - alpha/2 of the line of sight) are tried with their own box and standoff; the
   view seeing the most area is kept for the faces it sees and the occluded faces become a
   sub-patch of their own (an extra view), down to ``max_depth``. A sub-patch of which nothing
   is visible from any view tried is halved like in step 3; its pieces then try only their own
   straight view (no re-aiming again), which bounds the cost of hopeless regions. Faces that stay
   occluded are uncovered with reason ``occluded``. The ray test is
   :class:`workbench.viewpoint.RayTest`.

Bad input: a patch without faces, with zero area or a zero/NaN normal sum raises InputError
naming the patch. Such a patch cannot come out of a correct merge stage (degenerate faces are
dropped when the mesh is built, and a flat patch's normal sum is never zero), so it signals a
broken upstream artifact that an "uncovered" entry would hide.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import hookimpl
from ..api import Stage
from ..bbox import Box
from ..model import Mesh, Viewpoints
from ..params import Param
from ..sensor import Sensor
from ..viewpoint import (Failure, RayTest, View, plan_view, polygon_samples, tilted_fronts, view_inputs,
                         viewpoints_of)

PARAMS = (
    Param("max_depth", "int", 12, min=1, max=30,
          help="Deepest recursive split of a patch; sub-patches still failing there are uncovered."),
    Param("occlusion", "bool", True,
          help="Cast rays to check that each viewpoint really sees its faces; re-aim or split if not."),
)

class SubPatch:
    """Faces of a (sub-)patch and what the constraints need of them.

    faces : (k,) int64
    triangles : (k, 3, 3) float64
    normals : (k, 3) float64 unit face normals
    areas : (k,) float64
    corners : (3k, 3) float64 every face's corners; corner_normals : (3k, 3) their face normals
    """

    def __init__(self, mesh: Mesh, faces: np.ndarray):
        self.faces = faces
        self.triangles = mesh.triangles[faces]
        self.normals = mesh.face_normals[faces]
        self.areas = mesh.face_areas[faces]
        self.corners = self.triangles.reshape(-1, 3)
        self.corner_normals = np.repeat(self.normals, 3, axis=0)

    @property
    def front(self) -> np.ndarray:
        """(3,) minus the unit area-weighted average normal."""
        s = (self.normals * self.areas[:, None]).sum(axis=0)
        return -s / np.linalg.norm(s)

    def centroids(self) -> np.ndarray:
        return self.triangles.mean(axis=1)

    def plan(self, front: np.ndarray, sensor: Sensor) -> View | Failure:
        """The bounding-box viewpoint of these faces seen along ``front``."""
        return plan_view(self.corners, self.corner_normals, front, sensor)


def faces_visible(rays: RayTest, origin: np.ndarray, sub: SubPatch) -> np.ndarray:
    """(k,) bool: every sample of the face (centroid, corners pulled inwards) is seen from origin."""
    points, _ = polygon_samples(sub.triangles)
    return rays.visible(origin, points, np.repeat(sub.faces, 4)).reshape(-1, 4).all(axis=1)


@dataclass(frozen=True)
class _Item:
    """A sub-patch waiting on the planner's stack.

    extra : it exists because of occlusion (its views are counted as added by occlusion).
    blind : nothing of its parent was visible from any line of sight tried.
    """

    faces: np.ndarray
    depth: int
    extra: bool
    blind: bool


@dataclass
class _View:
    view: View
    visible: np.ndarray
    tilted: bool

    def seen_area(self, sub: SubPatch) -> float:
        return float(sub.areas[self.visible].sum())


class _Planner:
    """The recursion for one run: collects viewpoints, uncovered faces and counters."""

    def __init__(self, mesh: Mesh, sensor: Sensor, max_depth: int, rays: RayTest | None):
        self.mesh, self.sensor, self.max_depth, self.rays = mesh, sensor, max_depth, rays
        self.views: list[tuple] = []
        self.uncovered: list[np.ndarray] = []
        self.reasons: list[str] = []
        self.stats = dict(splits=0, reaims=0, reaim_tries=0, occlusion_splits=0,
                          occlusion_views_added=0)

    def plan_patch(self, patch_id: int, faces: np.ndarray, report) -> None:
        """Plan ``faces`` of patch ``patch_id``; ``report()`` every 32 sub-patches (cancel point)."""
        stack = [_Item(faces, 0, extra=False, blind=False)]
        count = 0
        while stack:
            count += 1
            if count % 32 == 0:
                report()
            item = stack.pop()
            sub = SubPatch(self.mesh, item.faces)
            planned = sub.plan(sub.front, self.sensor)
            if isinstance(planned, Failure):
                self._split(stack, item, sub, planned.box, planned.reason, item.blind)
                continue
            if self.rays is None:
                self._emit(patch_id, planned, item)
                continue
            view, tested = _View(planned, faces_visible(self.rays, planned.position, sub), False), 0
            if view.visible.any() or not item.blind:
                view, tested = self._best_view(sub, view)
            self.stats["reaims"] += view.tilted
            if view.visible.all():
                self._emit(patch_id, view.view, item)
            elif view.visible.any():
                self._emit(patch_id, view.view, item, view.visible)
                hidden = item.faces[~view.visible]
                if item.depth >= self.max_depth:
                    self._give_up(hidden, "occluded: still hidden at the split depth limit "
                                          f"max_depth = {self.max_depth}")
                else:
                    self.stats["occlusion_splits"] += 1
                    stack.append(_Item(hidden, item.depth + 1, extra=True, blind=False))
            else:
                self._split(stack, item, sub, planned.box, "occluded: the part blocks every line "
                            "of sight tried", item.blind or tested > 0)

    def _best_view(self, sub: SubPatch, view: _View) -> tuple[_View, int]:
        """``view`` if it sees every face, else the tilted view seeing the most area.

        Also returns how many tilted views met the constraints and were ray-tested.
        """
        if view.visible.all():
            return view, 0
        best, best_area, tested = view, view.seen_area(sub), 0
        for front in self._tilted_fronts(sub, view):
            self.stats["reaim_tries"] += 1
            planned = sub.plan(front, self.sensor)
            if isinstance(planned, Failure):
                continue
            cand = _View(planned, faces_visible(self.rays, planned.position, sub), True)
            tested += 1
            area = cand.seen_area(sub)
            if area > best_area:
                best, best_area = cand, area
            if cand.visible.all():
                break
        return best, tested

    def _tilted_fronts(self, sub: SubPatch, view: _View) -> list[np.ndarray]:
        """Tilted lines of sight, the viewpoint moved towards the occluded faces first."""
        hidden = ~view.visible
        g = (sub.centroids()[hidden] * sub.areas[hidden, None]).sum(0) / sub.areas[hidden].sum()
        return tilted_fronts(view.view.box, g, sub.normals, self.sensor)

    def _split(self, stack, item: _Item, sub: SubPatch, box: Box, reason: str, blind: bool) -> None:
        """Halve at the box's centre plane across its length, or give up on these faces.

        ``blind``: nothing of ``item`` was visible from its straight view nor from any tilted view
        that met the constraints, so its halves try only their own straight view (re-aiming every
        piece again would cost up to 16 ray casts each).
        """
        if len(item.faces) == 1:
            self._give_up(item.faces, reason)
            return
        if item.depth >= self.max_depth:
            self._give_up(item.faces, f"{reason} (split depth limit max_depth = {self.max_depth})")
            return
        along = (sub.centroids() - box.center) @ box.right
        left = along < 0
        if left.all() or not left.any():
            left = np.zeros(len(along), dtype=bool)
            left[np.argsort(along, kind="stable")[: len(along) // 2]] = True
        self.stats["splits"] += 1
        extra = item.extra or reason.startswith("occluded")
        for part in (item.faces[~left], item.faces[left]):
            stack.append(_Item(part, item.depth + 1, extra=extra, blind=blind))

    def _give_up(self, faces: np.ndarray, reason: str) -> None:
        self.uncovered.append(faces)
        self.reasons.extend([reason] * len(faces))

    def _emit(self, patch_id: int, view: View, item: _Item, keep=None) -> None:
        """Record a viewpoint for ``item``'s faces (only those where ``keep`` is True)."""
        faces = item.faces if keep is None else item.faces[keep]
        self.stats["occlusion_views_added"] += item.extra
        self.views.append((patch_id, view, np.sort(faces)))


def run(inputs, params, progress) -> Viewpoints:
    start = time.perf_counter()
    mesh, patches, sensor = view_inputs(inputs, progress)
    rays = RayTest(mesh) if params["occlusion"] else None
    planner = _Planner(mesh, sensor, params["max_depth"], rays)
    n = len(patches.patches)
    for i, patch in enumerate(patches.patches):
        def report(i=i):
            progress(i, n, f"patch {i + 1}/{n}: {len(planner.views)} viewpoints")

        report()
        planner.plan_patch(patch.id, np.asarray(patch.faces, dtype=np.int64), report)
    progress(n, n, f"{len(planner.views)} viewpoints")

    k = len(planner.views)
    seconds = time.perf_counter() - start
    uncovered = np.concatenate(planner.uncovered) if planner.uncovered else np.zeros(0, np.int64)
    order = np.argsort(uncovered, kind="stable")
    stats = dict(planner.stats, rays=rays.rays if rays else 0, seconds=seconds,
                 viewpoints_per_second=k / seconds if seconds > 0 else 0.0,
                 ray_engine=rays.engine if rays else "")
    return viewpoints_of(planner.views, sensor, "view_recursive", uncovered[order],
                         tuple(planner.reasons[j] for j in order), stats)


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="view", name="view_recursive", run=run, requires=("mesh", "patches", "sensor"),
                   params=PARAMS,
                   help="Bounding-box viewpoint per flat patch, split recursively until FOV, focus "
                        "and resolution hold; occlusion checked by ray casting (seed 2.5)."))
