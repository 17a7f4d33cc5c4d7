"""The independent coverage verifier on hand-built scenes with hand-computed answers."""

from __future__ import annotations

import ast
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workbench import hookimpl
from workbench.api import Progress, Stage
from workbench.model import Mesh, Patch, Patches, Selection, Viewpoints
from workbench.params import resolve
from workbench.sensor import KP_D50
from workbench.stages import verify as verify_stage
from workbench.stages.verify import PARAMS, sample_faces, verify

ROOT = Path(__file__).resolve().parents[1]
TAN_X = math.tan(KP_D50.alpha / 2)           # 0.2679: half field per metre, long side
TAN_Y = TAN_X / KP_D50.aspect                # 0.2010: short side


def plate(lx, ly, nx=1, ny=1, centre=(0.0, 0.0, 0.0), e1=(1, 0, 0), e2=(0, 1, 0)):
    """Vertices and faces of an lx x ly grid plate spanned by e1, e2 (normal e1 x e2)."""
    u = np.linspace(-lx / 2, lx / 2, nx + 1)
    w = np.linspace(-ly / 2, ly / 2, ny + 1)
    U, W = np.meshgrid(u, w, indexing="ij")
    v = (np.asarray(centre, float) + U.reshape(-1, 1) * np.asarray(e1, float)
         + W.reshape(-1, 1) * np.asarray(e2, float))
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return v, f


def mesh_of(*parts):
    """One Mesh from (vertices, faces) parts and patch_of_face = index of the part."""
    verts, faces, patch = [], [], []
    offset = 0
    for i, (v, f) in enumerate(parts):
        verts.append(v)
        faces.append(f + offset)
        patch.append(np.full(len(f), i, np.int64))
        offset += len(v)
    mesh = Mesh(np.concatenate(verts), np.concatenate(faces).astype(np.int64))
    return mesh, patches_of(mesh, np.concatenate(patch))


def patches_of(mesh, patch_of_face):
    out = []
    for i in range(int(patch_of_face.max()) + 1):
        faces = np.flatnonzero(patch_of_face == i)
        ns = (mesh.face_normals[faces] * mesh.face_areas[faces, None]).sum(0)
        out.append(Patch(i, faces, np.array([i]), ns, float(mesh.face_areas[faces].sum()), 0.0))
    return Patches(tuple(out), patch_of_face, math.radians(45))


def views(positions, targets, ups, patch=None, faces=None, sensor=KP_D50, uncovered=()):
    """Viewpoints from positions looking at targets; ``uncovered``: (face, reason) pairs."""
    positions = np.asarray(positions, float).reshape(-1, 3)
    d = np.asarray(targets, float).reshape(-1, 3) - positions
    standoffs = np.linalg.norm(d, axis=1)
    d /= standoffs[:, None]
    k = len(positions)
    return Viewpoints(
        positions=positions, directions=d, ups=np.asarray(ups, float).reshape(-1, 3),
        standoffs=standoffs,
        patch=np.zeros(k, np.int64) if patch is None else np.asarray(patch, np.int64),
        faces=faces if faces is not None else (np.zeros(0, np.int64),) * k,
        bound_by=("fov",) * k, sensor=sensor,
        uncovered_faces=np.array([f for f, _ in uncovered], np.int64),
        uncovered_reasons=tuple(r for _, r in uncovered), method="test")


def check(mesh, patches, vps, chosen=None, **params):
    chosen = np.arange(len(vps)) if chosen is None else np.asarray(chosen, np.int64)
    sel = Selection(chosen=chosen.astype(np.int64), method="all", status="all")
    cov = verify(mesh, patches, vps, sel, resolve(PARAMS, params, "verify"), Progress())
    cov.validate()
    return cov


def reasons_of(cov):
    return {r.split(":")[0] for r in cov.uncovered_reasons}


@pytest.fixture
def flat():
    """0.3 x 0.2 m plate at z = 0, normal +z, long side along x (two triangles)."""
    return mesh_of(plate(0.3, 0.2))


def look_down(height):
    return views([0, 0, height], [0, 0, 0], [0, 1, 0])


