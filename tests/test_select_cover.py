"""The select_cover stage on hand-built cell candidates, and on a sample part when view_cells exists."""

from __future__ import annotations

import importlib
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workbench.api import Progress
from workbench.errors import InputError, ParameterError
from workbench.model import Viewpoints
from workbench.orlib import read_orlib
from workbench.params import resolve
from workbench.plugins import BUILTIN_MODULES, load_registry
from workbench.sensor import KP_D50
from workbench.stages import select_cover

ROOT = Path(__file__).resolve().parents[1]
SCP = ROOT.parent / "shared" / "realdata" / "orlib_scp"


def views_with_cells(cells, cell_patch, stats=None, method="view_cells"):
    """Viewpoints whose candidate j covers ``cells[j]``; poses are placeholders."""
    k = len(cells)
    cell_patch = np.asarray(cell_patch, np.int64)
    patch = np.array([cell_patch[c[0]] if len(c) else 0 for c in cells], np.int64).reshape(k)
    return Viewpoints(
        positions=np.tile([0.0, 0.0, 1.0], (k, 1)).reshape(k, 3),
        directions=np.tile([0.0, 0.0, -1.0], (k, 1)).reshape(k, 3),
        ups=np.tile([0.0, 1.0, 0.0], (k, 1)).reshape(k, 3),
        standoffs=np.ones(k),
        patch=patch,
        faces=tuple(np.zeros(0, np.int64) for _ in range(k)),
        bound_by=("fov",) * k,
        sensor=KP_D50,
        cells=tuple(np.asarray(c, np.int64) for c in cells),
        cell_patch=cell_patch,
        method=method,
        stats=dict(stats or {}),
    )


def reach_of(views, cost=None, reachable=None, setup=None):
    """The fields of a Reach artifact that select_cover reads."""
    k = len(views)
    cost = np.ones(k) if cost is None else np.asarray(cost, float)
    reachable = np.ones(k, bool) if reachable is None else np.asarray(reachable, bool)
    setup = np.zeros(k, np.int64) if setup is None else np.asarray(setup, np.int64)
    return SimpleNamespace(reachable=reachable, cost=np.where(reachable, cost, np.inf),
                           setup=np.where(reachable, setup, -1))


def run(views, progress=None, reach=None, **given):
    given.setdefault("weight", "unit")
    params = resolve(select_cover.PARAMS, given, "select")
    inputs = {"viewpoints": views, "reach": reach if reach is not None else reach_of(views)}
    sel = select_cover.run(inputs, params, progress or Progress())
    sel.validate()
    return sel


# Two patches: patch 0 has cells 0..3 (a 2 x 2 grid), patch 1 cells 4..5.
# Candidates: 0 = {0, 1}, 1 = {2, 3}, 2 = {0, 1, 2, 3} (the whole patch), 3 = {4}, 4 = {5},
# 5 = {4, 5}, 6 = {1, 2}. Unit optimum: 2 + 5 (2 viewpoints, one per patch).
TWO_PATCHES = [[0, 1], [2, 3], [0, 1, 2, 3], [4], [5], [4, 5], [1, 2]]
CELL_PATCH = [0, 0, 0, 0, 1, 1]


@pytest.mark.parametrize("solver", ("cbc", "highs"))
def test_one_global_model_over_all_patches(solver):
    sel = run(views_with_cells(TWO_PATCHES, CELL_PATCH), solver=solver)
    assert sel.chosen.tolist() == [2, 5]
    assert (sel.method, sel.status, sel.solver) == ("cover", "optimal", solver)
    assert sel.objective == 2.0 and sel.bound == 2.0 and sel.gap == 0.0
    assert sel.stats["rows"] == 6 and sel.stats["columns"] == 7 and sel.stats["nonzeros"] == 14
    assert sel.stats["rows_uncovered"] == 0 and sel.stats["uncovered_cells_by_patch"] == {}


def test_kinematic_weight_changes_the_choice():
    # Whole-patch views cost 3 each (1/w); the halves 1 each: the weighted optimum 0 + 1 + 3 + 4
    # is 4 viewpoints of total cost 4 against 2 viewpoints of total cost 6 (eq. 3.14).
    views = views_with_cells(TWO_PATCHES, CELL_PATCH)
    reach = reach_of(views, cost=[1.0, 1.0, 3.0, 1.0, 1.0, 3.0, 1.0])
    assert run(views, reach=reach, weight="unit").chosen.tolist() == [2, 5]
    sel = run(views, reach=reach, weight="kinematic")
    assert sel.chosen.tolist() == [0, 1, 3, 4] and sel.objective == 4.0
    assert sel.stats["weight"] == "kinematic"


