"""Calibration tasks on files, shared by ``workbench calibrate`` and the TUI's calibration screen.

Each task reads the data files (formats: :mod:`.io`), runs the solver and builds the
:class:`~.io.Calibration` that ``--out`` writes, so both front ends write the same bytes:

- :func:`localize_files` - ``T_world_base`` from point pairs;
- :func:`tsai_file` - camera intrinsics by Tsai's RAC from Willson's ``xw yw zw Xf Yf`` file;
- :func:`handeye_files` - ``T_hand_camera`` (and ``T_world_base``) from robot and camera poses;
- :func:`write` - merge the calibration into a file (atomically), as ``--out`` does.

Paths are stored in the file's report as given, so the same path text gives the same file.
Bad input raises :class:`~workbench.calib.CalibrationError` naming the file and line.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from . import CalibrationError
from . import io as cio

TSAI_SENSOR = (576.0, 576.0, 0.023, 0.023)
"""Default sensor constants Ncx, Nfx, dx, dy (Willson's test camera, mm)."""

TSAI_SIZE = (576, 384)
"""Default image size, pixels."""


@dataclass(frozen=True, eq=False)
class Outcome:
    """A finished task.

    task : ``"localize"``, ``"tsai"`` or ``"handeye"``.
    result : the solver's result (``Localization``, ``TsaiCalibration`` or ``HandEye``), lengths in
        the input ``units`` (hand/eye: metres).
    calibration : what ``--out`` writes (metres).   units : length unit of the input files.
    compared : hand/eye only, the other methods' results with ``compare``.
    """

    task: str
    result: object
    calibration: cio.Calibration
    units: str
    compared: tuple = ()


def _scale(units: str) -> float:
    if units not in cio.UNITS:
        raise CalibrationError(f"unknown length unit {units!r}; choose from {', '.join(sorted(cio.UNITS))}")
    return cio.UNITS[units]


@contextmanager
def _naming(*paths):
    """Give a solver's error (which knows no file) the data files it came from."""
    try:
        yield
    except CalibrationError as exc:
        if exc.path is not None:
            raise
        raise CalibrationError(exc.message, path=", ".join(str(p) for p in paths), where=exc.where) from None


def localize_files(base, world, method: str = "quaternion", units: str = "mm") -> Outcome:
    """Robot localization: ``base`` and ``world`` are files of ``x y z`` lines (the same points)."""
    from .localize import localize

    s = _scale(units)
    p1, p2 = cio.read_points(base), cio.read_points(world)
    with _naming(base, world):
        res = localize(p1, p2, method=method)
    T = res.T
    T[:3, 3] *= s
    report = {"localize": {"method": method, "points": len(res.errors), "rms_m": res.rms * s,
                           "max_m": res.max_error * s, "base": str(base), "world": str(world)}}
    return Outcome("localize", res, cio.Calibration(T_world_base=T, report=report), units)


def tsai_file(data, sensor=TSAI_SENSOR, size=TSAI_SIZE, centre=None, coplanar: bool | None = None,
              fix_centre: bool = False, optimize_sx: bool | None = None, objective: str = "sensor",
              willson: bool = False, units: str = "mm") -> Outcome:
    """Tsai RAC calibration of Willson's data file ``data``.

    sensor : (Ncx, Nfx, dx, dy) in mm.   size : (W, H) pixels.   centre : (Cx, Cy) initial image
    centre, px (None: the image middle).   coplanar : None picks the method from the data.
    willson : stop where Willson's program stops (``converge=False``).
    """
    from . import tsai

    s = _scale(units)
    world, image = cio.read_tsai_data(data)
    if centre is None:
        centre = (size[0] / 2.0, size[1] / 2.0)
    with _naming(data):
        res = tsai.calibrate(world, image, tsai.Sensor(*sensor), centre, coplanar=coplanar,
                             optimize_centre=not fix_centre, optimize_sx=optimize_sx, objective=objective,
                             converge=not willson)
    kind = "coplanar" if res.coplanar else "non-coplanar"
    Tcw = res.T_camera_world
    Tcw[:3, 3] *= s
    camera = cio.Camera(int(size[0]), int(size[1]), res.K, "tsai", (res.kappa1_normalized,))
    report = {"camera": {
        "method": f"tsai-{kind}", "points": len(world), "f_m": res.f * s, "kappa1_per_m2": res.kappa1 / s ** 2,
        "sx": res.sx, "reprojection_mean_px": res.mean_error, "reprojection_rms_px": res.rms_error,
        "reprojection_max_px": res.max_error, "T_camera_world": Tcw, "data": str(data)}}
    return Outcome("tsai", res, cio.Calibration(camera=camera, report=report), units)


def handeye_files(robot, camera, method: str = "shah", robot_poses: str = "hand-in-base", world_base=None,
                  compare: bool = False, units: str = "mm") -> Outcome:
    """Hand/eye calibration from files of 4 x 4 matrices (see :func:`.io.read_matrices`).

    robot_poses : ``"hand-in-base"`` (T_base_hand) or ``"base-in-hand"`` (their inverses).
    world_base : calibration file holding T_world_base (needed by ``direct``).
    compare : also run every other method (the ``compared`` of the outcome).
    """
    from . import handeye

    if robot_poses not in ("hand-in-base", "base-in-hand"):
        raise CalibrationError(f"robot poses must be 'hand-in-base' or 'base-in-hand', got {robot_poses!r}")
    s = _scale(units)
    A = cio.scale_poses(cio.read_matrices(robot), s)  # metres from here on
    B = cio.scale_poses(cio.read_matrices(camera), s)
    if robot_poses == "base-in-hand":
        A = handeye.invert(A)
    W = None
    if world_base:
        W = cio.read_calibration(world_base).T_world_base
        if W is None:
            raise CalibrationError("the file has no T_world_base", path=world_base)
    elif method == "direct":
        raise CalibrationError("the direct method needs a world-base file (a calibration file with T_world_base)")
    methods = [method] + ([m for m in handeye.METHODS if m != method and (m != "direct" or W is not None)]
                          if compare else [])
    with _naming(robot, camera):
        results = [handeye.calibrate(A, B, m, T_world_base=W) for m in methods]
    best = results[0]
    report = {"handeye": {"method": best.method, "stations": len(A), "rms_rotation_deg": best.rms_rotation,
                          "rms_translation_m": best.rms_translation, "robot": str(robot), "camera": str(camera)}}
    found_base = best.T_world_base if best.T_world_base is not None and best.method != "direct" else None
    cal = cio.Calibration(T_world_base=found_base, T_hand_camera=best.T_hand_camera, report=report)
    return Outcome("handeye", best, cal, units, tuple(results[1:]))


def write(path, calibration: cio.Calibration) -> cio.Calibration:
    """Write ``calibration`` into ``path``, keeping the parts of an existing file it does not
    have (what ``--out`` does). Returns what was written."""
    try:
        return cio.write_calibration(path, calibration)
    except OSError as exc:
        raise CalibrationError(exc.strerror or str(exc), path=str(path)) from None


def rpy_degrees(T: np.ndarray) -> np.ndarray:
    """(3,) Rx, Ry, Rz in degrees of the rotation of a (3, 3) or (4, 4) transform (R = Rz Ry Rx)."""
    from .tsai import matrix_to_rpy

    return np.degrees(matrix_to_rpy(np.asarray(T, float)[:3, :3]))
