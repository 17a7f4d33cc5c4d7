"""Independent coverage verifier: what do the chosen viewpoints really see?

Shares no code with the planners (only :mod:`workbench.sensor` and :mod:`workbench.model`),
so a planner bug cannot hide itself. Every face is sampled (area-weighted, deterministic,
plus its corners pulled 1e-6 of the way to the centroid so they belong to it), and each
sample is tested against every chosen viewpoint, in this order:

1. ``facing``      (O - p) . n > 0
2. ``frustum``     z > 0, |x / z| <= tan(alpha / 2), |y / z| <= tan(alpha / 2) / aspect in the
                   camera frame of :meth:`Viewpoints.T_part_camera`
3. ``focus``       depth z along the optical axis within [D2, D1]
4. ``resolution``  |O - (p + H n)| <= R
5. ``occluded``    the first hit of the ray from O towards p (trimesh + embree) is the sample's
                   own face or lies no nearer than |p - O| - tolerance

Rays are cast only for samples that pass 1-4, in blocks of at most ``chunk`` rays, so memory
stays bounded on large meshes. A sample is covered when one viewpoint passes all five tests.
For a face not fully covered, the reason is the first failing test of the viewpoint that got
furthest through the list on one of the face's uncovered samples; ``no viewpoint`` when no
chosen viewpoint was planned for the face (or its patch) and none even had it in view.

The comparisons allow a relative slack of 1e-9 so that points a planner put exactly on a
boundary (a field-of-view edge, the resolution sphere) are not lost to rounding.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import hookimpl
from ..api import Stage
from ..model import Coverage, Mesh, Patches, Selection, Viewpoints
from ..params import Param
from ..raycast import part_rays

PARAMS = (
    Param("density", "float", 2000.0, unit="1/m^2", min=10.0, max=1e6,
          help="Sample points per square metre of surface."),
    Param("min_per_face", "int", 3, min=1, max=50,
          help="Fewest interior sample points on any face (its three corners come on top)."),
    Param("chunk", "int", 100_000, min=1000, max=1_000_000,
          help="Most samples tested, and rays cast, at once; bounds memory."),
    Param("tolerance", "float", 0.0, unit="m", min=0.0, max=1.0,
          help="A hit nearer than the sample by more than this occludes it; "
               "0 uses 1e-6 x part size + 1e-7 m."),
)

TESTS = ("facing", "frustum", "focus", "resolution", "occluded")
"""The tests in the order they run; a sample's level is how many it passed (5 = seen)."""

