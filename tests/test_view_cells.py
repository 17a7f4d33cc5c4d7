"""Cell partition, generating subpatches and candidate viewpoints (seed 3.1.3).

KP-D50: D2 = 0.7521 m, D1 = 1.7602 m, tan(alpha/2) = tan 15 deg = 0.26795, aspect 4:3. The
field at D2 is 2 D2 tan 15 = 0.4031 m long and 0.3023 m wide, so at D_in = 0.1 m
N_f = floor(3.023) = 3 and M_f = floor(4.031) = 4, as in the dissertation (0.3 x 0.4 m).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.api import Progress
from workbench.errors import Cancelled, ParameterError
from partdata import grid_mesh, join, patches_of  # noqa: E402
from workbench.model import Mesh
from workbench.params import resolve
from workbench.sensor import KP_D50
from workbench.stages import view_cells
from workbench.stages.view_cells import (clip_to_grid, count_generating_subpatches,
                                         generating_subpatches, patch_grid, tight_blocks)

S = KP_D50
TAN = math.tan(math.radians(15))
ROOT = Path(__file__).resolve().parents[1]


# -- building test parts ---------------------------------------------------------------
def plan(mesh, groups=None, progress=None, **params):
    groups = [np.arange(len(mesh.faces))] if groups is None else groups
    vp = view_cells.run(dict(mesh=mesh, patches=patches_of(mesh, groups), sensor=S),
                        resolve(view_cells.PARAMS, params, "view"), progress or Progress())
    vp.validate()
    return vp


def plate():
    """The dissertation's hood patch as a flat 0.97 x 0.58 m plate of 14 x 9 quads (252 faces)."""
    return join(grid_mesh(14, 9, 0.97, 0.58))[0]


def assert_sees_its_cells(mesh, vp, i, pieces_by_cell):
    """Every piece corner of candidate i's cells is in focus, in the image and resolved."""
    T = vp.T_part_camera(i)
    pts, nrm = pieces_by_cell(vp.cells[i])
    cam = (pts - T[:3, 3]) @ T[:3, :3]
    x, y, z = cam.T
    eps = 1e-9
    assert (z >= S.D2 - eps).all() and (z <= S.D1 + eps).all()
    assert (np.abs(x) <= TAN * z + eps).all() and (np.abs(y) <= TAN / S.aspect * z + eps).all()
    assert (np.linalg.norm(vp.positions[i] - (pts + S.H * nrm), axis=1) <= S.R + eps).all()


# -- generating patterns -----------------------------------------------------------------
def test_count_formula_of_the_dissertation():
    """6 x 10 cells, N_f = 3, M_f = 4: (6+5+4)(10+9+8+7) = 510 direct, Pat(i, 4) turned:
    (6-4+1)(10+9+8) = 81; 591 in all (seed 3.1.5)."""
    assert count_generating_subpatches(6, 10, 3, 4) == 591
    assert len(generating_subpatches(6, 10, 3, 4)) == 591
    assert count_generating_subpatches(1, 1, 3, 4) == 1
    assert count_generating_subpatches(2, 3, 3, 4) == (2 + 1) * (3 + 2 + 1)  # nothing turned fits


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 14), st.integers(1, 14), st.integers(1, 6), st.integers(0, 5))
def test_enumerator_matches_the_formula(N, M, N_f, extra):
    M_f = N_f + extra
    subs = generating_subpatches(N, M, N_f, M_f)
    assert len(subs) == count_generating_subpatches(N, M, N_f, M_f)
    r0, c0, h, w = subs.T
    assert (r0 >= 0).all() and (c0 >= 0).all() and (r0 + h <= N).all() and (c0 + w <= M).all()
    # every block that fits the field in one of its orientations, exactly once
    assert len(np.unique(subs, axis=0)) == len(subs)
    assert (np.minimum(h, w) <= N_f).all() and (np.maximum(h, w) <= M_f).all()
    fitting = sum((N - a + 1) * (M - b + 1) for a in range(1, N + 1) for b in range(1, M + 1)
                  if min(a, b) <= N_f and max(a, b) <= M_f)
    assert len(subs) == fitting


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 8), st.integers(1, 8), st.integers(1, 4), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_tight_blocks_name_the_non_empty_cells(N, M, N_f, extra, seed):
    """Brute force: the tight block holds exactly the subpatch's non-empty cells, and equal
    tight blocks mean equal non-empty cell sets."""
    occupied = np.random.default_rng(seed).random((N, M)) < 0.6
    subs = generating_subpatches(N, M, N_f, N_f + extra)
    blocks = tight_blocks(occupied, subs)
    seen = {}
    for (r0, c0, h, w), (a, b, c, d) in zip(subs.tolist(), blocks.tolist()):
        cells = frozenset((i, j) for i in range(r0, r0 + h) for j in range(c0, c0 + w) if occupied[i, j])
        if not cells:
            assert (a, b, c, d) == (-1, -1, -1, -1)
            continue
        assert cells == {(i, j) for i in range(a, b + 1) for j in range(c, d + 1) if occupied[i, j]}
        assert (a, b, c, d) == (min(i for i, _ in cells), max(i for i, _ in cells),
                                min(j for _, j in cells), max(j for _, j in cells))
        assert seen.setdefault((a, b, c, d), cells) == cells