# ---- sampling -------------------------------------------------------------------------
def test_samples_lie_inside_their_face_and_follow_the_density():
    mesh, _ = mesh_of(plate(0.3, 0.2, 3, 2))
    pts, face = sample_faces(mesh.triangles, mesh.face_areas, 20000.0, 3)
    # every face 0.1 x 0.1 / 2 = 0.005 m^2 -> 100 interior points + 3 corners
    assert np.array_equal(np.bincount(face), np.full(12, 103))
    t = mesh.triangles[face]
    m = np.stack([t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]], 2)[:, :2]  # plate is in z = 0
    lam = np.linalg.solve(m, (pts - t[:, 0])[:, :2, None])[:, :, 0]
    bary = np.column_stack([1 - lam.sum(1), lam])
    assert bary.min() > 0
    assert np.allclose(pts[:, 2], 0.0)
    again, _ = sample_faces(mesh.triangles, mesh.face_areas, 20000.0, 3)
    assert np.array_equal(pts, again)


def test_min_per_face_dominates_small_faces():
    mesh, _ = mesh_of(plate(0.01, 0.01))  # 5e-5 m^2 per face: 0.1 points at 2000 / m^2
    _, face = sample_faces(mesh.triangles, mesh.face_areas, 2000.0, 7)
    assert np.array_equal(np.bincount(face), [10, 10])


# ---- the four constraints on a flat plate -----------------------------------------------
def test_plate_one_metre_below_the_camera_is_fully_covered(flat):
    # field at 1 m: 0.536 x 0.402 m > 0.3 x 0.2; corner ball distance
    # |(0, 0, 1) - (0.15, 0.1, 0.98)| = 0.181 <= 0.98
    cov = check(*flat, look_down(1.0))
    assert cov.area_percent == pytest.approx(100.0)
    assert np.array_equal(cov.face_fraction, [1.0, 1.0])
    assert cov.patch_percent.tolist() == pytest.approx([100.0])
    assert len(cov.uncovered_faces) == 0
    assert cov.stats["seen_by_viewpoint"] == {0: cov.samples}
    assert cov.rays == cov.samples and cov.stats["peak_chunk"] == cov.samples
    assert cov.stats["coverable_percent"] == pytest.approx(100.0)


def test_beyond_the_far_focus_limit(flat):
    cov = check(*flat, look_down(2.0))  # D1 = 1.76 < 2.0, the plate still fits the field
    assert cov.area_percent == 0.0
    assert cov.uncovered_faces.tolist() == [0, 1]
    assert reasons_of(cov) == {"focus"}
    assert "depth 2.000 m" in cov.uncovered_reasons[0]
    assert cov.rays == 0


def test_nearer_than_the_near_focus_limit(flat):
    # at 0.5 m the field is 0.268 x 0.201 m: the plate's x ends fail the frustum, but the
    # middle passes it and then fails focus (0.5 < D2 = 0.752), which comes later in the
    # order, so the best viewpoint's first failure is focus.
    cov = check(*flat, look_down(0.5))
    assert cov.area_percent == 0.0
    assert reasons_of(cov) == {"focus"}


def test_camera_looking_sideways_fails_the_frustum(flat):
    # facing holds ((O - p) . n = 1 > 0); along +x the plate is at |y/z| >= 1 / 0.15
    cov = check(*flat, views([0, 0, 1.0], [1.0, 0, 1.0], [0, 0, 1]))
    assert cov.area_percent == 0.0
    assert reasons_of(cov) == {"frustum"}


def test_camera_below_the_plate_fails_facing(flat):
    cov = check(*flat, views([0, 0, -1.0], [0, 0, 0], [0, 1, 0]))
    assert cov.area_percent == 0.0
    assert reasons_of(cov) == {"facing"}
    angle = float(cov.uncovered_reasons[0].split("(")[1].split(" deg")[0])
    assert 90.0 < angle <= 180.0


# ---- resolution -------------------------------------------------------------------------
def oblique(theta_deg, distance=1.5):
    t = math.radians(theta_deg)
    return views([distance * math.sin(t), 0, distance * math.cos(t)], [0, 0, 0], [0, 1, 0])