def test_chosen_viewpoints_are_counted_by_setup():
    # the same costs as above, the second patch's halves (3, 4) reachable in setup 2 only
    views = views_with_cells(TWO_PATCHES, CELL_PATCH)
    reach = reach_of(views, cost=[1.0, 1.0, 3.0, 1.0, 1.0, 3.0, 1.0], setup=[0, 0, 0, 2, 2, 0, 0])
    sel = run(views, reach=reach, weight="kinematic")
    assert sel.chosen.tolist() == [0, 1, 3, 4] and sel.stats["chosen_by_setup"] == [2, 0, 2]
    assert "chosen_by_setup" not in run(views, reach=reach_of(views), weight="kinematic").stats


def test_unreachable_candidates_leave_the_model():
    views = views_with_cells(TWO_PATCHES, CELL_PATCH)
    reach = reach_of(views, reachable=[True, True, False, True, True, False, True])
    sel = run(views, reach=reach)
    assert sel.chosen.tolist() == [0, 1, 3, 4]  # 2 and 5 (whole patches) are out of reach
    assert sel.stats["columns"] == 5 and sel.stats["columns_unreachable"] == 2
    assert run(views, reach=reach, reachable_only=False).chosen.tolist() == [2, 5]
    with pytest.raises(InputError, match="weight=kinematic has no cost for unreachable"):
        run(views, reach=reach, weight="kinematic", reachable_only=False)


def test_cells_only_unreachable_candidates_cover_are_reported():
    views = views_with_cells(TWO_PATCHES, CELL_PATCH)
    reach = reach_of(views, reachable=[True, True, True, False, True, False, True])
    progress = Progress()
    sel = run(views, progress, reach=reach)
    assert sel.chosen.tolist() == [2, 4]
    assert sel.stats["uncovered_cells_by_patch"] == {1: [4]}
    assert progress.warnings[0].startswith("1 of 6 cells no candidate covers")


def test_uncovered_cells_reported_by_patch_and_rest_solved():
    # Cells 6, 7 (patch 1) and 8 (patch 2) have no candidate.
    cell_patch = CELL_PATCH + [1, 1, 2]
    stats = {"uncovered_cells": [{"cell": 6, "patch": 1, "reason": "focus: too deep"}]}
    progress = Progress()
    sel = run(views_with_cells(TWO_PATCHES, cell_patch, stats=stats), progress)
    assert sel.chosen.tolist() == [2, 5] and sel.status == "optimal"
    assert sel.stats["uncovered_cells_by_patch"] == {1: [6, 7], 2: [8]}
    assert sel.stats["rows"] == 9 and sel.stats["rows_uncovered"] == 3
    assert progress.warnings == ["3 of 9 cells no candidate covers, left out of the selection; "
                                 "by patch (cells): 1 (2), 2 (1); cell 6: focus: too deep"]


def test_partition_mode():
    # Partition: 2 + 5 is also exact, so the optimum stays 2.
    sel = run(views_with_cells(TWO_PATCHES, CELL_PATCH), mode="partition")
    assert sel.method == "partition" and sel.chosen.tolist() == [2, 5]
    # Overlapping candidates only: {0,1}, {1,2}, {0,2} cannot partition cells 0..2.
    triangle = views_with_cells([[0, 1], [1, 2], [0, 2]], [0, 0, 0])
    assert run(triangle).objective == 2.0
    with pytest.raises(InputError, match="set partitioning is infeasible.*mode=cover"):
        run(triangle, mode="partition")


def test_greedy_solver_reports_its_bound():
    sel = run(views_with_cells(TWO_PATCHES, CELL_PATCH), solver="greedy")
    assert sel.solver == "greedy" and sel.chosen.tolist() == [2, 5]
    # greedy 2 = LP bound 2, so the greedy answer is proven optimal here
    assert sel.status == "optimal" and sel.bound == 2.0
    assert "Chvatal greedy" in sel.stats["message"]


