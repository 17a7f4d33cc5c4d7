"""Routes over several setups: per setup, concatenated, no travel between setups."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.api import Progress
from workbench.setup_route import concatenate, merged_stats, per_setup, visit_setups
from workbench.stages import route_local, route_tlt

from test_route import inputs_for, params_of


def two_rows():
    """Six viewpoints on two lines 5 m apart; the reach stage puts the far line in setup 1."""
    pts = np.array([[0.0, 0, 1], [0.5, 0, 1], [1.0, 0, 1], [0.0, 5, 1], [0.5, 5, 1], [1.0, 5, 1]])
    reach = SimpleNamespace(setup=np.array([1, 1, 1, 0, 0, 0]), reachable=np.ones(6, bool))
    return pts, reach


@pytest.mark.parametrize("stage, run, params", [
    ("best", route_local.run_best, route_local.BEST_PARAMS),
    ("tlt", route_tlt.run, route_tlt.TLT_PARAMS),
    ("olt", route_local.run_olt, route_local.COST_PARAMS),
])
def test_each_setup_is_routed_on_its_own_and_visited_in_turn(stage, run, params):
    pts, reach = two_rows()
    inputs = {**inputs_for(pts, chosen=[0, 3, 1, 4, 2, 5]), "reach": reach}
    tour = run(inputs, params_of(params, cost="euclidean", budget=0.2), Progress())
    tour.validate()
    assert tour.setups.tolist() == [0, 0, 0, 1, 1, 1]
    assert sorted(tour.order[:3].tolist()) == [3, 4, 5] and sorted(tour.order[3:].tolist()) == [0, 1, 2]
    # the best path along a line of three points 0.5 m apart is 1 m; no 5 m jump between setups
    assert tour.segment_lengths.tolist() == pytest.approx([0.5, 0.5, 0.0, 0.5, 0.5])
    assert tour.length == pytest.approx(2.0) and tour.euclidean_length == pytest.approx(2.0)
    assert not tour.blocked[2] and len(tour.waypoints[2]) == 0
    assert len(set(tour.groups[:3].tolist()) & set(tour.groups[3:].tolist())) == 0


def test_one_setup_routes_once_and_labels_the_visits():
    pts, _ = two_rows()
    reach = SimpleNamespace(setup=np.full(6, 2), reachable=np.ones(6, bool))
    tour = route_local.run_best({**inputs_for(pts), "reach": reach},
                                params_of(route_local.BEST_PARAMS, cost="euclidean", budget=0.2), Progress())
    assert tour.setups.tolist() == [2] * 6 and tour.length == pytest.approx(7.0)  # 1 m, the 5 m jump, 1 m


def test_unreachable_viewpoints_go_with_the_first_setup():
    reach = SimpleNamespace(setup=np.array([-1, 2, 1, -1]))
    assert visit_setups(np.array([0, 1, 2, 3]), reach).tolist() == [0, 2, 1, 0]
    assert visit_setups(np.array([1, 0]), None).tolist() == [0, 0]


def test_concatenate_sums_lengths_and_times_and_keeps_joint_rows():
    pts, reach = two_rows()
    params = params_of(route_local.BEST_PARAMS, cost="euclidean", budget=0.2)
    a = route_local.run_best({**inputs_for(pts, chosen=[0, 1, 2]), "reach": reach}, params, Progress())
    b = route_local.run_best({**inputs_for(pts, chosen=[3, 4]), "reach": reach}, params, Progress())
    a = type(a)(**{**a.__dict__, "joint_time": 1.5, "q": np.zeros((3, 6))})
    b = type(b)(**{**b.__dict__, "joint_time": 0.25, "q": np.ones((2, 6))})
    tour = concatenate([a, b], [0, 3])
    tour.validate()
    assert tour.order.tolist() == a.order.tolist() + b.order.tolist()
    assert tour.setups.tolist() == [0, 0, 0, 3, 3]
    assert tour.joint_time == pytest.approx(1.75) and tour.q.tolist() == [[0.0] * 6] * 3 + [[1.0] * 6] * 2
    assert tour.length == pytest.approx(a.length + b.length) == pytest.approx(1.5)
    assert [s["setup"] for s in tour.stats["by_setup"]] == [0, 3]
    with pytest.raises(ValueError, match="non-decreasing"):
        type(tour)(**{**tour.__dict__, "setups": np.array([0, 3, 0, 3, 3])}).validate()


def test_concatenate_merges_the_setups_stats_by_kind():
    pts, reach = two_rows()
    params = params_of(route_local.BEST_PARAMS, cost="euclidean", budget=0.2)
    a = route_local.run_best({**inputs_for(pts, chosen=[0, 1, 2]), "reach": reach}, params, Progress())
    b = route_local.run_best({**inputs_for(pts, chosen=[3, 4]), "reach": reach}, params, Progress())
    c = route_local.run_best({**inputs_for(pts, chosen=[5]), "reach": reach}, params, Progress())
    per_setup = [
        {"min_clearance": 0.12, "max_detour": 0.5, "pairs": 3, "blocked_pairs": 1, "seconds": 0.25,
         "bound_exact": True, "threshold": 0.4, "start": "tlt", "cases": {"start": 1}},
        {"min_clearance": 0.07, "max_detour": 0.9, "pairs": 1, "blocked_pairs": 0, "seconds": 0.5,
         "bound_exact": np.bool_(False), "threshold": 0.8, "start": "olt", "extra": 2},
        {"min_clearance": np.float64(0.3), "pairs": np.int64(0), "seconds": 0.125, "late": 4.0},
    ]
    tours = [type(t)(**{**t.__dict__, "stats": st}) for t, st in zip((a, b, c), per_setup)]
    stats = concatenate(tours, [0, 1, 2]).stats
    assert stats["min_clearance"] == pytest.approx(0.07)  # the least, not 0.49
    assert stats["max_detour"] == pytest.approx(0.9)
    assert stats["pairs"] == 4 and stats["blocked_pairs"] == 1 and stats["seconds"] == pytest.approx(0.875)
    assert stats["bound_exact"] is False
    assert stats["extra"] == 2 and stats["late"] == pytest.approx(4.0)  # keys the first setup lacks
    assert not {"threshold", "start", "cases"} & set(stats)
    assert [s["setup"] for s in stats["by_setup"]] == [0, 1, 2]
    assert [s["min_clearance"] for s in stats["by_setup"]] == [0.12, 0.07, 0.3]
    assert stats["by_setup"][0]["start"] == "tlt" and stats["by_setup"][1]["threshold"] == 0.8
    assert merged_stats([{"bound_exact": True}, {"bound_exact": True}]) == {"bound_exact": True}
    assert merged_stats([{"n": 1}, {"n": "one"}]) == {}


def test_per_setup_passes_each_setup_its_own_selection():
    pts, reach = two_rows()
    seen = []

    def route(inputs, params, progress):
        seen.append(inputs["selection"].chosen.tolist())
        return route_local.run_olt(inputs, params, progress)

    inputs = {**inputs_for(pts, chosen=[5, 0, 4, 1]), "reach": reach}
    per_setup(route, inputs, params_of(route_local.COST_PARAMS, cost="euclidean"), Progress())
    assert seen == [[5, 4], [0, 1]]  # setup 0 first, each in selection order