# -- the dissertation's hood patch as a flat plate --------------------------------------
def test_plate_of_the_dissertation():
    """0.97 x 0.58 m at D_in = 0.1: N = 6, M = 10, 60 cells, N_gs = 591.

    All 591 are feasible: the largest block, 3 x 4 cells (0.3 x 0.4 m, or 0.4 x 0.3 turned),
    needs P_fov = 0.4 / (2 tan 15) = 0.7464 m < D2 = 0.7521 m, so focus binds and every
    standoff is D2 (the plate has no depth). The dissertation had 275 of 591 on the real,
    curved hood patch, whose depth and border shape rule many out; patterns are capped at the
    field, so a flat plate has no infeasible one.
    """
    mesh = plate()
    assert len(mesh.faces) == 252
    vp = plan(mesh)
    st_ = vp.stats
    assert (st_["N_f"], st_["M_f"]) == (3, 4)
    assert st_["field"] == pytest.approx([0.30227, 0.40303], abs=1e-5)
    (p,) = st_["patches"]
    assert (p["rows"], p["columns"]) == (6, 10)
    assert (p["width"], p["length"]) == pytest.approx((0.58, 0.97), abs=1e-12)
    assert st_["cells"] == 60 and len(vp.cell_patch) == 60
    assert st_["generating_subpatches"] == 591 and st_["distinct_subpatches"] == 591
    assert st_["empty_subpatches"] == 0 and len(vp) == 591
    assert set(vp.bound_by) == {"focus"}
    assert vp.standoffs == pytest.approx([S.D2] * 591, abs=1e-12)
    assert vp.method == "view_cells" and st_["uncovered_cells"] == [] and len(vp.uncovered_faces) == 0
    assert np.sort(st_["cell_area"]).sum() == pytest.approx(0.97 * 0.58, rel=1e-12)
    # cell areas: 0.1 x 0.1 inside, the last row 0.08 and the last column 0.07 wide
    areas = np.asarray(st_["cell_area"]).reshape(6, 10)
    assert areas[:5, :9] == pytest.approx(np.full((5, 9), 0.01), rel=1e-9)
    assert areas[5, 9] == pytest.approx(0.08 * 0.07, rel=1e-9)
    # a single cell's view is centred over it; the whole-plate box is the 3 x 4 block
    sizes = np.array([len(c) for c in vp.cells])
    assert sizes.max() == 12 and (sizes == 1).sum() == 60
    grid = patch_grid(mesh, patches_of(mesh, [np.arange(252)]).patches[0], 0.1)
    pieces = clip_to_grid(mesh, np.arange(252), grid)

    def by_cell(cells):
        local = np.asarray(st_["cell_index"])[cells]
        sel = np.isin(pieces.cell, local)
        used = np.arange(7)[None, :] < pieces.count[sel, None]
        return pieces.corners[sel][used], np.repeat(mesh.face_normals[pieces.face[sel]],
                                                    pieces.count[sel], axis=0)

    for i in range(0, 591, 7):
        assert_sees_its_cells(mesh, vp, i, by_cell)
        sel = np.isin(pieces.cell, np.asarray(st_["cell_index"])[vp.cells[i]])
        assert np.array_equal(vp.faces[i], np.unique(pieces.face[sel]))


