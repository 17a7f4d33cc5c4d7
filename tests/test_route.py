"""Clustering, the two-level TSP with its Theorem 4.3.1 bound, the route stages and bad input."""

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from test_collision import crosses_plate, plate

from workbench import tsp
from workbench.api import Progress
from workbench.errors import InputError
from workbench.model import Selection, Viewpoints
from workbench import cluster as route_cluster
from workbench import route as route_core
from workbench.stages import route_local, route_tlt


def views_at(points: np.ndarray, facing_down=None) -> Viewpoints:
    k = len(points)
    d = np.tile([0.0, 0.0, -1.0], (k, 1))
    if facing_down is not None:
        d[~facing_down] *= -1
    return Viewpoints(positions=np.asarray(points, float), directions=d, ups=np.tile([0.0, 1.0, 0.0], (k, 1)),
                      standoffs=np.ones(k), patch=np.zeros(k, np.int64),
                      faces=tuple(np.zeros(0, np.int64) for _ in range(k)), bound_by=("fov",) * k, sensor=None)


def inputs_for(points, mesh=None, chosen=None):
    chosen = np.arange(len(points)) if chosen is None else np.asarray(chosen)
    return {"viewpoints": views_at(points), "mesh": mesh if mesh is not None else plate(),
            "selection": Selection(chosen=chosen.astype(np.int64), method="all", status="all")}


def params_of(stage_params, **over):
    return {**{p.name: p.default for p in stage_params}, **over}


def clustered(seed, groups=6, per=12, spread=0.05):
    rng = np.random.default_rng(seed)
    centres = rng.random((groups, 3)) * [4.0, 3.0, 0.5]
    return (centres[:, None, :] + spread * rng.standard_normal((groups, per, 3))).reshape(-1, 3)


# -- clustering -------------------------------------------------------------------------------

def test_nearest_earlier_and_threshold_clustering_by_hand():
    x = np.array([0.0, 1.0, 10.0, 10.5, 2.5])[:, None]
    parent, dist = route_cluster.nearest_earlier(tsp.euclidean_matrix(x))
    assert parent.tolist() == [-1, 0, 1, 2, 1]
    assert dist[1:].tolist() == [1.0, 9.0, 0.5, 1.5]
    assert route_cluster.nn_clustering(parent, dist, 1.0).tolist() == [0, 0, 1, 1, 2]
    assert route_cluster.nn_clustering(parent, dist, 1.5).tolist() == [0, 0, 1, 1, 0]