def test_planner_without_cells_is_refused():
    views = views_with_cells([[0], [1]], [0, 0])
    recursive = Viewpoints(views.positions, views.directions, views.ups, views.standoffs,
                           views.patch, views.faces, views.bound_by, KP_D50, method="view_recursive")
    with pytest.raises(InputError, match=r"'view_recursive' provides none.*--use view=view_cells"):
        run(recursive)


def test_no_candidates_at_all():
    progress = Progress()
    sel = run(views_with_cells([], [0, 0, 1]), progress)
    assert len(sel.chosen) == 0 and sel.stats["uncovered_cells_by_patch"] == {0: [0, 1], 1: [2]}
    assert sel.objective == 0.0 and len(progress.warnings) == 1


def test_cell_id_out_of_range():
    with pytest.raises(InputError, match="candidate 1 covers cell 3, outside the 3 cells"):
        run(views_with_cells([[0, 1], [2, 3]], [0, 0, 0]))


@pytest.mark.parametrize("value", [0.05, 4000.0])
def test_time_limit_range(value):
    with pytest.raises(ParameterError, match=r"select\.time_limit.*\[0\.1, 3600\] s"):
        resolve(select_cover.PARAMS, {"time_limit": value}, "select")


@pytest.mark.parametrize("solver", ("cbc", "highs"))
def test_time_limit_on_a_hard_instance_is_honest(solver):
    # stn81 as cells: 1080 triples (cells) and 81 columns; optimum 61, proven only after hours.
    path = SCP / "steiner_triple" / "data.81"
    if not path.is_file():
        pytest.skip(f"{path} is not present")
    n_rows, columns, _ = read_orlib(path)
    progress = Progress()
    sel = run(views_with_cells(columns, np.zeros(n_rows, np.int64)), progress,
              solver=solver, time_limit=0.1)
    assert sel.stats["time_limit"] == 0.1 and sel.stats["rows"] == 1080
    assert sel.bound <= 61 <= sel.objective == len(sel.chosen)
    if sel.status == "optimal":
        assert sel.gap == 0.0
    else:
        assert sel.status in ("feasible", "greedy") and sel.gap > 0
        assert "0.1 s" in sel.stats["message"]
        assert any("gap" in w for w in progress.warnings)


def test_registered_as_a_select_stage():
    reg = load_registry(extra=[("select_cover_test", select_cover)]
                        if "workbench.stages.select_cover" not in BUILTIN_MODULES else None)
    stage = reg.stage("select", "select_cover")
    assert stage.requires == ("viewpoints", "reach")
    assert {p.name: p.default for p in stage.params} == {
        "mode": "cover", "solver": "cbc", "time_limit": 30.0, "weight": "kinematic",
        "reachable_only": True}


def test_sample_part_selection_passes_the_verifier():
    """hood.wrl through view_cells, select_cover and the ray-casting verifier."""
    try:
        view_cells = importlib.import_module("workbench.stages.view_cells")
    except ImportError:
        pytest.skip("the view_cells stage is not available yet")
    from workbench.pipeline import Pipeline

    part = ROOT / "sample_parts" / "hood.wrl"
    if not part.is_file():
        pytest.skip(f"{part} is not present")
    extra = [(m.__name__, m) for m in (view_cells, select_cover) if m.__name__ not in BUILTIN_MODULES]
    pipe = Pipeline(load_registry(extra=extra), {"view": "view_cells", "select": "select_cover"})
    pipe.open(part)
    result = pipe.run(progress=Progress())
    views, sel, cov, reach = (result.artifacts[k] for k in ("viewpoints", "selection", "coverage", "reach"))
    assert sel.status == "optimal" and len(sel.chosen) < len(views)
    assert reach.reachable[sel.chosen].all()
    covered = np.zeros(len(views.cell_patch), bool)
    for j in sel.chosen:
        covered[views.cells[j]] = True
    reachable_cover = np.zeros(len(views.cell_patch), bool)
    for j in np.flatnonzero(reach.reachable):
        reachable_cover[views.cells[j]] = True
    assert np.array_equal(covered, reachable_cover)
    # every face of a covered cell is seen: the verifier's shortfall lies in cells left out
    assert math.isfinite(cov.area_percent) and cov.area_percent > 50
