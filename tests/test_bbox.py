"""Covering rectangles: optimal against brute force, covering, exact aspect; known boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.bbox import aspect_rectangle, aspect_rectangles, bounding_box, bounding_boxes, min_area_rectangle

ANGLES = np.arange(3600) * np.pi / 3600


def extents(points: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Extents along u(t) and v(t) = u(t + 90 deg) for every angle, by brute force."""
    u = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    pu, pv = points @ u.T, points @ v.T
    return np.ptp(pu, axis=0), np.ptp(pv, axis=0)


def assert_covers(points, center, axis, length, width):
    scale = 1.0 + np.abs(points).max()
    rel = points - center
    perp = np.array([-axis[1], axis[0]])
    assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-12)
    assert (np.abs(rel @ axis) <= length / 2 + 1e-9 * scale).all()
    assert (np.abs(rel @ perp) <= width / 2 + 1e-9 * scale).all()


coords = st.floats(-10, 10, allow_nan=False, allow_infinity=False, allow_subnormal=False)
point_sets = st.lists(st.tuples(coords, coords), min_size=1, max_size=25).map(
    lambda p: np.array(p, dtype=np.float64))


@settings(max_examples=300, deadline=None)
@given(point_sets, st.floats(0.25, 4.0))
def test_aspect_rectangle_covers_and_beats_brute_force(points, aspect):
    center, axis, length, width = aspect_rectangle(points, aspect)
    assert_covers(points, center, axis, length, width)
    assert length == pytest.approx(aspect * width, rel=1e-12, abs=1e-300)
    along, across = extents(points, ANGLES)
    brute = np.maximum(along, aspect * across).min()
    assert length <= brute * (1 + 1e-9) + 1e-12


@settings(max_examples=100, deadline=None)
@given(st.lists(point_sets, min_size=1, max_size=6), st.floats(0.25, 4.0))
def test_a_batch_of_sets_gives_each_set_its_own_rectangle(sets, aspect):
    """One batch mixes single points, segments and hulls of any size; each set gets exactly
    what it gets alone."""
    sets = sets + [np.c_[np.cos(t), np.sin(t)] for t in [np.linspace(0.0, 6.2, 700)]]
    center, axis, length, width = aspect_rectangles(sets, aspect)
    for i, points in enumerate(sets):
        c, a, L, W = aspect_rectangle(points, aspect)
        assert np.array_equal(center[i], c) and np.array_equal(axis[i], a)
        assert (length[i], width[i]) == (L, W)


def test_bounding_boxes_equal_one_at_a_time():
    rng = np.random.default_rng(4)
    sets = [rng.normal(size=(n, 3)) for n in (1, 2, 9, 80)]
    fronts = [v / np.linalg.norm(v) for v in rng.normal(size=(4, 3))]
    for box, pts, front in zip(bounding_boxes(sets, fronts, 4 / 3), sets, fronts):
        alone = bounding_box(pts, front, 4 / 3)
        for name in ("center", "front", "right", "up"):
            assert np.array_equal(getattr(box, name), getattr(alone, name))
        assert (box.length, box.width, box.depth) == (alone.length, alone.width, alone.depth)


@settings(max_examples=300, deadline=None)
@given(point_sets)
def test_min_area_rectangle_covers_and_beats_brute_force(points):
    center, axis, length, width = min_area_rectangle(points)
    assert_covers(points, center, axis, length, width)
    assert length >= width
    along, across = extents(points, ANGLES)
    assert length * width <= (along * across).min() * (1 + 1e-9) + 1e-12


def rotated_rectangle(center, angle, length, width, interior=20, seed=1):
    """Corners and interior points of a length x width rectangle turned by ``angle``."""
    u = np.array([math.cos(angle), math.sin(angle)])
    v = np.array([-u[1], u[0]])
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * 0.5
    local = np.vstack([local, np.random.default_rng(seed).uniform(-0.5, 0.5, (interior, 2))])
    return np.asarray(center) + local[:, :1] * length * u + local[:, 1:] * width * v, u


def same_axis(a, b):
    return abs(abs(float(np.dot(a, b))) - 1.0) < 1e-12


def test_known_rectangle_comes_back():
    pts, u = rotated_rectangle((5.0, -2.0), 0.3, 2.0, 1.0)
    center, axis, length, width = min_area_rectangle(pts)
    assert center == pytest.approx([5.0, -2.0], abs=1e-12)
    assert same_axis(axis, u) and length == pytest.approx(2.0) and width == pytest.approx(1.0)
    center, axis, length, width = aspect_rectangle(pts, 2.0)
    assert center == pytest.approx([5.0, -2.0], abs=1e-12)
    assert same_axis(axis, u) and length == pytest.approx(2.0) and width == pytest.approx(1.0)
    # 4:3: the long side 2.0 still binds (turning lengthens it), the short side grows to 1.5
    center, axis, length, width = aspect_rectangle(pts, 4 / 3)
    assert same_axis(axis, u) and length == pytest.approx(2.0) and width == pytest.approx(1.5)


def test_segment_lies_on_the_diagonal():
    """Not an edge-flush optimum: a unit segment fits a 0.8 x 0.6 rectangle (diagonal 1)."""
    center, axis, length, width = aspect_rectangle(np.array([[0.0, 0.0], [1.0, 0.0]]), 4 / 3)
    assert length == pytest.approx(0.8, rel=1e-12) and width == pytest.approx(0.6, rel=1e-12)
    assert center == pytest.approx([0.5, 0.0])
    assert abs(axis[0]) == pytest.approx(0.8, rel=1e-12)


def test_single_point_and_bad_input():
    center, axis, length, width = aspect_rectangle(np.array([[1.0, 2.0], [1.0, 2.0]]), 4 / 3)
    assert center == pytest.approx([1.0, 2.0]) and length == 0.0 and width == 0.0
    with pytest.raises(ValueError):
        aspect_rectangle(np.zeros((0, 2)), 4 / 3)
    with pytest.raises(ValueError):
        aspect_rectangle(np.array([[0.0, np.nan]]), 4 / 3)


def test_bounding_box_of_a_tilted_plate():
    """A 0.6 x 0.45 plate turned 30 deg about x, seen along minus its normal."""
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    plate = np.array([[0, 0, 0], [0.6, 0, 0], [0.6, 0.45, 0], [0, 0.45, 0], [0.3, 0.2, 0]]) @ rot.T
    front = -rot[:, 2]
    box = bounding_box(plate, front, 4 / 3)
    assert box.center == pytest.approx(rot @ [0.3, 0.225, 0], abs=1e-12)
    assert box.length == pytest.approx(0.6) and box.width == pytest.approx(0.45)
    assert box.depth == pytest.approx(0.0, abs=1e-12)
    assert same_axis(box.right, rot[:, 0])
    assert np.cross(box.front, box.up) == pytest.approx(box.right, abs=1e-12)
    assert box.up @ box.front == pytest.approx(0.0, abs=1e-12)
