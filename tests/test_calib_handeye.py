"""Hand/eye: the dissertation's direct method (eq. 5.6-5.7), AX = XB and AX = ZB (OpenCV), on
synthetic truth and on Tabb's real dataset 1.

Tabb tolerance: the README expects a re-estimate within ~0.1 deg and ~0.1 mm of the published X
and Z. Its "0.031 deg mean" residual of A_i X = Z B_i is the floor of an arccos-of-trace angle
on matrices printed to 6 digits; with the atan2 angle the residuals are ~1e-5 deg. The published
rotations are printed to 6 digits (1e-6 rad, 6e-5 deg), so every method is asked to land within
2e-4 deg and 0.02 mm, far inside the README's tolerance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.calib import CalibrationError, handeye
from workbench.calib import io as cio


@pytest.fixture(scope="module")
def tabb():
    d = Path(__file__).resolve().parents[1].parent / "shared" / "realdata" / "handeye_tabb"
    if not d.is_dir():
        pytest.skip("../shared/realdata is not present")
    B = cio.read_matrices(d / "robot_cali.txt")  # T_hand_base (base -> gripper)
    A = cio.read_matrices(d / "details.txt")  # T_camera_world ("newA for i")
    X, Z = cio.read_tabb_solution(d / "transformations.txt")
    return handeye.invert(B), A, X, Z


def test_tabb_files(tabb):
    T_base_hand, T_camera_world, X, Z = tabb
    assert T_base_hand.shape == T_camera_world.shape == (88, 4, 4)
    assert X[0, 3] == pytest.approx(-382.141) and Z[1, 3] == pytest.approx(29.718)


@pytest.mark.parametrize("method", handeye.METHODS)
def test_tabb_reproduces_published_X_and_Z(tabb, method):
    T_base_hand, T_camera_world, X, Z = tabb
    res = handeye.calibrate(T_base_hand, T_camera_world, method, T_world_base=X)
    rot, trans = handeye.pose_error(res.T_hand_camera, handeye.invert(Z))
    assert rot < 2e-4 and trans < 0.02
    if method in handeye.ROBOT_WORLD_METHODS:
        rot, trans = handeye.pose_error(res.T_world_base, X)
        assert rot < 2e-4 and trans < 0.02
    # spread of the grid pose over the stations: the data's rounding, not zero
    assert 1e-6 < res.rotation_residuals.mean() < 1e-4 and res.rotation_residuals.max() < 1e-3
    assert res.translation_residuals.max() < 0.05


def test_direct_method_is_exact_on_exact_data():
    scene = handeye.synthetic_scene(6, np.random.default_rng(4))
    res = handeye.direct(scene.T_world_base, scene.T_base_hand, scene.T_camera_world)
    np.testing.assert_allclose(res.T_hand_camera, scene.T_hand_camera, atol=1e-9)
    assert res.rms_rotation < 1e-9 and res.rms_translation < 1e-9
    # one station is enough for the direct method: eq. 5.7 on station 0 by hand
    one = handeye.direct(scene.T_world_base, scene.T_base_hand[:1], scene.T_camera_world[:1])
    by_hand = (np.linalg.inv(scene.T_base_hand[0]) @ np.linalg.inv(scene.T_world_base)
               @ np.linalg.inv(scene.T_camera_world[0]))
    np.testing.assert_allclose(one.T_hand_camera, by_hand, atol=1e-9)


def test_rotation_angle_is_exact_near_zero_and_half_turn():
    for angle in (1e-9, 1e-6, 0.3, np.pi - 1e-6):
        c, s = np.cos(angle), np.sin(angle)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        assert handeye.rotation_angle(R) == pytest.approx(np.degrees(angle), rel=1e-9)
    assert handeye.rotation_angle(np.eye(3)) == 0.0


def test_noise_sweep():
    levels = ((0.0, 0.0), (0.1, 0.5), (1.0, 5.0))
    rows = handeye.noise_sweep(levels=levels, stations=12, trials=4, seed=1)
    assert len(rows) == len(levels) * len(handeye.METHODS)
    cell = {(r.method, r.rot_noise_deg): r for r in rows}
    for m in handeye.METHODS:
        assert cell[m, 0.0].rot_error_deg < 1e-6 and cell[m, 0.0].trans_error_mm < 1e-6
        assert cell[m, 1.0].rot_median_deg > cell[m, 0.1].rot_median_deg
    # errors of the order of the noise for the well-behaved methods
    for m in ("direct", "park", "shah"):
        assert 0.01 < cell[m, 0.1].rot_error_deg < 0.5
    table = handeye.format_sweep(rows)
    assert table.splitlines()[0].startswith("| noise (deg / mm) | direct | tsai")
    assert len(table.splitlines()) == 2 + len(levels)


def test_bad_input():
    scene = handeye.synthetic_scene(5, np.random.default_rng(0))
    with pytest.raises(CalibrationError, match="mismatched stations: 5 robot poses against 4"):
        handeye.hand_eye(scene.T_base_hand, scene.T_camera_world[:4])
    with pytest.raises(CalibrationError, match="too few stations: 2"):
        handeye.robot_world_hand_eye(scene.T_base_hand[:2], scene.T_camera_world[:2])
    bad = scene.T_camera_world.copy()
    bad[1, :3, :3] *= 2
    with pytest.raises(CalibrationError, match="camera pose 1 is not a rotation"):
        handeye.hand_eye(scene.T_base_hand, bad)
    with pytest.raises(CalibrationError, match="needs T_world_base"):
        handeye.calibrate(scene.T_base_hand, scene.T_camera_world, "direct")
    with pytest.raises(CalibrationError, match="unknown hand/eye method"):
        handeye.calibrate(scene.T_base_hand, scene.T_camera_world, "magic")
