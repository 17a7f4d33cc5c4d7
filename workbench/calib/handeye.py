"""Hand/eye calibration (dissertation 5.1.4).

Frames: base {B}, hand {H}, camera {C}, world {W} (the table carrying the calibration grid).
``T_a_b`` is the pose of frame b in frame a. The data of station i are the robot pose
``T_base_hand[i]`` (forward kinematics) and the grid pose ``T_camera_world[i]`` (the camera
calibration's extrinsics, the dissertation's OBJ).

Methods, all returning :class:`HandEye`:

- :func:`direct` - the dissertation's method: with T_world_base from robot localization,
  ``T_base_camera = T_world_base^-1 OBJ^-1`` (eq. 5.6) and
  ``T_hand_camera = T_base_hand^-1 T_base_camera`` (eq. 5.7), per station; the estimate is the
  chordal mean over the stations.
- :func:`hand_eye` - AX = XB from relative motions by OpenCV ``calibrateHandEye``:
  Tsai-Lenz, Park-Martin, Horaud, Andreff, Daniilidis.
- :func:`robot_world_hand_eye` - AX = ZB by OpenCV ``calibrateRobotWorldHandEye`` (Shah, Li),
  which returns T_world_base as well.

Residuals (:attr:`HandEye.rotation_residuals`, :attr:`HandEye.translation_residuals`): with
the estimate, every station gives the grid's pose in the base frame
``T_base_hand[i] T_hand_camera T_camera_world[i]``; a fixed grid makes them equal, so the
residual of a station is its deviation from their mean.

:func:`noise_sweep` measures every method on synthetic stations with known truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import CalibrationError
from .localize import localize

HAND_EYE_METHODS = ("tsai", "park", "horaud", "andreff", "daniilidis")
ROBOT_WORLD_METHODS = ("shah", "li")
METHODS = ("direct",) + HAND_EYE_METHODS + ROBOT_WORLD_METHODS


@dataclass(frozen=True, eq=False)
class HandEye:
    """A hand/eye estimate.

    method : one of :data:`METHODS`.
    T_hand_camera : (4, 4) camera pose in the hand frame.
    T_world_base : (4, 4) or None; the base pose in the world (input of ``direct``, output of
        the robot-world methods).
    rotation_residuals : (n,) degrees, translation_residuals : (n,) input length units, per
        station (see the module docstring).
    """

    method: str
    T_hand_camera: np.ndarray
    T_world_base: np.ndarray | None
    rotation_residuals: np.ndarray
    translation_residuals: np.ndarray

    @property
    def rms_rotation(self) -> float:
        return float(np.sqrt(np.mean(self.rotation_residuals ** 2)))

    @property
    def rms_translation(self) -> float:
        return float(np.sqrt(np.mean(self.translation_residuals ** 2)))


# -- small SE(3) helpers -------------------------------------------------------------------------
def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms."""
    T = np.asarray(T, float)
    R, t = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.ravel(t)
    return T


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle in degrees of (..., 3, 3) rotations.

    ``atan2(sin, cos)`` from the skew part and the trace: exact to rounding near 0 and 180 deg,
    where ``arccos`` of the trace alone loses half the digits (a rotation orthonormal only to
    1e-6 would read as up to 0.1 deg).
    """
    R = np.asarray(R, dtype=np.float64)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arctan2(np.linalg.norm(w, axis=-1) / 2.0, c))


def pose_error(T_est: np.ndarray, T_ref: np.ndarray) -> tuple[float, float]:
    """Rotation error (degrees) and translation error (length) between two (4, 4) poses."""
    return (float(rotation_angle(T_est[:3, :3].T @ T_ref[:3, :3])),
            float(np.linalg.norm(T_est[:3, 3] - T_ref[:3, 3])))


def mean_pose(T: np.ndarray) -> np.ndarray:
    """(4, 4) chordal L2 mean of (n, 4, 4) poses: SVD projection of the mean rotation."""
    U, _, Vt = np.linalg.svd(T[:, :3, :3].mean(axis=0))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return make_T(R, T[:, :3, 3].mean(axis=0))


def check_poses(T_base_hand, T_camera_world, need: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Validate station data: two (n, 4, 4) arrays of rigid transforms with the same n >= need."""
    A, B = np.asarray(T_base_hand, float), np.asarray(T_camera_world, float)
    for name, T in (("robot", A), ("camera", B)):
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise CalibrationError(f"{name} poses have shape {T.shape}, expected (n, 4, 4)")
        if not np.isfinite(T).all():
            raise CalibrationError(f"{name} poses contain NaN or infinity")
        R = T[:, :3, :3]
        bad = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2)) > 1e-3
        bad |= np.abs(np.linalg.det(R) - 1.0) > 1e-3
        if bad.any():
            raise CalibrationError(f"{name} pose {int(np.flatnonzero(bad)[0])} is not a rotation "
                                   "(check the pose convention and units)")
    if len(A) != len(B):
        raise CalibrationError(f"mismatched stations: {len(A)} robot poses against {len(B)} camera poses")
    if len(A) < need:
        raise CalibrationError(f"too few stations: {len(A)}, this method needs at least {need}")
    return A, B