def test_max_field_gives_larger_patterns():
    """fov = max: the field at D1 (resolution would allow 1.7625 m), 0.9433 x 0.7075 m, so
    N_f = 7, M_f = 9 and N_gs = (6+5+4+3+2+1)(10+9+...+2) = 21 x 54 = 1134 (no turned pattern
    fits 6 rows). All are feasible: the largest, 6 x 9 cells = 0.58 x 0.9 m, needs
    0.45 / tan 15 = 1.6794 m < D1, its corners 0.53 m off the axis, inside the resolution
    ball: 0.53^2 + (1.68 - H)^2 = 0.77 <= R^2 = 0.96."""
    vp = plan(plate(), fov="max", occlusion=False)
    assert (vp.stats["N_f"], vp.stats["M_f"]) == (7, 9)
    assert vp.stats["generating_subpatches"] == count_generating_subpatches(6, 10, 7, 9) == 1134
    assert len(vp) == 1134 and vp.stats["infeasible"] == dict(fov=0, focus=0, resolution=0, occluded=0)
    sizes = np.array([len(c) for c in vp.cells])
    assert sizes.max() == 54
    widest = np.flatnonzero(sizes == 54)
    assert sorted(vp.standoffs[widest]) == pytest.approx([0.435 / TAN, 0.45 / TAN], abs=1e-9)
    assert {vp.bound_by[i] for i in widest} == {"fov"}


# -- exact clipping ----------------------------------------------------------------------
def bumpy_tilted_plate(seed=3):
    """0.47 x 0.33 m, 7 x 5 quads, z jittered by up to 5 mm, tilted 20 deg about x."""
    v, f = grid_mesh(7, 5, 0.47, 0.33)
    rng = np.random.default_rng(seed)
    v = v + np.column_stack([rng.uniform(-0.01, 0.01, (len(v), 2)), rng.uniform(0, 0.005, len(v))])
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    return Mesh(v @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T, f.astype(np.int64))


@pytest.mark.parametrize("D_in", [0.1, 0.037, 0.5])
def test_pieces_sum_to_faces_and_stay_in_their_cells(D_in):
    mesh = bumpy_tilted_plate()
    patch = patches_of(mesh, [np.arange(len(mesh.faces))]).patches[0]
    grid = patch_grid(mesh, patch, D_in)
    assert grid.rows == math.ceil(grid.width / D_in) and grid.columns == math.ceil(grid.length / D_in)
    pieces = clip_to_grid(mesh, np.arange(len(mesh.faces)), grid)
    # area from the 3-D corners, independently of the stage's barycentric shoelace
    used = np.arange(7)[None, :] < pieces.count[:, None]
    c = pieces.corners
    fan = np.cross(c[:, 1:-1] - c[:, :1], c[:, 2:] - c[:, :1])
    fan_area = 0.5 * np.linalg.norm(fan, axis=2) * used[:, 2:]
    assert fan_area.sum(axis=1) == pytest.approx(pieces.area, rel=1e-9, abs=1e-18)
    per_face = np.bincount(pieces.face, pieces.area, len(mesh.faces))
    assert np.abs(per_face / mesh.face_areas - 1).max() < 1e-12
    # every corner inside its cell (the outer cells reach the rectangle's edges)
    ab = grid.coords(c)
    row, col = np.divmod(pieces.cell, grid.columns)
    eps = 1e-12
    lo_a, hi_a = row * D_in, np.where(row == grid.rows - 1, grid.width, (row + 1) * D_in)
    lo_b, hi_b = col * D_in, np.where(col == grid.columns - 1, grid.length, (col + 1) * D_in)
    for k in range(7):
        u = used[:, k]
        assert (ab[u, k, 0] >= lo_a[u] - eps).all() and (ab[u, k, 0] <= hi_a[u] + eps).all()
        assert (ab[u, k, 1] >= lo_b[u] - eps).all() and (ab[u, k, 1] <= hi_b[u] + eps).all()
    # and on its parent triangle
    tri = mesh.triangles[pieces.face]
    n = mesh.face_normals[pieces.face]
    off_plane = np.einsum("pvk,pk->pv", c - tri[:, None, 0], n)
    assert np.abs(off_plane[used]).max() < 1e-15
    assert len(pieces.face) > len(mesh.faces) or D_in == 0.5  # faces were really cut


def test_plate_smaller_than_a_cell():
    """0.08 x 0.05 m at D_in = 0.1: one cell, only Pat(1, 1) fits, one candidate at D2."""
    mesh, _ = join(grid_mesh(3, 2, 0.08, 0.05))
    vp = plan(mesh)
    assert vp.stats["cells"] == 1 and vp.stats["generating_subpatches"] == 1
    assert len(vp) == 1 and vp.cells[0].tolist() == [0]
    assert vp.faces[0].tolist() == list(range(12))
    assert vp.positions[0] == pytest.approx([0.04, 0.025, S.D2], abs=1e-12)


