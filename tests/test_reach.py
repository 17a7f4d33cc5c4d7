"""The reach stage: hand poses from viewpoints, branches, rolls, costs, reasons."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from workbench.api import Progress
from workbench.cell import default_cell
from workbench.model import Cell, Reach, Setup
from workbench.transforms import inverse, roll_matrix, rpy_matrix, transform
from workbench.model import Viewpoints
from workbench.robot import PUMA560_QLIM_DEG, puma560, puma560_arm
from workbench.sensor import KP_D50
from workbench.stages import reach as reach_stage
from workbench.stages.reach import evaluate

ROOT = Path(__file__).resolve().parents[1]


def make_cell(qlim_deg=PUMA560_QLIM_DEG) -> Cell:
    """Part 0.3 m along world x of the table origin, robot base 0.5 m along -y, facing +y."""
    return Cell(setups=(Setup(transform(np.eye(3), [0.3, 0.0, 0.0]),
                              transform(rpy_matrix(0, 0, math.pi / 2), [0.0, -0.5, 0.1])),),
                T_hand_camera=transform(np.eye(3), [0.0, 0.0, 0.15]),
                qlim=np.radians(np.array(qlim_deg, dtype=float)), qd_max=np.ones(6),
                q_home=np.radians([0, 45, -135, 0, -90, 0]), arm=puma560_arm())


def views_from_camera_poses(T_part_camera: np.ndarray, cells=None) -> Viewpoints:
    k = len(T_part_camera)
    return Viewpoints(
        positions=T_part_camera[:, :3, 3].copy(), directions=T_part_camera[:, :3, 2].copy(),
        ups=-T_part_camera[:, :3, 1].copy(), standoffs=np.full(k, 0.8), patch=np.arange(k) % 2,
        faces=tuple(np.zeros(0, np.int64) for _ in range(k)), bound_by=("fov",) * k, sensor=KP_D50,
        cells=tuple(np.asarray(c, np.int64) for c in cells) if cells else (),
        cell_patch=np.array([0, 0, 1, 1]) if cells else np.zeros(0, np.int64), method="test")


def camera_poses_at(cell: Cell, q: np.ndarray) -> np.ndarray:
    """T_part_camera of the camera when the robot stands at joint angles q (k, 6)."""
    T_base_hand = puma560(qlim=cell.qlim).fk_batch(q)
    return inverse(cell.T_base_part()) @ T_base_hand @ cell.T_hand_camera


Q_GOOD = np.radians([[10, 50, -140, 5, -60, 20], [-30, 30, -120, -10, -80, -40], [40, 60, -160, 20, -45, 100]])


def test_reachable_viewpoints_get_their_best_branch_and_hand_pose():
    cell = make_cell()
    views = views_from_camera_poses(camera_poses_at(cell, Q_GOOD))
    r = evaluate(views, cell)
    r.validate()
    assert r.reachable.all() and (r.branch >= 0).all()
    robot = puma560(qlim=cell.qlim)
    w_given = robot.manipulability(Q_GOOD)
    assert (r.manipulability >= w_given - 1e-12).all()  # the best over all branches
    assert np.allclose(r.cost, 1 / r.manipulability)
    assert np.allclose(r.manipulability, np.nanmax(r.branch_w.reshape(3, 16), axis=1))
    for i in range(3):
        # forward kinematics of the chosen joints gives the viewpoint's camera (with its roll)
        T_cam = inverse(cell.T_base_part()) @ robot.fk(r.q[i]) @ cell.T_hand_camera
        assert np.abs(T_cam - r.T_part_camera(views, i)).max() < 1e-9
        assert robot.within_limits(r.q[i])
    # a 180 deg roll about the optical axis only turns joint 6, so w ties and roll 0 is kept
    assert np.allclose(r.roll, 0.0)
    assert np.allclose(np.nanmax(r.branch_w[:, 0], axis=1), np.nanmax(r.branch_w[:, 1], axis=1))


def test_the_hand_pose_is_the_named_product():
    cell = make_cell()
    views = views_from_camera_poses(camera_poses_at(cell, Q_GOOD[:1]))
    r = evaluate(views, cell)
    setup = cell.setups[0]
    want = (inverse(setup.T_world_base) @ setup.T_world_part @ views.T_part_camera(0) @ roll_matrix(math.pi)
            @ inverse(cell.T_hand_camera))
    assert np.abs(r.T_base_hand[0, 1] - want).max() < 1e-12


def test_roll_180_rescues_a_joint_6_limit():
    lim = list(PUMA560_QLIM_DEG)
    lim[5] = (-20.0, 20.0)
    cell = make_cell(lim)
    T = camera_poses_at(cell, np.radians([[10, 50, -140, 5, -60, 0]])) @ roll_matrix(math.pi)
    r = evaluate(views_from_camera_poses(T), cell)
    assert r.reachable[0] and r.roll[0] == pytest.approx(math.pi)
    assert abs(r.q[0, 5]) < math.radians(20)
    assert not r.branch_within[0, 0].any()  # as planned, every branch needs J6 near 180 deg
    only_0 = evaluate(views_from_camera_poses(T), cell, rolls=(0.0,))
    assert not only_0.reachable[0] and only_0.reasons[0] == "joint limits"


def test_unreachable_viewpoints_say_why_and_cost_infinity():
    q_singular = np.array([10, 50, -140, 5, 0, 20])
    cell = make_cell([(v - 15, v + 15) for v in q_singular])  # only this arm/elbow branch fits
    far = transform(np.eye(3), [3.0, 0.0, 0.5])[None]
    T = np.concatenate([far, camera_poses_at(cell, np.radians([q_singular, q_singular + [0, 0, 0, 0, -10, 0]]))])
    views = views_from_camera_poses(T)
    r = evaluate(views, cell, min_manipulability=1e-3)
    r.validate()
    assert r.reachable.tolist() == [False, False, True]
    assert r.reasons[:2] == ("beyond reach", "singular")
    assert np.isinf(r.cost[:2]).all() and np.isnan(r.q[:2]).all() and (r.branch[:2] == -1).all()
    assert r.stats["unreachable_by_reason"] == {"beyond reach": 1, "singular": 1}
    assert r.stats["wrist_singular_viewpoints"] == 1
    # w = |a2 u (a3 s3 + d4 c3) s5| (see test_robot) at the reachable one, q5 = -10 deg
    q = np.radians(q_singular + [0, 0, 0, 0, -10, 0])
    u = 0.4318 * np.cos(q[1]) + 0.0203 * np.cos(q[1] + q[2]) - 0.4318 * np.sin(q[1] + q[2])
    w = abs(0.4318 * u * (0.0203 * np.sin(q[2]) + 0.4318 * np.cos(q[2])) * np.sin(q[4]))
    assert r.manipulability[2] == pytest.approx(w, rel=1e-9)
    assert r.cost[2] == pytest.approx(1 / w, rel=1e-9)


def test_cells_no_reachable_candidate_covers_are_reported_by_patch():
    cell = make_cell()
    far = transform(np.eye(3), [3.0, 0.0, 0.5])[None]
    T = np.concatenate([camera_poses_at(cell, Q_GOOD[:2]), far])
    views = views_from_camera_poses(T, cells=[[0, 1], [1, 2], [3]])
    progress = Progress()
    r = reach_stage.run({"viewpoints": views, "cell": cell}, {"min_manipulability": 1e-3, "rolls": "both"},
                        progress)
    assert r.stats["cells_reachable"] == 3 and r.stats["patches_reached"] == 1
    assert r.stats["uncoverable_cells_by_patch"] == {1: [3]}
    assert any("1 of 4 cells" in w and "1 (1)" in w for w in progress.warnings)


def test_validate_rejects_inconsistent_reach():
    cell = make_cell()
    r = evaluate(views_from_camera_poses(camera_poses_at(cell, Q_GOOD)), cell)
    bad = Reach(**{**r.__dict__, "cost": r.cost * 2})
    with pytest.raises(ValueError, match="cost"):
        bad.validate()
    bad = Reach(**{**r.__dict__, "branch": np.full(3, -1, np.int64)})
    with pytest.raises(ValueError, match="branch"):
        bad.validate()


@pytest.fixture(scope="module")
def hood():
    vc = pytest.importorskip("workbench.stages.view_cells")
    if not (ROOT / "sample_parts" / "hood.wrl").is_file():
        pytest.skip("sample parts missing")
    from workbench.pipeline import Pipeline
    from workbench.plugins import BUILTIN_MODULES, load_registry
    extra = [] if vc.__name__ in BUILTIN_MODULES else [("view_cells", vc)]
    pipe = Pipeline(load_registry(extra=extra), {"view": "view_cells"})
    pipe.open(ROOT / "sample_parts" / "hood.wrl")
    res = pipe.run(upto="view")
    return res.artifacts["mesh"], res.artifacts["patches"], res.artifacts["viewpoints"]


def test_default_setups_reach_most_hood_patches(hood):
    mesh, patches, views = hood
    single = evaluate(views, default_cell(mesh.vertices, views=views, max_setups=1))
    cell = default_cell(mesh.vertices, views=views)
    r = evaluate(views, cell)
    r.validate()
    s = r.stats
    # one base reaches the top but no flange: the camera works 0.75 m or more off the surface,
    # and the flanges stand at table height on every side; each setup adds one side
    assert single.stats["patches_reached"] <= 2 < s["patches_reached"]
    assert 2 * s["patches_reached"] > s["patches"] and len(cell.setups) <= 6
    assert single.reachable.sum() < r.reachable.sum() and (r.reachable >= single.reachable).all()
    assert 0 not in s["uncoverable_cells_by_patch"]  # the top panel, 83 % of the area
    # each reachable candidate is in the setup where some branch has the largest |det J|
    robot = puma560(qlim=cell.qlim)
    for i in np.flatnonzero(r.reachable)[::40]:
        T_cam = inverse(cell.T_base_part(int(r.setup[i]))) @ robot.fk(r.q[i]) @ cell.T_hand_camera
        assert np.abs(T_cam - r.T_part_camera(views, i)).max() < 1e-9
        others = [evaluate(type(views)(**{**views.__dict__, **{k: getattr(views, k)[i:i + 1] for k in
                                          ("positions", "directions", "ups", "standoffs", "patch")},
                                       "faces": views.faces[i:i + 1], "bound_by": views.bound_by[i:i + 1],
                                       "cells": views.cells[i:i + 1]}),
                           type(cell)(**{**cell.__dict__, "setups": (setup,)})).manipulability[0]
                  for setup in cell.setups]
        assert r.manipulability[i] == pytest.approx(max(others), rel=1e-12)
        assert others[r.setup[i]] == pytest.approx(max(others), rel=1e-12)
    assert sum(s["assigned_to_setup"]) == s["reachable"]


def test_the_derived_half_turn_roll_gives_the_solved_one(monkeypatch):
    """With the camera on the approach axis the 180 deg roll is derived from the 0 deg one; the
    reach of every candidate is what solving both rolls gives."""
    vertices = np.array([[x, y, z] for x in (-0.4, 0.4) for y in (-0.3, 0.3) for z in (0.0, 0.25)])
    cell = default_cell(vertices)
    rng = np.random.default_rng(2)
    q = rng.uniform(np.radians(-60), np.radians(60), (60, 6))
    T = camera_poses_at(cell, q)
    derived = evaluate(views_from_camera_poses(T), cell)
    monkeypatch.setattr(reach_stage, "camera_on_approach_axis", lambda T: False)
    solved = evaluate(views_from_camera_poses(T), cell)
    for name in ("reachable", "setup", "branch", "roll", "branch_within"):
        np.testing.assert_array_equal(getattr(derived, name), getattr(solved, name))
    assert np.allclose(derived.manipulability, solved.manipulability, rtol=1e-12)
    assert np.allclose(derived.branch_w, solved.branch_w, rtol=1e-12, equal_nan=True)
    assert derived.reasons == solved.reasons and derived.reachable.sum() > 10


def test_setup_screening_is_the_same_with_the_derived_roll(monkeypatch):
    import workbench.cell as cell_module

    vertices = np.array([[x, y, z] for x in (-0.4, 0.4) for y in (-0.3, 0.3) for z in (0.0, 0.25)])
    cell = default_cell(vertices)
    rng = np.random.default_rng(3)
    T = camera_poses_at(cell, rng.uniform(np.radians(-70), np.radians(70), (80, 6)))
    pool = np.stack([T for _, _, T in cell_module.setup_pool(vertices)])
    robot = puma560()
    derived = cell_module.reachable_views(robot, pool, T, cell.T_hand_camera, cell.q_home)
    monkeypatch.setattr(cell_module, "camera_on_approach_axis", lambda T: False)
    solved = cell_module.reachable_views(robot, pool, T, cell.T_hand_camera, cell.q_home)
    np.testing.assert_array_equal(derived, solved)
    assert 0 < derived.sum() < derived.size