def _residuals(T_base_hand, T_camera_world, X):
    target = T_base_hand @ X @ T_camera_world  # grid pose in the base frame, per station
    M = mean_pose(target)
    rot = rotation_angle(np.einsum("ji,njk->nik", M[:3, :3], target[:, :3, :3]))
    return rot, np.linalg.norm(target[:, :3, 3] - M[:3, 3], axis=1)


def _result(method, A, B, X, W=None) -> HandEye:
    rot, trans = _residuals(A, B, X)
    return HandEye(method=method, T_hand_camera=X, T_world_base=W, rotation_residuals=rot,
                   translation_residuals=trans)


# -- methods ----------------------------------------------------------------------------------------
def direct(T_world_base, T_base_hand, T_camera_world) -> HandEye:
    """The dissertation's direct method (eq. 5.6-5.7), averaged over the stations.

    T_world_base : (4, 4) from robot localization.   T_base_hand, T_camera_world : (n, 4, 4).
    """
    A, B = check_poses(T_base_hand, T_camera_world, need=1)
    W = np.asarray(T_world_base, float)
    if W.shape != (4, 4):
        raise CalibrationError(f"T_world_base has shape {W.shape}, expected (4, 4)")
    T_base_camera = invert(W) @ invert(B)  # eq. 5.6
    X = mean_pose(invert(A) @ T_base_camera)  # eq. 5.7
    return _result("direct", A, B, X, W)