def test_empty_cells_and_duplicates():
    """Two 0.1 m squares 0.1 m apart: a 1 x 3 grid whose middle cell is empty.

    N_gs = Pat(1,1) x 3 + Pat(1,2) x 2 + Pat(1,3) x 1 = 6; their non-empty cells are
    {0}, {}, {2}, {0}, {2}, {0, 2}: 1 empty, 3 distinct, 2 duplicates. The pair's box is
    0.3 x 0.1 m, P_fov = 0.15 / tan 15 = 0.56 m < D2: feasible."""
    left = grid_mesh(2, 2, 0.1, 0.1)
    right = grid_mesh(2, 2, 0.1, 0.1, origin=(0.2, 0, 0))
    mesh, groups = join(left, right)
    vp = plan(mesh, [np.concatenate(groups)])
    st_ = vp.stats
    assert (st_["patches"][0]["rows"], st_["patches"][0]["columns"]) == (1, 3)
    assert st_["cells"] == 2 and st_["grid_cells"] == 3
    assert st_["generating_subpatches"] == 6 and st_["empty_subpatches"] == 1
    assert st_["distinct_subpatches"] == 3 and len(vp) == 3
    assert sorted(tuple(c) for c in vp.cells) == [(0,), (0, 1), (1,)]
    pair = [i for i in range(3) if len(vp.cells[i]) == 2][0]
    assert vp.positions[pair] == pytest.approx([0.15, 0.05, S.D2], abs=1e-12)
    assert len(vp.faces[pair]) == 16


def test_no_two_candidates_share_a_cell_set():
    for mesh in (plate(), bumpy_tilted_plate()):
        vp = plan(mesh, D_in=0.07, occlusion=False)
        sets = {tuple(c.tolist()) for c in vp.cells}
        assert len(sets) == len(vp)


# -- occlusion and uncovered cells -------------------------------------------------------
def covered_floor():
    """A 0.2 x 0.2 m floor (patch 0) under a 0.6 x 0.6 m roof 0.1 m above it (patch 1),
    both facing +z: nothing above the roof sees the floor."""
    floor = grid_mesh(4, 4, 0.2, 0.2)
    roof = grid_mesh(6, 6, 0.6, 0.6, origin=(-0.2, -0.2, 0.1))
    return join(floor, roof)


def test_occluded_cells_are_reported_not_raised():
    mesh, groups = covered_floor()
    vp = plan(mesh, groups)
    floor_cells = np.flatnonzero(vp.cell_patch == 0)
    assert len(floor_cells) == 4
    uncovered = vp.stats["uncovered_cells"]
    assert [u["cell"] for u in uncovered] == floor_cells.tolist()
    assert all(u["patch"] == 0 and u["reason"].startswith("occluded") for u in uncovered)
    assert vp.uncovered_faces.tolist() == groups[0].tolist()
    assert all(r.startswith("cell ") and ": occluded" in r for r in vp.uncovered_reasons)
    assert (vp.patch == 1).all() and vp.stats["infeasible"]["occluded"] > 0
    # without the ray test the floor's candidates are kept
    vp = plan(mesh, groups, occlusion=False)
    assert vp.stats["uncovered_cells"] == [] and (vp.patch == 0).sum() > 0


# -- bad input -------------------------------------------------------------------------------
def test_cell_wider_than_the_field():
    with pytest.raises(ParameterError, match=r"view.D_in: D_in = 0.35 m exceeds the field of view "
                                             r"0.302 x 0.403 m \(fov = at_D2\)"):
        plan(plate(), D_in=0.35)
    vp = plan(plate(), D_in=0.35, fov="max", occlusion=False)  # 0.35 < 0.7075
    assert vp.stats["N_f"] == 2


def test_too_many_cells_or_candidates():
    """D_in = 0.01: ceil(58) x ceil(97) = 5626 grid cells; D_in = 0.1: N_gs = 591."""
    with pytest.raises(ParameterError, match=r"view.D_in: D_in = 0.01 m gives 5626 grid cells over 1 "
                                             r"patches \(largest: patch 0, 58 x 97\), more than "
                                             r"max_cells = 5000"):
        plan(plate(), D_in=0.01, max_cells=5000)
    with pytest.raises(ParameterError, match=r"N_gs = 591 generating subpatches \(N_f x M_f = 3 x 4; "
                                             r"largest: patch 0, 591 on 6 x 10 cells\), more than "
                                             r"max_candidates = 590"):
        plan(plate(), max_candidates=590)
    with pytest.raises(ParameterError, match="view.D_in.*out of range"):
        resolve(view_cells.PARAMS, {"D_in": 0.001}, "view")


