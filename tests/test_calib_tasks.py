"""workbench.calib.tasks (the file-level tasks the CLI and the TUI share) and Tsai's
object-space error."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.calib import CalibrationError, tasks, tsai


def _camera(image, world, kappa1=0.0) -> tsai.TsaiCalibration:
    """Camera on the world z axis 1000 mm away, f = 50 mm, image centre at pixel (0, 0)."""
    image, world = np.array(image, float), np.array(world, float)
    return tsai.TsaiCalibration(sensor=tsai.WILLSON_SENSOR, Cx=0.0, Cy=0.0, sx=1.0, f=50.0, kappa1=kappa1,
                                R=np.eye(3), T=np.array([0.0, 0.0, 1000.0]), world=world, image=image,
                                coplanar=True, objective="sensor", image_residuals=np.zeros_like(image),
                                sensor_errors=np.zeros(len(image)), optimized=())


def test_object_error_is_the_distance_from_the_line_of_sight():
    # the world origin seen 10 px right of the centre: Xd = 0.23 mm, the ray (0.23, 0, 50)
    # passes the point (0, 0, 1000) at 1000 sin(atan(0.23 / 50)) = 4.59995 mm
    cam = _camera([[10.0, 0.0]], [[0.0, 0.0, 0.0]])
    assert cam.object_errors[0] == pytest.approx(1000 * 0.23 / np.hypot(0.23, 50.0), rel=1e-12)
    assert cam.object_errors[0] == pytest.approx(4.59995, abs=1e-5)
    # 100 px down with distortion: the ray goes through the undistorted Yu = Yd (1 + kappa1 Yd^2)
    yu = 2.3 * (1 - 6e-4 * 2.3 ** 2)
    cam = _camera([[0.0, 100.0]], [[0.0, 0.0, 0.0]], kappa1=-6e-4)
    assert cam.object_errors[0] == pytest.approx(1000 * yu / np.hypot(yu, 50.0), rel=1e-12)
    # a point on that line of sight has no error, at any depth
    cam = _camera([[0.0, 100.0]] * 2, [[0.0, yu / 50 * 1000, 0.0], [0.0, yu / 50 * 1500, 500.0]], kappa1=-6e-4)
    np.testing.assert_allclose(cam.object_errors, 0.0, atol=1e-9)


def test_object_error_on_willson_data_matches_the_synthesis_noise(realdata):
    # csyn: target points N(0, 0.04 mm) per axis, image points N(0, 0.02 px); at depth Tz / f the
    # pixel noise is 0.02 * 0.023 * Tz / f mm; two axes lie across the line of sight
    out = tasks.tsai_file(realdata / "calib_tsai" / "ncc_cd.dat")
    res = out.result
    sigma = np.hypot(0.04, 0.02 * tsai.WILLSON_SENSOR.dpy * res.T[2] / res.f)
    rms = np.sqrt(np.mean(res.object_errors ** 2))
    assert rms == pytest.approx(np.sqrt(2) * sigma, rel=0.1)  # 0.0602 against 0.0596 mm


def test_errors_name_the_data_files(realdata, tmp_path):
    a = tmp_path / "a.txt"
    a.write_text("0 0 0\n1 0 0\n")
    with pytest.raises(CalibrationError, match=r"a\.txt, .*a\.txt: too few points: 2"):
        tasks.localize_files(a, a)
    cc = realdata / "calib_tsai" / "cc_cd.dat"
    with pytest.raises(CalibrationError, match=r"cc_cd\.dat: the world points are coplanar"):
        tasks.tsai_file(cc, coplanar=False)
    with pytest.raises(CalibrationError, match="unknown length unit 'yd'"):
        tasks.tsai_file(cc, units="yd")
    with pytest.raises(CalibrationError, match=r"cal\.toml: .*(directory|No such)"):
        tasks.write(tmp_path / "missing" / "cal.toml", tasks.tsai_file(cc, willson=True).calibration)
    assert not (tmp_path / "missing").exists()