def test_resolution_ball_fails_while_focus_holds():
    mesh, patches = mesh_of(plate(0.1, 0.1))
    # With R = H = 0.98 the ball condition from distance d at angle theta off the normal is
    # about d <= 2 R cos(theta). d = 1.5 (inside [D2, D1]): theta = 30 deg -> 1.70 >= 1.5 passes,
    # theta = 50 deg -> 1.26 < 1.5 fails.
    O30 = np.array([0.75, 0.0, 1.5 * math.cos(math.radians(30))])
    corner_ball = np.array([-0.05, 0.05, KP_D50.H])
    assert np.linalg.norm(O30 - corner_ball) == pytest.approx(0.863, abs=1e-3)  # <= 0.98
    assert check(mesh, patches, oblique(30)).area_percent == pytest.approx(100.0)

    O50 = 1.5 * np.array([math.sin(math.radians(50)), 0.0, math.cos(math.radians(50))])
    # nearest ball centre (0.05, 0, H): 1.099 m away, > R; depths 1.5 -+ 0.05 sin 50 in focus
    assert np.linalg.norm(O50 - [0.05, 0.0, KP_D50.H]) == pytest.approx(1.099, abs=1e-3)
    cov = check(mesh, patches, oblique(50))
    assert cov.area_percent == 0.0
    assert reasons_of(cov) == {"resolution"}


def test_a_larger_feature_length_enlarges_the_ball():
    import dataclasses
    mesh, patches = mesh_of(plate(0.1, 0.1))
    big = dataclasses.replace(KP_D50, l=4e-3)  # R doubles to 1.96 m: 2 R cos 50 = 2.52 > 1.5
    vps = oblique(50)
    vps = dataclasses.replace(vps, sensor=big)
    assert check(mesh, patches, vps).area_percent == pytest.approx(100.0)


# ---- occlusion --------------------------------------------------------------------------
def shadow_scene():
    """Plate 0.3 x 0.2 (2 triangles, diagonal from (-x, -y) to (+x, +y)) and, 0.2 m above it,
    a 0.2 x 0.3 m plate over x in [-0.2, 0]. From (0, 0, 1) its shadow is x in [-0.25, 0],
    |y| <= 0.1875: exactly the plate's x < 0 half."""
    return mesh_of(plate(0.3, 0.2), plate(0.2, 0.3, centre=(-0.1, 0.0, 0.2)))


def test_floating_plate_hides_half():
    mesh, patches = shadow_scene()
    vps = look_down(1.0)
    cov = check(mesh, patches, vps, density=20000)
    # 600 lattice points + 3 corners per plate triangle: a straight cut is within about
    # (log n) / n ~ 1 % of the true area, the 3 corners shift it by at most 0.5 %
    assert cov.patch_percent[0] == pytest.approx(50.0, abs=2.0)
    assert cov.patch_percent[1] == pytest.approx(100.0)  # the occluder at depth 0.8 is in view
    # triangle (-x,-y),(+x,-y),(+x,+y) has a quarter of its area at x < 0, the other three
    assert cov.face_fraction[:2] == pytest.approx([0.75, 0.25], abs=0.02)
    assert cov.uncovered_faces.tolist() == [0, 1]
    for r in cov.uncovered_reasons:
        assert r.startswith("occluded: blocked by face ")
        assert int(r.split("face ")[1].split()[0]) in (2, 3)
    total = 0.06 + 0.06
    assert cov.area_percent == pytest.approx(100 * (0.03 + 0.06) / total, abs=1.5)