def test_cancel_stops_the_stage():
    progress = Progress()
    progress.cancel()
    with pytest.raises(Cancelled):
        plan(plate(), progress=progress)


def test_stage_registration():
    stages = []
    view_cells.workbench_register_stages(stages.append)
    (stage,) = stages
    assert (stage.kind, stage.name, stage.requires) == ("view", "view_cells", ("mesh", "patches", "sensor"))
    params = {p.name: p for p in stage.params}
    assert params["D_in"].default == 0.1 and params["D_in"].unit == "m"
    assert (params["D_in"].min, params["D_in"].max) == (0.005, 2.0)
    assert params["fov"].default == "at_D2" and params["fov"].choices == ("at_D2", "max")
    assert params["occlusion"].default is True


# -- the hood sample part ----------------------------------------------------------------
def test_hood_sample_part():
    """theta_th = 45 deg: 17 patches; the main panel is 0.970 x 0.580 m, the dissertation's
    6 x 10 cells and N_gs = 591. The flanges (0.968 x 0.048 and 0.578 x 0.039 m, ...) are
    single rows of cells. No cell is occluded or infeasible, and no two subpatches coincide
    (no patch has an empty cell)."""
    path = ROOT / "sample_parts" / "hood.wrl"
    if not path.exists():
        pytest.skip("no sample_parts/hood.wrl")
    from workbench.pipeline import Pipeline
    from workbench.plugins import load_registry

    registry = load_registry()
    if ("view", "view_cells") not in registry.stages:
        registry = load_registry(extra=[("view_cells", view_cells)])
    pipe = Pipeline(registry)
    pipe.choose("view", "view_cells")
    pipe.open(path)
    pipe.set("merge.theta_th", 45.0)
    vp = pipe.run(upto="view").artifacts["viewpoints"]
    st_ = vp.stats
    main = max(st_["patches"], key=lambda p: p["cells"])
    assert (main["rows"], main["columns"], main["cells"]) == (6, 10, 60)
    assert main["generating_subpatches"] == 591 and main["candidates"] == 591
    assert len(st_["patches"]) == 17
    assert st_["cells"] == 132 and st_["generating_subpatches"] == 807
    assert st_["distinct_subpatches"] == 807 and len(vp) == 807
    assert st_["uncovered_cells"] == [] and st_["rays"] > 0
    assert len({tuple(c.tolist()) for c in vp.cells}) == len(vp)
    covered = np.zeros(st_["cells"], dtype=bool)
    covered[np.concatenate(vp.cells)] = True
    assert covered.all()


def test_replan_reuses_unchanged_patches_and_gives_the_same_views(monkeypatch):
    """A theta_th change re-plans only changed patches, occlusion included; the result and its
    stats equal a cold run."""
    from workbench.pipeline import Pipeline
    from workbench.plugins import load_registry
    from workbench.stages import view_cells
    from workbench.viewpoint import RayTest

    cast = []
    visible = RayTest.visible
    monkeypatch.setattr(RayTest, "visible", lambda self, o, p, f: cast.append(len(p)) or visible(self, o, p, f))
    part = Path(__file__).resolve().parents[1] / "sample_parts" / "bpillar.wrl"
    view_cells._MEMO.clear()
    warm = Pipeline(load_registry())
    warm.open(part)
    warm.run("view")
    warm.set("merge.theta_th", 30)
    cast.clear()
    reused = warm.run("view").artifacts["viewpoints"]
    cast_warm = sum(cast)
    view_cells._MEMO.clear()
    cold = Pipeline(load_registry())
    cold.open(part)
    cold.set("merge.theta_th", 30)
    cast.clear()
    fresh = cold.run("view").artifacts["viewpoints"]
    assert sum(cast) == fresh.stats["rays"] == reused.stats["rays"]
    assert 0 < cast_warm < fresh.stats["rays"]  # the unchanged patches cast no ray
    volatile = {"seconds"}
    assert ({k: v for k, v in reused.stats.items() if k not in volatile and k != "cell_area"
             and k != "cell_index"}
            == {k: v for k, v in fresh.stats.items() if k not in volatile and k != "cell_area"
                and k != "cell_index"})
    assert len(reused) == len(fresh) > 0
    assert np.array_equal(reused.positions, fresh.positions)
    assert np.array_equal(reused.directions, fresh.directions)
    assert all(np.array_equal(a, b) for a, b in zip(reused.cells, fresh.cells))
    assert reused.uncovered_reasons == fresh.uncovered_reasons