def test_cluster_finds_separated_groups_and_splits_big_ones():
    p = clustered(0, groups=4, per=10, spread=0.02)
    c = tsp.euclidean_matrix(p)
    res = route_cluster.cluster(p, c, n_g=4, n_p=100)
    assert res.count == 4
    assert sorted(np.bincount(res.labels).tolist()) == [10, 10, 10, 10]
    for g in res.groups():  # every true cluster is one group
        assert len(set(np.asarray(g) // 10)) == 1
    halved = route_cluster.cluster(p, c, n_g=4, n_p=5)
    assert halved.before_split == 4 and halved.count == 8
    assert np.bincount(halved.labels).max() <= 5


def test_cluster_rejects_n_p_below_two():
    p = clustered(1)
    with pytest.raises(InputError, match="N_p"):
        route_cluster.cluster(p, tsp.euclidean_matrix(p), n_p=1)


# -- two-level TSP ----------------------------------------------------------------------------

def test_group_graph_by_hand():
    x = np.array([0.0, 1.0, 5.0, 7.0, 20.0])[:, None]
    labels = np.array([0, 0, 1, 1, 2])
    d, src, dst = route_core.group_graph(tsp.euclidean_matrix(x), labels, 3)
    assert d.tolist() == [[0, 4, 19], [4, 0, 13], [19, 13, 0]]
    assert (src[0, 1], dst[0, 1]) == (1, 2) and (src[2, 1], dst[2, 1]) == (4, 3)


def test_lemma_constructions():
    p = np.array([0, 1, 2, 3, 4, 5])
    assert route_core._lemma_paths(p, 2, 4)[0].tolist() == [2, 1, 0, 3, 5, 4]
    assert route_core._lemma_paths(p, 2, 3)[0].tolist() == [2, 1, 0, 5, 4, 3]
    assert route_core._lemma_paths(p, 2, None)[0].tolist() == [2, 1, 0, 3, 4, 5]


@pytest.mark.parametrize("seed", range(6))
def test_two_level_is_a_path_within_the_theorem_bound(seed):
    p = clustered(seed, groups=5 + seed, per=8 + 3 * seed) if seed % 2 else np.random.default_rng(seed).random((150, 3))
    c = tsp.euclidean_matrix(p)
    order, groups, st = route_core.two_level(c, p, dp_max=8 if seed < 3 else 4)
    assert sorted(order.tolist()) == list(range(len(p)))
    # the groups are visited consecutively
    changes = np.count_nonzero(np.diff(groups))
    assert changes == st["groups"] - 1
    assert tsp.path_length(order, c) <= st["bound"] + 1e-9
    assert st["bound"] == pytest.approx(st["ip"] + st["sfhp"] + 2 * st["sum_diameter"])
    assert sum(st["cases"].values()) == (st["groups"] if st["groups"] > 1 else 0)


def test_two_level_with_exact_parts_obeys_theorem_against_the_optimum():
    rng = np.random.default_rng(7)
    p = np.concatenate([rng.random((3, 2)) * 0.1, rng.random((3, 2)) * 0.1 + [1, 0], rng.random((2, 2)) * 0.1 + [0, 1]])
    c = tsp.euclidean_matrix(p)
    order, _, st = route_core.two_level(c, p, n_g=3, n_p=4)
    assert st["bound_exact"]
    opt = min(tsp.path_length(q, c) for q in itertools.permutations(range(len(p))))
    assert tsp.path_length(order, c) <= opt + 2 * st["sum_diameter"] + 1e-9


def test_case_four_extends_to_the_next_entry():
    # the middle group's closest points to both neighbours coincide at x = 5
    x = np.array([[0.0, 0], [0.5, 0], [5.0, 0], [5.0, 1.0], [5.0, 1.5], [10.0, 0], [10.5, 0]])
    c = tsp.euclidean_matrix(x)
    order, _, st = route_core.two_level(c, x, n_g=3, n_p=3)
    assert st["cases"]["coincide"] == 1
    assert sorted(order.tolist()) == list(range(7))
    assert tsp.path_length(order, c) <= st["bound"] + 1e-9


# -- stages -----------------------------------------------------------------------------------

@pytest.mark.parametrize("runner,params", [(route_tlt.run, route_core.TLT_PARAMS),
                                           (route_local.run_best, route_local.BEST_PARAMS),
                                           (route_local.run_olt, route_local.COST_PARAMS)])
def test_stages_route_around_the_plate(runner, params):
    rng = np.random.default_rng(3)
    top = np.c_[rng.uniform(-0.8, 0.8, (12, 2)), np.full(12, 0.6)]
    bottom = np.c_[rng.uniform(-0.8, 0.8, (12, 2)), np.full(12, -0.6)]
    pts = np.concatenate([top, bottom])
    tour = runner(inputs_for(pts), params_of(params, budget=0.3) if "budget" in {p.name for p in params}
                  else params_of(params), Progress())
    tour.validate()
    assert sorted(tour.order.tolist()) == list(range(24))
    assert tour.blocked.sum() >= 1 and not tour.flagged.any()
    for k, (i, j) in enumerate(zip(tour.order[:-1], tour.order[1:])):
        legs = np.vstack([pts[i], tour.waypoints[k], pts[j]])
        assert all(not crosses_plate(a, b) for a, b in zip(legs[:-1], legs[1:]))
        assert tour.segment_lengths[k] == pytest.approx(np.linalg.norm(np.diff(legs, axis=0), axis=1).sum())
    assert tour.length >= tour.euclidean_length


def test_best_is_no_worse_than_its_candidates():
    p = clustered(4, groups=8, per=10)
    c = tsp.euclidean_matrix(p)
    order, _, method, st = route_local.best_route(c, p, {"cost": "euclidean", "budget": 0.5, "olt_max": 100})
    assert sorted(order.tolist()) == list(range(80))
    assert method.endswith("+improved")
    assert tsp.path_length(order, c) <= min(v["length"] for v in st["candidates"].values()) + 1e-9
    assert set(st["candidates"]) == {"tlt", "olt", "greedy"}


def test_check_clearance_measures_the_route():
    pts = np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 0.5]])
    tour = route_tlt.run(inputs_for(pts), params_of(route_core.TLT_PARAMS, check_clearance=True), Progress())
    assert tour.stats["min_clearance"] == pytest.approx(0.5)
    assert tour.length == pytest.approx(1.0)