def test_a_convex_part_never_occludes_itself():
    # on a convex polyhedron a point facing the viewpoint is visible, even next to the
    # silhouette and at corners shared with the neighbouring faces: every ray must pass
    import trimesh
    s = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    mesh = Mesh(np.asarray(s.vertices, float), np.asarray(s.faces, np.int64))
    patches = patches_of(mesh, np.zeros(len(mesh.faces), np.int64))
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(8, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    ups = np.cross(dirs, [0.3, 0.5, 0.8])
    ups /= np.linalg.norm(ups, axis=1)[:, None]
    cov = check(mesh, patches, views(1.3 * dirs, np.zeros((8, 3)), ups), density=5000)
    assert cov.rays > 30000
    assert sum(cov.stats["seen_by_viewpoint"].values()) == cov.rays
    assert cov.stats["uncovered_by_reason"]["occluded"] == 0


def test_chunk_size_does_not_change_the_result():
    mesh, patches = shadow_scene()
    vps = views([[0, 0, 1.0], [0.1, 0, 1.1]], [[0, 0, 0], [0.1, 0, 0]], [[0, 1, 0], [0, 1, 0]])
    small = check(mesh, patches, vps, density=40000, chunk=1000)
    large = check(mesh, patches, vps, density=40000, chunk=1_000_000)
    assert small.samples > 4000  # 0.12 m^2 at 40000 / m^2: five blocks of 1000
    assert small.stats["peak_chunk"] <= 1000 < large.stats["peak_chunk"]
    assert np.array_equal(small.face_fraction, large.face_fraction)
    assert small.uncovered_reasons == large.uncovered_reasons
    assert small.rays == large.rays
    assert small.stats["seen_by_viewpoint"] == large.stats["seen_by_viewpoint"]


# ---- the frustum footprint on a tilted plate --------------------------------------------
def test_tilted_plate_covers_the_frustum_footprint():
    beta = math.radians(20)
    e1 = np.array([math.cos(beta), 0.0, math.sin(beta)])
    n = np.array([-math.sin(beta), 0.0, math.cos(beta)])
    mesh, patches = mesh_of(plate(1.2, 1.0, 48, 40, e1=e1, e2=(0, 1, 0)))
    O = np.array([0.0, 0.0, 1.2])
    # corner rays (+-tan_x, +-tan_y, -1) meet the plane n . x = 0 at s = -n.O / n.r
    corners = []
    for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        r = np.array([sx * TAN_X, sy * TAN_Y, -1.0])
        s = -(n @ O) / (n @ r)
        p = O + s * r
        assert KP_D50.D2 < s < KP_D50.D1                                  # depth = s
        assert np.linalg.norm(O - (p + KP_D50.H * n)) < KP_D50.R          # ball (convex)
        assert abs(p @ e1) < 0.6 and abs(p[1]) < 0.5                      # on the plate
        corners.append(p)
    c = np.array(corners)
    footprint = 0.5 * np.linalg.norm(np.cross(c[2] - c[0], c[3] - c[1]))
    assert footprint == pytest.approx(0.333, abs=0.01)
    cov = check(mesh, patches, views(O, [0, 0, 0], [0, 1, 0]), density=50000)
    assert cov.stats["covered_area"] == pytest.approx(footprint, rel=0.01)
    assert cov.area_percent == pytest.approx(100 * footprint / 1.2, rel=0.01)
    assert reasons_of(cov) == {"frustum"}


# ---- no viewpoint and the planner's own uncovered faces ---------------------------------
def test_faces_nobody_planned_for():
    mesh, patches = mesh_of(plate(0.3, 0.2), plate(0.3, 0.2, centre=(3.0, 0.0, 0.0)))
    cov = check(mesh, patches, look_down(1.0), chosen=[])
    assert cov.uncovered_reasons == ("no viewpoint: none chosen",) * 4

    vps = views([0, 0, 1.0], [0, 0, 0], [0, 1, 0], patch=[0],
                uncovered=[(2, "facing: too steep"), (3, "facing: too steep")])
    cov = check(mesh, patches, vps)
    assert cov.area_percent == pytest.approx(50.0)
    assert cov.uncovered_faces.tolist() == [2, 3]
    assert all(r.startswith("no viewpoint") and "planner: facing: too steep" in r
               for r in cov.uncovered_reasons)
    assert cov.stats["planned_uncovered_area"] == pytest.approx(0.06)
    assert cov.stats["coverable_percent"] == pytest.approx(100.0)
    assert cov.stats["uncovered_by_reason"]["no viewpoint"] == 2


def test_best_viewpoint_gives_the_reason(flat):
    # viewpoint 0 is below (facing), viewpoint 1 too far (focus): focus is further along
    vps = views([[0, 0, -1.0], [0, 0, 2.0]], [[0, 0, 0], [0, 0, 0]], [[0, 1, 0], [0, 1, 0]])
    cov = check(*flat, vps)
    assert all(r.startswith("focus") and r.endswith("m") and "viewpoint 1" in r
               for r in cov.uncovered_reasons)


# ---- stage contract ---------------------------------------------------------------------
def test_registers_and_imports_no_planner_code():
    got = []
    verify_stage.workbench_register_stages(got.append)
    (stage,) = got
    assert (stage.kind, stage.name) == ("verify", "verify")
    assert stage.requires == ("mesh", "patches", "viewpoints", "selection")
    assert {p.name for p in stage.params} == {"density", "min_per_face", "chunk", "tolerance"}
    tree = ast.parse((ROOT / "workbench" / "stages" / "verify.py").read_text())
    local = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level}
    # "from .. import hookimpl" -> None; raycast only shares the part's ray scene
    assert local <= {None, "api", "model", "params", "raycast"}
    absolute = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                for a in n.names}
    assert absolute <= {"math", "time", "numpy", "trimesh", "scipy"}