def _flags(cv2):
    return {"tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK,
            "horaud": cv2.CALIB_HAND_EYE_HORAUD, "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
            "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
            "shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}


def hand_eye(T_base_hand, T_camera_world, method: str = "park") -> HandEye:
    """AX = XB by OpenCV ``calibrateHandEye`` (needs >= 3 stations with non-parallel rotation axes).

    T_base_hand : (n, 4, 4) gripper -> base.   T_camera_world : (n, 4, 4) target -> camera.
    """
    import cv2

    if method not in HAND_EYE_METHODS:
        raise CalibrationError(f"unknown AX = XB method {method!r}; choose from {', '.join(HAND_EYE_METHODS)}")
    A, B = check_poses(T_base_hand, T_camera_world, need=3)
    R, t = cv2.calibrateHandEye(list(A[:, :3, :3]), list(A[:, :3, 3]), list(B[:, :3, :3]), list(B[:, :3, 3]),
                                method=_flags(cv2)[method])
    X = make_T(R, t)
    if not np.isfinite(X).all():
        raise CalibrationError(f"{method}: degenerate robot motions (rotations about parallel axes?)")
    return _result(method, A, B, X)


def robot_world_hand_eye(T_base_hand, T_camera_world, method: str = "shah") -> HandEye:
    """AX = ZB by OpenCV ``calibrateRobotWorldHandEye``; also estimates T_world_base."""
    import cv2

    if method not in ROBOT_WORLD_METHODS:
        raise CalibrationError(f"unknown AX = ZB method {method!r}; choose from {', '.join(ROBOT_WORLD_METHODS)}")
    A, B = check_poses(T_base_hand, T_camera_world, need=3)
    T_hand_base = invert(A)
    R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(
        list(B[:, :3, :3]), list(B[:, :3, 3]), list(T_hand_base[:, :3, :3]), list(T_hand_base[:, :3, 3]),
        method=_flags(cv2)[method])
    W, Z = make_T(R_bw, t_bw), make_T(R_gc, t_gc)  # T_world_base, T_camera_hand
    if not (np.isfinite(W).all() and np.isfinite(Z).all()):
        raise CalibrationError(f"{method}: degenerate robot motions")
    return _result(method, A, B, invert(Z), W)


def calibrate(T_base_hand, T_camera_world, method: str, T_world_base=None) -> HandEye:
    """Dispatch on ``method`` (one of :data:`METHODS`); ``direct`` needs ``T_world_base``."""
    if method == "direct":
        if T_world_base is None:
            raise CalibrationError("the direct method needs T_world_base from robot localization")
        return direct(T_world_base, T_base_hand, T_camera_world)
    if method in HAND_EYE_METHODS:
        return hand_eye(T_base_hand, T_camera_world, method)
    if method in ROBOT_WORLD_METHODS:
        return robot_world_hand_eye(T_base_hand, T_camera_world, method)
    raise CalibrationError(f"unknown hand/eye method {method!r}; choose from {', '.join(METHODS)}")


# -- synthetic stations and the noise sweep -----------------------------------------------------
def _rotvec(v: np.ndarray) -> np.ndarray:
    """(n, 3) rotation vectors -> (n, 3, 3) matrices (Rodrigues); a (3,) vector gives (3, 3)."""
    v = np.asarray(v, float)
    w = np.atleast_2d(v)
    theta = np.linalg.norm(w, axis=1)
    k = w / np.maximum(theta, 1e-300)[:, None]
    Kx = np.zeros((len(w), 3, 3))
    Kx[:, 0, 1], Kx[:, 0, 2], Kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    Kx -= np.swapaxes(Kx, 1, 2)
    R = np.eye(3) + np.sin(theta)[:, None, None] * Kx + (1 - np.cos(theta))[:, None, None] * (Kx @ Kx)
    return R if v.ndim == 2 else R[0]


@dataclass(frozen=True, eq=False)
class Scene:
    """Synthetic eye-in-hand cell, lengths in mm.

    T_world_base, T_hand_camera : (4, 4) truth.   T_base_hand, T_camera_world : (n, 4, 4).
    """

    T_world_base: np.ndarray
    T_hand_camera: np.ndarray
    T_base_hand: np.ndarray
    T_camera_world: np.ndarray


def synthetic_scene(stations: int, rng: np.random.Generator) -> Scene:
    """Camera stations about 600 mm above a grid at the world origin, tilted up to 30 degrees."""
    W = make_T(_rotvec(np.array([0.0, 0.0, np.radians(30)])), [450.0, -250.0, -50.0])
    X = make_T(_rotvec(np.array([0.05, -0.1, np.radians(90)])), [40.0, -25.0, 110.0])
    tilt = np.radians(rng.uniform(5, 30, stations))
    azim = rng.uniform(0, 2 * np.pi, stations)
    view = np.column_stack([np.sin(tilt) * np.cos(azim), np.sin(tilt) * np.sin(azim), -np.cos(tilt)])
    eye = -600.0 * view + rng.normal(0, 30, (stations, 3))
    poses = []
    for e, z in zip(eye, view):
        x = np.cross(z, [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z]) @ _rotvec(np.array([0, 0, rng.uniform(-np.pi, np.pi)]))
        poses.append(make_T(R, e))
    T_world_camera = np.array(poses)
    T_base_hand = invert(W) @ T_world_camera @ invert(X)
    return Scene(W, X, T_base_hand, invert(T_world_camera))


def perturb(T: np.ndarray, rot_deg: float, trans: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 4, 4) poses with an isotropic rotation noise (sigma degrees per axis) and translation
    noise (sigma per axis) applied in their own frame."""
    n = len(T)
    dR = _rotvec(rng.normal(0, np.radians(rot_deg), (n, 3)))
    out = T.copy()
    out[:, :3, :3] = T[:, :3, :3] @ dR
    out[:, :3, 3] = T[:, :3, 3] + rng.normal(0, trans, (n, 3))
    return out


@dataclass(frozen=True)
class SweepRow:
    """One cell of the noise sweep: error of ``method`` at one noise level over the trials
    (mean and median; a large mean over a small median means occasional failures)."""

    method: str
    rot_noise_deg: float
    trans_noise_mm: float
    rot_error_deg: float
    trans_error_mm: float
    rot_median_deg: float
    trans_median_mm: float


NOISE_LEVELS = ((0.0, 0.0), (0.05, 0.25), (0.1, 0.5), (0.2, 1.0), (0.5, 2.5), (1.0, 5.0))
"""(rotation sigma in degrees, translation sigma in mm) of the camera poses in the sweep."""


def noise_sweep(levels=NOISE_LEVELS, stations: int = 15, trials: int = 10, localization_points: int = 8,
                seed: int = 0, methods=METHODS) -> list[SweepRow]:
    """T_hand_camera error of every method against camera-pose noise.

    Per trial: a :func:`synthetic_scene`, camera poses perturbed by :func:`perturb`, robot
    poses exact. The direct method gets T_world_base from :func:`localize` on
    ``localization_points`` table points whose world and base coordinates carry the same
    translation noise. Returns one :class:`SweepRow` per (level, method).
    """
    rng = np.random.default_rng(seed)
    rows = []
    for rot, trans in levels:
        err = {m: [] for m in methods}
        for _ in range(trials):
            scene = synthetic_scene(stations, rng)
            cams = perturb(scene.T_camera_world, rot, trans, rng)
            pts_world = np.column_stack([rng.uniform(-300, 300, (localization_points, 2)),
                                         rng.uniform(0, 200, localization_points)])
            W = scene.T_world_base
            pts_base = (pts_world - W[:3, 3]) @ W[:3, :3]
            loc = localize(pts_base + rng.normal(0, trans, pts_base.shape),
                           pts_world + rng.normal(0, trans, pts_world.shape))
            for m in methods:
                est = calibrate(scene.T_base_hand, cams, m, T_world_base=loc.T)
                err[m].append(pose_error(est.T_hand_camera, scene.T_hand_camera))
        for m in methods:
            e = np.array(err[m])
            rows.append(SweepRow(m, rot, trans, float(e[:, 0].mean()), float(e[:, 1].mean()),
                                float(np.median(e[:, 0])), float(np.median(e[:, 1]))))
    return rows


def format_sweep(rows: list[SweepRow], statistic: str = "mean") -> str:
    """Markdown table: one row per noise level, per method ``rotation deg / translation mm``
    (``statistic`` ``"mean"`` or ``"median"`` over the trials)."""
    methods = list(dict.fromkeys(r.method for r in rows))
    levels = list(dict.fromkeys((r.rot_noise_deg, r.trans_noise_mm) for r in rows))
    cell = {(r.method, r.rot_noise_deg, r.trans_noise_mm): r for r in rows}
    out = ["| noise (deg / mm) | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
    for rot, trans in levels:
        picked = [cell[m, rot, trans] for m in methods]
        pairs = ([(c.rot_error_deg, c.trans_error_mm) for c in picked] if statistic == "mean"
                 else [(c.rot_median_deg, c.trans_median_mm) for c in picked])
        vals = [f"{r:.3f} / {t:.2f}" for r, t in pairs]
        out.append(f"| {rot:g} / {trans:g} | " + " | ".join(vals) + " |")
    return "\n".join(out)