def test_bad_input():
    prm = params_of(route_local.BEST_PARAMS)
    one = route_local.run_best(inputs_for(np.array([[0.0, 0, 1]])), prm, Progress())
    one.validate()
    assert one.order.tolist() == [0] and one.length == 0.0
    none = route_tlt.run(inputs_for(np.zeros((0, 3))), params_of(route_core.TLT_PARAMS), Progress())
    assert len(none) == 0
    with pytest.raises(InputError, match="same position"):
        route_local.run_best(inputs_for(np.array([[0.0, 0, 1], [1.0, 0, 1], [0.0, 0, 1]])), prm, Progress())
    views = views_at(np.array([[0.0, 0, 1], [1.0, 0, 1]]))
    bad = Viewpoints(**{**views.__dict__, "positions": np.array([[0.0, 0, 1], [np.nan, 0, 1]])})
    with pytest.raises(InputError, match="NaN"):
        route_tlt.run({**inputs_for(views.positions), "viewpoints": bad}, params_of(route_core.TLT_PARAMS), Progress())
    with pytest.raises(InputError, match="N_p"):
        route_tlt.run(inputs_for(clustered(0)), params_of(route_core.TLT_PARAMS, n_p=1), Progress())


def test_selection_subset_maps_back_to_viewpoint_ids():
    pts = np.array([[0.0, 0, 1], [5.0, 0, 1], [1.0, 0, 1], [2.0, 0, 1]])
    tour = route_tlt.run(inputs_for(pts, chosen=[0, 2, 3]), params_of(route_core.TLT_PARAMS, cost="euclidean"),
                         Progress())
    assert sorted(tour.order.tolist()) == [0, 2, 3]
    assert tour.length == pytest.approx(2.0)


# -- joint space --------------------------------------------------------------------------------

def test_choose_branches_by_hand():
    speed = np.array([1.0, 1, 1, 1, 1, 1])

    def move(a, b):
        return (np.abs(b - a) / speed).max(axis=-1)

    z = np.zeros(6)
    options = [np.array([z, z + 3]), np.array([z + 2.5, z + 0.5]), np.array([z + 3])]
    choice, total = route_local.choose_branches(options, move)
    # 0 -> 0.5 -> 3 costs 0.5 + 2.5 = 3.0; 3 -> 2.5 -> 3 costs 1.0, the best
    assert choice.tolist() == [1, 0, 0] and total == pytest.approx(1.0)


def random_options(seed: int, n: int = 7) -> list[np.ndarray]:
    """1 to 4 random joint vectors (m_i, 6) per viewpoint."""
    rng = np.random.default_rng(seed)
    return [rng.uniform(-2.0, 2.0, (rng.integers(1, 5), 6)) for _ in range(n)]


def slow_wrist(a, b):
    return (np.abs(b - a) / np.array([1.0, 1, 1, 2, 2, 2])).max(axis=-1)