SEEN = len(TESTS)
SLACK = 1e-9
CORNER_PULL = 1e-6
INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (n, 3) arrays (or (n, 3) with (3,)), in a fixed order."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def sample_faces(triangles: np.ndarray, areas: np.ndarray, density: float,
                 min_per_face: int) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic area-weighted samples on every face.

    Face f gets ``max(min_per_face, round(density * area_f))`` interior points from a
    Fibonacci lattice ((i + 1/2) / n, frac((i + 1/2) / phi)) mapped uniformly onto the
    triangle, plus its three corners moved 1e-6 of the way to the centroid.

    triangles : (m, 3, 3) float64
    areas : (m,) float64
    Returns points : (N, 3) float64 and face : (N,) int64, the face of each point.
    """
    m = len(triangles)
    counts = np.maximum(min_per_face, np.rint(areas * density)).astype(np.int64)
    face_in = np.repeat(np.arange(m, dtype=np.int64), counts)
    n = counts[face_in].astype(np.float64)
    i = np.arange(len(face_in), dtype=np.float64) - np.repeat(np.cumsum(counts) - counts, counts)
    root_u = np.sqrt((i + 0.5) / n)
    v = ((i + 0.5) * INV_PHI) % 1.0
    bary = np.stack([1.0 - root_u, root_u * (1.0 - v), root_u * v], axis=1)
    tri = triangles[face_in]
    interior = (bary[:, 0, None] * tri[:, 0] + bary[:, 1, None] * tri[:, 1]
                + bary[:, 2, None] * tri[:, 2])
    centroid = triangles.mean(axis=1)
    corners = (triangles + CORNER_PULL * (centroid[:, None, :] - triangles)).reshape(-1, 3)
    face_corner = np.repeat(np.arange(m, dtype=np.int64), 3)
    return np.concatenate([interior, corners]), np.concatenate([face_in, face_corner])


class _Camera:
    """One chosen viewpoint with the sensor's limits, testing blocks of samples."""

    def __init__(self, viewpoints: Viewpoints, i: int):
        sensor = viewpoints.sensor
        T = viewpoints.T_part_camera(i)
        self.origin = T[:3, 3].copy()
        self.axes = T[:3, :3].T.copy()  # rows: x right, y down, z forward
        self.tan_x = sensor.tan_half
        self.tan_y = sensor.tan_half / sensor.aspect
        self.near, self.far = sensor.D2, sensor.D1
        self.H, self.R = sensor.H, sensor.R

    def camera_coords(self, p: np.ndarray) -> np.ndarray:
        """(n, 3) camera-frame coordinates of part-frame points p : (n, 3)."""
        d = p - self.origin
        return np.stack([_dot(d, self.axes[0]), _dot(d, self.axes[1]), _dot(d, self.axes[2])], 1)

    def ball_excess(self, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(n,) |O - (p + H n)| - R: positive outside the resolution ball."""
        c = self.origin - (p + self.H * n)
        return np.sqrt(_dot(c, c)) - self.R

    def geometric_level(self, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(n,) int8 number of tests 1-4 passed, in order, by points p with normals n."""
        level = np.zeros(len(p), np.int8)
        idx = np.flatnonzero(_dot(self.origin - p, n) > 0.0)
        level[idx] = 1
        c = self.camera_coords(p[idx])
        z = c[:, 2]
        slack = 1.0 + SLACK
        inside = ((z > 0.0) & (np.abs(c[:, 0]) <= self.tan_x * slack * z)
                  & (np.abs(c[:, 1]) <= self.tan_y * slack * z))
        idx, z = idx[inside], z[inside]
        level[idx] = 2
        focus = (z >= self.near * (1.0 - SLACK)) & (z <= self.far * slack)
        idx = idx[focus]
        level[idx] = 3
        idx = idx[self.ball_excess(p[idx], n[idx]) <= SLACK * self.R]
        level[idx] = 4
        return level


def _blockers(ray, triangles: np.ndarray, origin: np.ndarray, p: np.ndarray,
              own: np.ndarray, tolerance: float) -> np.ndarray:
    """(n,) int64 face that hides each point p : (n, 3) from ``origin``, or -1.

    Embree finds the first face hit (in float32); its distance is recomputed in float64 as
    the ray's crossing of that face's plane, clamped to the face's extent along the ray.
    """
    d = p - origin
    dist = np.sqrt(_dot(d, d))
    d = d / dist[:, None]
    hit = np.asarray(ray.intersects_first(np.broadcast_to(origin, d.shape), d), dtype=np.int64)
    out = np.full(len(p), -1, np.int64)
    cand = np.flatnonzero((hit >= 0) & (hit != own))
    if len(cand) == 0:
        return out
    h, dc = hit[cand], d[cand]
    tri = triangles[h]
    along = np.stack([_dot(tri[:, k] - origin, dc) for k in range(3)], axis=1)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _dot(tri[:, 0] - origin, normal) / _dot(dc, normal)
    lo, hi = along.min(axis=1), along.max(axis=1)
    t = np.where(np.isfinite(t), np.clip(t, lo, hi), lo)
    hidden = t < dist[cand] - tolerance
    out[cand[hidden]] = h[hidden]
    return out


def _reasons(mesh: Mesh, patches: Patches, viewpoints: Viewpoints, chosen: np.ndarray,
             faces: np.ndarray, points: np.ndarray, sample_face: np.ndarray,
             covered: np.ndarray, best_level: np.ndarray, best_view: np.ndarray,
             best_blocker: np.ndarray) -> tuple[str, ...]:
    """One reason per face in ``faces`` (each with an uncovered sample)."""
    if len(chosen) == 0:
        return ("no viewpoint: none chosen",) * len(faces)
    sensor = viewpoints.sensor
    # representative sample per face: the uncovered one that got furthest (first on ties)
    un = np.flatnonzero(~covered)
    order = np.lexsort((un, -best_level[un].astype(np.int64), sample_face[un]))
    ranked = un[order]
    first = np.searchsorted(sample_face[ranked], faces)
    rep = ranked[first]
    level = best_level[rep].astype(np.int64)
    view = chosen[best_view[rep]]

    planned = np.zeros(len(mesh.faces), bool)
    planned_patches = np.zeros(len(patches.patches), bool)
    for v in chosen:
        planned[np.asarray(viewpoints.faces[v], np.int64)] = True
        if 0 <= viewpoints.patch[v] < len(planned_patches):
            planned_patches[viewpoints.patch[v]] = True
    patch = patches.patch_of_face[faces]
    near = planned[faces] | planned_patches[patch]
    planner_reason = dict(zip(viewpoints.uncovered_faces.tolist(), viewpoints.uncovered_reasons))

    p, n = points[rep], mesh.face_normals[faces]
    cameras: dict[int, _Camera] = {}
    out = []
    for k, f in enumerate(faces.tolist()):
        v, lv = int(view[k]), int(level[k])
        if lv <= 1 and not near[k]:
            text = f"no viewpoint: none planned for face {f} (patch {int(patch[k])})"
            if f in planner_reason:
                text += f"; planner: {planner_reason[f]}"
            out.append(text)
            continue
        if v not in cameras:
            cameras[v] = _Camera(viewpoints, v)
        cam = cameras[v]
        if lv == 0:
            if not n[k].any():
                out.append(f"facing: face {f} is degenerate (no normal)")
                continue
            to_cam = cam.origin - p[k]
            cos = float(_dot(to_cam, n[k]) / np.sqrt(_dot(to_cam, to_cam)))
            angle = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
            out.append(f"facing: turned away from viewpoint {v} ({angle:.1f} deg from its normal)")
        elif lv == 1:
            x, y, z = cam.camera_coords(p[k:k + 1])[0]
            where = "behind the camera" if z <= 0 else (
                f"|x/z| {abs(x / z):.3f} vs {cam.tan_x:.3f}, |y/z| {abs(y / z):.3f} vs {cam.tan_y:.3f}")
            out.append(f"frustum: outside the image of viewpoint {v} ({where})")
        elif lv == 2:
            z = cam.camera_coords(p[k:k + 1])[0, 2]
            out.append(f"focus: depth {z:.3f} m from viewpoint {v} outside "
                       f"[{sensor.D2:.3f}, {sensor.D1:.3f}] m")
        elif lv == 3:
            excess = float(cam.ball_excess(p[k:k + 1], n[k:k + 1])[0])
            out.append(f"resolution: viewpoint {v} is {excess:.3f} m outside the resolution ball "
                       f"(R {sensor.R:.3f} m)")
        else:
            out.append(f"occluded: blocked by face {int(best_blocker[rep[k]])} from viewpoint {v}")
    return tuple(out)


def verify(mesh: Mesh, patches: Patches, viewpoints: Viewpoints, selection: Selection,
           params: dict, progress) -> Coverage:
    """Coverage of ``mesh`` by the viewpoints in ``selection`` (see the module docstring)."""
    t0 = time.perf_counter()
    m = len(mesh.faces)
    if len(patches.patch_of_face) != m:
        raise ValueError(f"patches cover {len(patches.patch_of_face)} faces, the mesh has {m}")
    chosen = np.asarray(selection.chosen, np.int64)
    if len(chosen) and (chosen.min() < 0 or chosen.max() >= len(viewpoints)):
        raise ValueError(f"selection chooses viewpoint {int(chosen.max())}, "
                         f"but there are only {len(viewpoints)}")
    chunk = int(params["chunk"])
    scale = float(np.linalg.norm(mesh.extent))
    tolerance = float(params["tolerance"]) or 1e-6 * scale + 1e-7

    triangles, areas, normals = mesh.triangles, mesh.face_areas, mesh.face_normals
    points, sample_face = sample_faces(triangles, areas, float(params["density"]),
                                       int(params["min_per_face"]))
    total = len(points)
    progress(0, 1, f"{total} samples on {m} faces")
    ray = part_rays(mesh)
    embree = type(ray).__module__.endswith("ray_pyembree")
    if not embree:
        progress.warn("embree is not installed: ray casting uses trimesh's slow fallback")

    covered = np.zeros(total, bool)
    best_level = np.full(total, -1, np.int8)
    best_view = np.zeros(total, np.int64)  # index into chosen
    best_blocker = np.full(total, -1, np.int64)
    seen = {}
    rays = peak = 0
    blocks = range(0, total, chunk)
    steps = max(1, len(chosen) * len(blocks))
    for j, vid in enumerate(chosen.tolist()):
        cam = _Camera(viewpoints, vid)
        seen_here = 0
        for b, start in enumerate(blocks):
            progress(j * len(blocks) + b, steps,
                     f"viewpoint {vid}: samples {start}-{min(total, start + chunk)} of {total}")
            sl = slice(start, start + chunk)
            p, faces = points[sl], sample_face[sl]
            level = cam.geometric_level(p, normals[faces])
            cast = np.flatnonzero(level == SEEN - 1)
            blocker = np.full(len(p), -1, np.int64)
            if len(cast):
                blocker[cast] = _blockers(ray, triangles, cam.origin, p[cast], faces[cast], tolerance)
                level[cast[blocker[cast] < 0]] = SEEN
                rays += len(cast)
                peak = max(peak, len(cast))
            better = np.flatnonzero(level > best_level[sl])
            best_level[start + better] = level[better]
            best_view[start + better] = j
            best_blocker[start + better] = blocker[better]
            hit = level == SEEN
            covered[sl] |= hit
            seen_here += int(hit.sum())
        seen[vid] = seen_here
    progress(steps, steps, "coverage computed")

    per_face = np.bincount(sample_face, minlength=m).astype(np.float64)
    face_fraction = np.bincount(sample_face, weights=covered, minlength=m) / per_face
    covered_area = areas * face_fraction
    total_area = float(areas.sum())
    area_percent = min(100.0, 100.0 * float(covered_area.sum()) / total_area) if total_area > 0 else 0.0
    k = len(patches.patches)
    patch_area = np.bincount(patches.patch_of_face, weights=areas, minlength=k)
    patch_covered = np.bincount(patches.patch_of_face, weights=covered_area, minlength=k)
    patch_percent = np.divide(100.0 * patch_covered, patch_area, out=np.zeros(k), where=patch_area > 0)

    uncovered = np.flatnonzero(face_fraction < 1.0).astype(np.int64)
    reasons = _reasons(mesh, patches, viewpoints, chosen, uncovered, points, sample_face, covered,
                       best_level, best_view, best_blocker)

    planned_un = np.unique(np.asarray(viewpoints.uncovered_faces, np.int64))
    planned_un_area = float(areas[planned_un].sum())
    coverable = total_area - planned_un_area
    # nothing coverable: vacuously all of it is covered
    coverable_percent = 100.0 * float(covered_area.sum()) / coverable if coverable > 0 else 100.0
    first_failure = {name: 0 for name in (*TESTS, "no viewpoint")}
    for r in reasons:
        first_failure[r.split(":", 1)[0]] += 1
    stats = {
        "seconds": time.perf_counter() - t0,
        "rays": rays,
        "peak_chunk": peak,
        "samples": total,
        "covered_area": float(covered_area.sum()),
        "total_area": total_area,
        "planned_uncovered_area": planned_un_area,
        "coverable_percent": min(100.0, coverable_percent),
        "seen_by_viewpoint": seen,
        "uncovered_by_reason": first_failure,
        "tolerance": tolerance,
        "embree": embree,
    }
    return Coverage(face_fraction=face_fraction, area_percent=area_percent,
                    patch_percent=patch_percent, uncovered_faces=uncovered,
                    uncovered_reasons=reasons, samples=total, rays=rays, stats=stats)


def run(inputs, params, progress) -> Coverage:
    return verify(inputs["mesh"], inputs["patches"], inputs["viewpoints"], inputs["selection"],
                  params, progress)


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="verify", name="verify", run=run,
                   requires=("mesh", "patches", "viewpoints", "selection"), params=PARAMS,
                   help="Check coverage independently: sample every face, test facing, field of "
                        "view, focus, resolution and occlusion (ray casting) per chosen viewpoint."))
