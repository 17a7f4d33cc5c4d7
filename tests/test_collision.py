"""Safety shell segment tests, roadmap detours and clearance on a flat plate."""

import numpy as np
import pytest

from workbench.collision import SafetyShell, box_waypoints, detour_costs
from workbench.model import Mesh


def plate(half=1.0, n=4) -> Mesh:
    """A square sheet z = 0, |x|, |y| <= half, as an n x n grid of quads."""
    g = np.linspace(-half, half, n + 1)
    x, y = np.meshgrid(g, g, indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    idx = np.arange(x.size).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return Mesh(v, f.astype(np.int64))


@pytest.fixture(scope="module")
def shell():
    return SafetyShell(plate(), 0.05)


def test_segments_through_beside_and_above(shell):
    a = np.array([[0.2, 0.3, 0.5], [0.2, 0.3, 0.5], [1.03, 0.0, 0.5], [1.2, 0.0, 0.5], [0.0, 0.0, 0.04]])
    b = np.array([[0.1, -0.2, -0.5], [-0.4, 0.1, 0.3], [1.03, 0.0, -0.5], [1.2, 0.0, -0.5], [0.5, 0.0, 0.04]])
    # through the sheet, above it, past the border within the margin, past it beyond
    assert shell.blocked(a[:4], b[:4]).tolist() == [True, False, True, False]
    # a segment that never leaves the margin band crosses no shell triangle: its end points
    # lie inside the margin, which is what the route stages flag
    assert not shell.blocked(a[4:], b[4:])[0]
    assert (shell.distance(np.stack([a[4], b[4]])) < shell.margin).all()


def test_clearance_of_a_segment_above_the_plate(shell):
    cl = shell.clearance(np.array([[-0.5, 0.0, 0.3]]), np.array([[0.5, 0.2, 0.3]]))
    assert cl[0] == pytest.approx(0.3, abs=1e-9)
    assert shell.distance(np.array([[2.0, 0.0, 0.0]]))[0] == pytest.approx(1.0)


def test_box_waypoints_lie_on_the_grown_box():
    w = box_waypoints(plate(), 0.5, per_side=2)
    assert len(w) == 26  # 3 x 3 x 3 grid minus its centre
    assert np.allclose(w.max(axis=0), [1.5, 1.5, 0.5]) and np.allclose(w.min(axis=0), [-1.5, -1.5, -0.5])


def test_detours_go_around_the_plate(shell):
    p = np.array([[0.0, 0.0, 0.6], [0.1, 0.2, -0.6], [0.5, 0.5, 0.6], [-0.5, 0.3, -0.6]])
    dc = detour_costs(p, shell)
    straight = np.linalg.norm(p[:, None] - p[None], axis=2)
    assert dc.blocked.tolist() == [[False, True, False, True], [True, False, True, False],
                                   [False, True, False, True], [True, False, True, False]]
    assert not dc.unreachable.any()
    assert np.allclose(dc.cost, dc.cost.T)
    assert (dc.cost >= straight - 1e-12).all()
    assert np.allclose(dc.cost[~dc.blocked], straight[~dc.blocked])
    # a detour from above to below must pass the border: at least up-over-the-edge length
    for i, j in ((0, 1), (2, 3)):
        legs = np.vstack([p[i], dc.path(i, j), p[j]])
        assert len(legs) > 2
        assert tsp_length(legs) == pytest.approx(dc.cost[i, j])
        for s, e in zip(legs[:-1], legs[1:]):
            assert not crosses_plate(s, e)
        assert not shell.blocked(legs[:-1], legs[1:]).any()
    # metric: the triangle inequality holds for the detour costs
    n = len(p)
    for i in range(n):
        for j in range(n):
            assert (dc.cost[i, j] <= dc.cost[i] + dc.cost[:, j] + 1e-9).all()


def tsp_length(pts):
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def crosses_plate(s, e, half=1.0):
    """Analytic check: the segment meets z = 0 inside the square."""
    if s[2] * e[2] > 0:
        return False
    if s[2] == e[2]:
        return s[2] == 0 and max(abs(s[0]), abs(s[1])) <= half
    t = s[2] / (s[2] - e[2])
    q = s + t * (e - s)
    return max(abs(q[0]), abs(q[1])) <= half


def test_within_agrees_with_the_exact_distance(shell):
    rng = np.random.default_rng(7)
    pts = rng.uniform([-1.3, -1.3, -0.3], [1.3, 1.3, 0.3], size=(2000, 3))
    for radius in (0.02, 0.05, 0.2):
        d = shell.distance(pts)
        clear_cut = np.abs(d - radius) > 1e-9
        assert (shell.within(pts, radius) == (d < radius))[clear_cut].all()
    # a point right above the centre, and one beyond the corner at distance sqrt(2) * 0.1
    assert shell.within(np.array([[0.0, 0.0, 0.049], [1.1, 1.1, 0.0]]), 0.05).tolist() == [True, False]
    assert shell.within(np.array([[1.1, 1.1, 0.0]]), 0.15).tolist() == [True]
    assert shell.within(np.zeros((0, 3)), 0.05).shape == (0,)


def test_shells_are_shared_per_mesh_and_margin():
    mesh = plate()
    a = SafetyShell.of(mesh, 0.05)
    assert SafetyShell.of(mesh, 0.05) is a
    assert SafetyShell.of(mesh, 0.04) is not a
    assert SafetyShell.of(plate(), 0.05) is not a  # equal geometry, another part
    assert a.part is SafetyShell(mesh, 0.05).part  # the part's own trimesh is shared too