def test_branch_times_score_orders_like_the_branch_programme():
    options = random_options(0)
    times = route_local.BranchTimes(options, slow_wrist)
    rng = np.random.default_rng(1)
    for _ in range(5):
        order = rng.permutation(7)
        assert times.total(order) == pytest.approx(
            route_local.choose_branches([options[i] for i in order], slow_wrist)[1], rel=1e-12)
    # a splice of positions 2..5 of [virtual, *order, virtual] scores as the order it makes
    ext = np.concatenate([[7], order, [7]])
    F, B = times.forward(ext), times.backward(ext)
    seqs = np.array([ext[2:6][::-1], ext[[3, 2, 5, 4]], ext[2:6]])
    got = times.spliced(F, B, ext, 2, seqs)
    want = [times.total(np.concatenate([ext[1:2], s, ext[6:8]])) for s in seqs]
    assert got == pytest.approx(want, rel=1e-12)
    assert F[-1].min() == pytest.approx(B[0].min(), rel=1e-12) == pytest.approx(times.total(order), rel=1e-12)
    least = times.least()
    a, b = 2, 5
    assert least[a, b] == pytest.approx(min(slow_wrist(x, y) for x in options[a] for y in options[b]))


@pytest.mark.parametrize("seed", range(4))
def test_joint_order_search_finds_the_exhaustive_optimum_of_seven_stops(seed):
    options = random_options(seed)
    times = route_local.BranchTimes(options, slow_wrist)
    best = min(times.total(np.array(p)) for p in itertools.permutations(range(7)) if p[0] < p[-1])
    order, scored, applied = route_local.improve_joint_order(np.arange(7), times, 10**6)
    assert sorted(order.tolist()) == list(range(7)) and applied >= 1
    assert times.total(order) == pytest.approx(best, rel=1e-12)
    assert best < times.total(np.arange(7)) - 1.0
    # the budget counts scored moves: none allowed leaves the order as it was
    same, scored, applied = route_local.improve_joint_order(np.arange(7), times, 0)
    assert same.tolist() == list(range(7)) and scored == applied == 0
    again = route_local.improve_joint_order(np.arange(7), times, 10**6)[0]
    assert again.tolist() == order.tolist()


def test_route_joint_with_a_reach_stub():
    pytest.importorskip("workbench.stages.reach")
    from workbench.robot import puma560_arm
    pts = np.array([[0.0, 0, 1], [1.0, 0, 1], [2.0, 0, 1]])
    q = np.array([np.zeros(6), np.full(6, 0.2), np.full(6, 0.1)])
    branch_q = np.full((3, 2, 8, 6), np.nan)
    branch_q[:, 0, 0] = q
    branch_q[:, 1, 3] = q + 1.0
    within = ~np.isnan(branch_q[..., 0])
    reach = SimpleNamespace(reachable=np.ones(3, bool), setup=np.zeros(3, np.int64), q=q, branch_q=branch_q,
                            branch_within=within, branch_w=np.where(within, 0.5, np.nan), min_manipulability=1e-3)
    cell = SimpleNamespace(arm=puma560_arm(), qlim=None, qd_max=np.ones(6))
    inp = {**inputs_for(pts), "reach": reach, "cell": cell}
    tour = route_local.run_joint(inp, params_of(route_local.BEST_PARAMS, budget=0.2), Progress())
    tour.validate()
    # joint order by time: 0 -> 0.1 -> 0.2 rad takes 0.2 s at 1 rad/s
    assert tour.order.tolist() in ([0, 2, 1], [1, 2, 0])
    assert tour.joint_time == pytest.approx(0.2)
    assert tour.q.shape == (3, 6)


def test_default_route_search_is_reproducible():
    """The stage default counts kicks instead of seconds, so plans replay byte for byte."""
    rng = np.random.default_rng(3)
    p = rng.random((120, 3))
    c = tsp.euclidean_matrix(p)
    a = route_local.best_route(c, p, {"cost": "euclidean", "search": "reproducible"})[0]
    b = route_local.best_route(c, p, {"cost": "euclidean", "search": "reproducible"})[0]
    assert np.array_equal(a, b)
    assert {q.name: q.default for q in route_local.BEST_PARAMS}["search"] == "reproducible"