def test_cancel_stops_the_stage(flat):
    from workbench.errors import Cancelled
    progress = Progress()
    progress.cancel()
    sel = Selection(chosen=np.array([0]), method="all", status="all")
    with pytest.raises(Cancelled):
        verify(*flat, look_down(1.0), sel, resolve(PARAMS, {}, "verify"), progress)


# ---- inside the pipeline ---------------------------------------------------------------
def _look_down(inputs, params, progress):
    """A view stage for the test: one viewpoint 1 m along each patch normal."""
    mesh, patches = inputs["mesh"], inputs["patches"]
    normals = np.array([p.normal for p in patches.patches])
    pos = np.array([mesh.triangles[p.faces].reshape(-1, 3).mean(0) for p in patches.patches]) + normals
    ups = np.cross(normals, [1.0, 0, 0])
    ups /= np.linalg.norm(ups, axis=1)[:, None]
    return views(pos, pos - normals, ups, patch=np.arange(len(pos)),
                 faces=tuple(p.faces for p in patches.patches), sensor=inputs["sensor"])


@hookimpl
def _register_look_down(register):
    register(Stage(kind="view", name="look_down", run=_look_down, requires=("mesh", "patches", "sensor")))


LOOK_DOWN_PLUGIN = SimpleNamespace(workbench_register_stages=_register_look_down)


def test_runs_as_the_pipelines_verify_stage(tmp_path):
    from workbench.pipeline import Pipeline
    from workbench.plugins import load_registry
    v, f = plate(0.3, 0.2, 3, 2)
    obj = tmp_path / "plate.obj"
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in v)
                   + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
    extra = [("test_view", LOOK_DOWN_PLUGIN)]
    if ("verify", "verify") not in load_registry().stages:
        extra.append(("workbench.stages.verify", verify_stage))
    pipe = Pipeline(load_registry(extra=extra), {"view": "look_down", "select": "select_all", "verify": "verify"})
    pipe.open(obj)
    pipe.set("verify.density", 5000)
    result = pipe.run()
    cov = result.artifacts["coverage"]
    assert result.records["verify"].status == "done"
    assert cov.area_percent == pytest.approx(100.0)
    assert cov.samples == 12 * (max(3, round(0.005 * 5000)) + 3)


def test_pipeline_on_a_sample_part_covers_the_coverable_area():
    parts = sorted((ROOT / "sample_parts").glob("*.wrl"), key=lambda p: p.stat().st_size)
    if not parts:
        pytest.skip("no sample parts yet")
    from workbench.errors import InputError
    from workbench.pipeline import Pipeline
    from workbench.plugins import load_registry
    reg = load_registry()
    if ("verify", "verify") not in reg.stages:
        reg = load_registry(extra=[("workbench.stages.verify", verify_stage)])
    if ("view", "view_recursive") not in reg.stages:
        pytest.skip("the view_recursive stage is not registered yet")
    try:
        reg.reader_for(str(parts[0]))
    except InputError:
        pytest.skip("no VRML reader registered yet")
    pipe = Pipeline(reg, {"view": "view_recursive", "select": "select_all", "verify": "verify"})
    pipe.open(parts[0])
    cov = pipe.run().artifacts["coverage"]
    assert cov.stats["coverable_percent"] == pytest.approx(100.0, abs=0.01)
    assert len(cov.uncovered_reasons) == len(cov.uncovered_faces)
    assert all(r.split(":")[0] in ("facing", "frustum", "focus", "resolution", "occluded",
                                   "no viewpoint") for r in cov.uncovered_reasons)
