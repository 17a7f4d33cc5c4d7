"""Tsai's radial-alignment-constraint (RAC) camera calibration (dissertation Appendix A).

Camera model (Tsai 1987, as in Reg Willson's implementation, release 3.0b3)::

    Pc = R Pw + T,              R = Rz(Rz) Ry(Ry) Rx(Rx)
    Xu = f xc / zc,  Yu = f yc / zc                           (undistorted sensor plane, mm)
    Xu = Xd (1 + kappa1 rd^2),  rd^2 = Xd^2 + Yd^2              (radial distortion)
    Xf = sx Xd / dpx + Cx,  Yf = Yd / dpy + Cy                  (frame buffer, pixels)

with the sensor constants Ncx, Nfx, dx, dy (:class:`Sensor`; dpx = dx Ncx / Nfx, dpy = dy).
The camera frame is OpenCV's (x along Xf, y along Yf down the image, z forward), so
``K = [[f sx / dpx, 0, Cx], [0, f / dpy, Cy], [0, 0, 1]]``.

Calibration, :func:`calibrate`, follows Willson's programs (``ccal_fo``, ``nccal_fo``):

1. RAC, stage 1 - from the image centre, the radial alignment constraint is linear in five
   (coplanar, zw = 0) or seven (non-coplanar) intermediate unknowns; solved by least squares,
   they give R, Tx, Ty (and sx for non-coplanar data). ``Ty^2`` uses Tsai's
   ``Sr = U1^2 + U2^2 + U4^2 + U5^2`` (the appendix lists ``nu3^2`` in Sr too; that is a typo,
   ``nu3 = Tx / Ty`` is not part of the rotation).
2. Stage 2 - f and Tz by linear least squares with kappa1 = 0 (taking the other rotation
   solution when f comes out negative), then f, Tz, kappa1 by Levenberg-Marquardt.
3. Full optimisation - Willson's sequence of MINPACK ``lmdif`` runs with his tolerances
   (coplanar: f, Tz, kappa1, Cx, Cy re-running stage 1 inside, then everything but the centre,
   then everything; non-coplanar: everything but the centre, then everything incl. sx), whose
   error is the distance on the undistorted sensor plane between the projected world point
   and the undistorted image point. His runs stop at a relative cost change of 1e-5, before
   the minimum; by default a final ``scipy.optimize.least_squares`` run converges (objective
   ``"sensor"``, his error, or ``"image"``, pixel reprojection error).

:func:`calibrate_opencv` runs OpenCV's ``calibrateCamera`` (Zhang's method) for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from . import CalibrationError

COPLANAR_TOL = 1e-6
"""Smallest singular value of the centred world points below this share of the largest: coplanar."""

OBJECTIVES = ("sensor", "image")


@dataclass(frozen=True)
class Sensor:
    """Fixed camera constants (Willson's ``camera_parameters`` that are not estimated).

    Ncx : sensor elements in the camera's x direction.   Nfx : pixels per line sampled.
    dx, dy : centre-to-centre element spacing, mm.   dpx = dx Ncx / Nfx, dpy = dy.
    """

    Ncx: float
    Nfx: float
    dx: float
    dy: float

    @property
    def dpx(self) -> float:
        return self.dx * self.Ncx / self.Nfx

    @property
    def dpy(self) -> float:
        return self.dy


WILLSON_SENSOR = Sensor(Ncx=576.0, Nfx=576.0, dx=0.023, dy=0.023)
"""Constants of Willson's synthetic test camera (calib_tsai README)."""


def rpy_to_matrix(rx: float, ry: float, rz: float) -> np.ndarray:
    """(3, 3) rotation Rz(rz) Ry(ry) Rx(rx) (Willson's convention), angles in radians."""
    sa, ca, sb, cb, sg, cg = np.sin(rx), np.cos(rx), np.sin(ry), np.cos(ry), np.sin(rz), np.cos(rz)
    return np.array([
        [cb * cg, cg * sa * sb - ca * sg, sa * sg + ca * cg * sb],
        [cb * sg, sa * sb * sg + ca * cg, ca * sb * sg - cg * sa],
        [-sb, cb * sa, ca * cb],
    ])


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """(3,) angles (Rx, Ry, Rz) of a rotation R = Rz Ry Rx, with Ry in [-pi/2, pi/2]."""
    R = np.asarray(R, float)
    return np.array([np.arctan2(R[2, 1], R[2, 2]),
                     np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])),
                     np.arctan2(R[1, 0], R[0, 0])])


def distort(Xu: np.ndarray, Yu: np.ndarray, kappa1: float) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted -> distorted sensor coordinates: solve ru = rd (1 + kappa1 rd^2) for rd.

    Xu, Yu : (n,) mm. Newton's method from rd = ru; with kappa1 < 0 the root is the one below
    the fold at rd^2 = -1 / (3 kappa1).
    """
    ru = np.hypot(Xu, Yu)
    rd = ru.copy()
    for _ in range(30):
        step = (rd + kappa1 * rd ** 3 - ru) / (1.0 + 3.0 * kappa1 * rd ** 2)
        rd = rd - step
        if np.all(np.abs(step) <= 1e-15 * np.maximum(ru, 1.0)):
            break
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(ru > 0, rd / ru, 1.0)
    return Xu * scale, Yu * scale


@dataclass(frozen=True, eq=False)
class TsaiCalibration:
    """Result of :func:`calibrate`, in the units of the world points (mm for Willson's data).

    sensor : the fixed constants.   Cx, Cy : image centre, px.   sx : horizontal scale factor.
    f : effective focal length.   kappa1 : radial distortion, 1 / unit^2.
    R : (3, 3) world -> camera rotation.   T : (3,) translation, ``Pc = R Pw + T``.
    world : (n, 3), image : (n, 2) the data.   coplanar : which variant ran.
    image_residuals : (n, 2) observed minus projected pixel coordinates.
    sensor_errors : (n,) Willson's error: distance on the undistorted sensor plane.
    stages : ``"stage1"`` (R, Tx, Ty, sx from the RAC) and ``"stage2"`` (r, T, f, kappa1, Cx, Cy,
        sx after the three-parameter optimisation), for display.
    optimized : names of the parameters of the full optimisation.
    nfev : residual evaluations of the final convergence run (0 with ``converge=False``).
    """

    sensor: Sensor
    Cx: float
    Cy: float
    sx: float
    f: float
    kappa1: float
    R: np.ndarray
    T: np.ndarray
    world: np.ndarray
    image: np.ndarray
    coplanar: bool
    objective: str
    image_residuals: np.ndarray
    sensor_errors: np.ndarray
    optimized: tuple[str, ...]
    stages: dict = field(default_factory=dict)
    nfev: int = 0

    @property
    def rpy(self) -> np.ndarray:
        """(3,) Rx, Ry, Rz in radians (Willson's parameterisation)."""
        return matrix_to_rpy(self.R)

    @property
    def reprojection_errors(self) -> np.ndarray:
        """(n,) pixel distance between observed and projected points."""
        return np.linalg.norm(self.image_residuals, axis=1)

    @property
    def mean_error(self) -> float:
        return float(self.reprojection_errors.mean())

    @property
    def rms_error(self) -> float:
        return float(np.sqrt(np.mean(self.reprojection_errors ** 2)))

    @property
    def max_error(self) -> float:
        return float(self.reprojection_errors.max())

    @property
    def object_errors(self) -> np.ndarray:
        """(n,) object-space error (Willson's ``object_space_error_stats``): distance of every
        world point from the line of sight through its undistorted observed image point, in
        world units."""
        Xd, Yd = _sensor_xy(self.sensor, self.image, self.Cx, self.Cy, self.sx)
        k = 1.0 + self.kappa1 * (Xd ** 2 + Yd ** 2)
        ray = np.column_stack([Xd * k, Yd * k, np.full(len(Xd), self.f)])
        pc = self.world @ self.R.T + self.T
        along = np.einsum("ij,ij->i", pc, ray) / np.einsum("ij,ij->i", ray, ray)
        return np.linalg.norm(pc - along[:, None] * ray, axis=1)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) pinhole intrinsics in pixels."""
        return np.array([[self.f * self.sx / self.sensor.dpx, 0.0, self.Cx],
                         [0.0, self.f / self.sensor.dpy, self.Cy], [0.0, 0.0, 1.0]])

    @property
    def kappa1_normalized(self) -> float:
        """kappa1 for normalised coordinates x_d = (Xf - Cx) / fx, y_d = (Yf - Cy) / fy:
        x_u = x_d (1 + kappa1_normalized (x_d^2 + y_d^2))."""
        return self.kappa1 * self.f ** 2

    @property
    def T_camera_world(self) -> np.ndarray:
        """(4, 4) pose of the world (calibration target) frame in the camera frame."""
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = self.R, self.T
        return M

    def project(self, world: np.ndarray) -> np.ndarray:
        """world : (k, 3) -> (k, 2) frame-buffer pixel coordinates (Xf, Yf)."""
        return _project(self.sensor, self.Cx, self.Cy, self.sx, self.f, self.kappa1, self.R, self.T,
                        np.atleast_2d(np.asarray(world, float)))


# -- model -----------------------------------------------------------------------------------
def _project(sensor, Cx, Cy, sx, f, kappa1, R, T, world):
    pc = world @ R.T + T
    Xd, Yd = distort(f * pc[:, 0] / pc[:, 2], f * pc[:, 1] / pc[:, 2], kappa1)
    return np.column_stack([sx * Xd / sensor.dpx + Cx, Yd / sensor.dpy + Cy])


def _sensor_residuals(sensor, Cx, Cy, sx, f, kappa1, R, T, world, image):
    """(n, 2) Willson's error: projected minus undistorted-from-image sensor coordinates."""
    pc = world @ R.T + T
    Xd = sensor.dpx * (image[:, 0] - Cx) / sx
    Yd = sensor.dpy * (image[:, 1] - Cy)
    k = 1.0 + kappa1 * (Xd ** 2 + Yd ** 2)
    return np.column_stack([f * pc[:, 0] / pc[:, 2] - Xd * k, f * pc[:, 1] / pc[:, 2] - Yd * k])


# -- input checks ------------------------------------------------------------------------------
def check_data(world, image) -> tuple[np.ndarray, np.ndarray]:
    """Validate calibration data: world (n, 3) and image (n, 2) float, same n, finite."""
    w, i = np.asarray(world, float), np.asarray(image, float)
    if w.ndim != 2 or w.shape[1] != 3:
        raise CalibrationError(f"world points have shape {w.shape}, expected (n, 3)")
    if i.ndim != 2 or i.shape[1] != 2:
        raise CalibrationError(f"image points have shape {i.shape}, expected (n, 2)")
    if len(w) != len(i):
        raise CalibrationError(f"mismatched data: {len(w)} world points against {len(i)} image points")
    if not (np.isfinite(w).all() and np.isfinite(i).all()):
        raise CalibrationError("calibration data contain NaN or infinity")
    return w, i


def is_coplanar(world: np.ndarray) -> bool:
    """True when the (n, 3) points lie on one plane (to :data:`COPLANAR_TOL`)."""
    s = np.linalg.svd(world - world.mean(axis=0), compute_uv=False)
    return bool(s[2] <= COPLANAR_TOL * s[0])


# -- Willson's stages ---------------------------------------------------------------------------
WILLSON_LMDIF = {"ftol": 1e-5, "xtol": 1e-7, "gtol": 0.0, "epsfcn": 1e-16, "factor": 100.0}
"""MINPACK lmdif settings of Willson's cal_main.h (mode 1: internal scaling)."""

_FLIP = np.array([[1, 1, -1], [1, 1, -1], [-1, -1, 1]])
"""The other solution for the rotation: r3, r6, r7, r8 change sign."""


def _willson_rpy(r: np.ndarray) -> np.ndarray:
    """Rx, Ry, Rz of a possibly non-orthonormal r (Willson's solve_RPY_transform, after Paul)."""
    rz = np.arctan2(r[1, 0], r[0, 0])
    sg, cg = np.sin(rz), np.cos(rz)
    ry = np.arctan2(-r[2, 0], r[0, 0] * cg + r[1, 0] * sg)
    rx = np.arctan2(r[0, 2] * sg - r[1, 2] * cg, r[1, 1] * cg - r[0, 1] * sg)
    return np.array([rx, ry, rz])


def _sensor_xy(sensor, image, Cx, Cy, sx):
    return sensor.dpx * (image[:, 0] - Cx) / sx, sensor.dpy * (image[:, 1] - Cy)


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares through the normal equations, as Willson's solve_system does."""
    return np.linalg.solve(A.T @ A, A.T @ b)


def _lmdif(fun, x0) -> np.ndarray:
    """Willson's MINPACK lmdif call (scipy's leastsq wraps the same routine)."""
    from scipy.optimize import leastsq

    x0 = np.asarray(x0, float)
    return leastsq(fun, x0, maxfev=1000 * len(x0), **WILLSON_LMDIF)[0]


def _hypot_error(r, T, f, world, Xu, Yu):
    """(n,) distance between projected and image-derived undistorted sensor points."""
    pc = world @ r.T + T
    return np.hypot(f * pc[:, 0] / pc[:, 2] - Xu, f * pc[:, 1] / pc[:, 2] - Yu)


def _approximate_f_Tz(r, Ty, world, Yd):
    """Linear f, Tz with kappa1 = 0 from the Y equation."""
    y = world @ r[1] + Ty
    w = world @ r[2]
    return _solve(np.column_stack([y, -Yd]), w * Yd)


def _rac_coplanar(world, Xd, Yd):
    """Stage 1 on zw = 0 points: (3, 3) r (rows 1-2 exact, as Willson leaves it), Tx, Ty."""
    xw, yw = world[:, 0], world[:, 1]
    U = _solve(np.column_stack([Yd * xw, Yd * yw, Yd, -Xd * xw, -Xd * yw]), Xd)
    U1, U2, U3, U4, U5 = U
    tiny = 1e-38
    if abs(U1) < tiny and abs(U2) < tiny:
        Ty2 = 1.0 / (U4 ** 2 + U5 ** 2)
    elif abs(U4) < tiny and abs(U5) < tiny:
        Ty2 = 1.0 / (U1 ** 2 + U2 ** 2)
    elif abs(U1) < tiny and abs(U4) < tiny:
        Ty2 = 1.0 / (U2 ** 2 + U5 ** 2)
    elif abs(U2) < tiny and abs(U5) < tiny:
        Ty2 = 1.0 / (U1 ** 2 + U4 ** 2)
    else:
        Sr = U1 ** 2 + U2 ** 2 + U4 ** 2 + U5 ** 2
        det2 = (U1 * U5 - U4 * U2) ** 2
        Ty2 = (Sr - np.sqrt(max(Sr ** 2 - 4.0 * det2, 0.0))) / (2.0 * det2)
    if not np.isfinite(Ty2) or Ty2 <= 0:
        raise CalibrationError("degenerate calibration data: the radial alignment system has no solution")
    Ty = np.sqrt(Ty2)
    far = np.argmax(Xd ** 2 + Yd ** 2)
    x = U1 * Ty * xw[far] + U2 * Ty * yw[far] + U3 * Ty
    y = U4 * Ty * xw[far] + U5 * Ty * yw[far] + Ty
    if np.signbit(x) != np.signbit(Xd[far]) or np.signbit(y) != np.signbit(Yd[far]):
        Ty = -Ty
    r1, r2, r4, r5 = U1 * Ty, U2 * Ty, U4 * Ty, U5 * Ty
    r3 = np.sqrt(max(1.0 - r1 ** 2 - r2 ** 2, 0.0))
    r6 = np.sqrt(max(1.0 - r4 ** 2 - r5 ** 2, 0.0))
    if not np.signbit(r1 * r4 + r2 * r5):
        r6 = -r6
    row1, row2 = np.array([r1, r2, r3]), np.array([r4, r5, r6])
    return np.vstack([row1, row2, np.cross(row1, row2)]), U3 * Ty, Ty


def _orient(r, Ty, world, Yd):
    """Approximate f, Tz; take the other rotation solution when f < 0."""
    f, Tz = _approximate_f_Tz(r, Ty, world, Yd)
    if f < 0:
        r = r * _FLIP
        f, Tz = _approximate_f_Tz(r, Ty, world, Yd)
        if f < 0:
            raise CalibrationError("no camera in front of the target: possible handedness problem with the data")
    return r, f, Tz


def _three_parm_coplanar(sensor, world, image, Cx, Cy, sx):
    Xd, Yd = _sensor_xy(sensor, image, Cx, Cy, sx)
    r, Tx, Ty = _rac_coplanar(world, Xd, Yd)
    stage1 = {"R": r, "Tx": Tx, "Ty": Ty, "sx": sx}
    r, f, Tz = _orient(r, Ty, world, Yd)
    r2 = Xd ** 2 + Yd ** 2
    f, Tz, kappa1 = _lmdif(lambda p: _hypot_error(r, np.array([Tx, Ty, p[1]]), p[0], world,
                                                  Xd * (1 + p[2] * r2), Yd * (1 + p[2] * r2)), [f, Tz, 0.0])
    return stage1, dict(r=r, Tx=Tx, Ty=Ty, Tz=Tz, f=f, kappa1=kappa1, Cx=Cx, Cy=Cy, sx=sx)


def _five_parm_coplanar(sensor, world, image, s, early: bool):
    """Willson's f, Tz, kappa1, Cx, Cy optimisation that re-runs stage 1 inside the error function;
    ``early`` removes the lens distortion before stage 1. Keeps the stage-1 state of the last call."""
    last = {}

    def error(p):
        f, Tz, kappa1, Cx, Cy = p
        Xd, Yd = _sensor_xy(sensor, image, Cx, Cy, s["sx"])
        k = 1 + kappa1 * (Xd ** 2 + Yd ** 2)
        if early:
            Xd, Yd, k = Xd * k, Yd * k, 1.0
        r, Tx, Ty = _rac_coplanar(world, Xd, Yd)
        r, _, _ = _orient(r, Ty, world, Yd)
        last.update(r=r, Tx=Tx, Ty=Ty)
        return _hypot_error(r, np.array([Tx, Ty, Tz]), f, world, Xd * k, Yd * k)

    f, Tz, kappa1, Cx, Cy = _lmdif(error, [s["f"], s["Tz"], s["kappa1"], s["Cx"], s["Cy"]])
    return dict(s, f=f, Tz=Tz, kappa1=kappa1, Cx=Cx, Cy=Cy, **last)


def _three_parm_noncoplanar(sensor, world, image, Cx, Cy, sx):
    Xd, Yd = _sensor_xy(sensor, image, Cx, Cy, sx)
    xw, yw, zw = world.T
    A = np.column_stack([Yd * xw, Yd * yw, Yd * zw, Yd, -Xd * xw, -Xd * yw, -Xd * zw])
    U = _solve(A, Xd)
    Ty = 1.0 / np.sqrt(U[4] ** 2 + U[5] ** 2 + U[6] ** 2)
    far = np.argmax(Xd ** 2 + Yd ** 2)
    x = (U[:3] @ world[far] + U[3]) * Ty
    y = (U[4:] @ world[far] + 1.0) * Ty
    if np.signbit(x) != np.signbit(Xd[far]) or np.signbit(y) != np.signbit(Yd[far]):
        Ty = -Ty
    Tx = U[3] * Ty  # Willson keeps Tx = U4 Ty here (sx ~ 1); the optimisations correct it
    sx = np.sqrt(U[0] ** 2 + U[1] ** 2 + U[2] ** 2) * abs(Ty)
    Xd, Yd = _sensor_xy(sensor, image, Cx, Cy, sx)
    row1, row2 = U[:3] * Ty / sx, U[4:] * Ty
    r = np.vstack([row1, row2, np.cross(row1, row2)])
    r = rpy_to_matrix(*_willson_rpy(r))
    stage1 = {"R": r, "Tx": Tx, "Ty": Ty, "sx": sx}
    r, f, Tz = _orient(r, Ty, world, Yd)
    r2 = Xd ** 2 + Yd ** 2
    f, Tz, kappa1 = _lmdif(lambda p: _hypot_error(r, np.array([Tx, Ty, p[1]]), p[0], world,
                                                  Xd * (1 + p[2] * r2), Yd * (1 + p[2] * r2)), [f, Tz, 0.0])
    return stage1, dict(r=r, Tx=Tx, Ty=Ty, Tz=Tz, f=f, kappa1=kappa1, Cx=Cx, Cy=Cy, sx=sx)


# -- full parameter vector -----------------------------------------------------------------------
_ORDER = ("Rx", "Ry", "Rz", "Tx", "Ty", "Tz", "kappa1", "f", "sx", "Cx", "Cy")
"""Willson's parameter order in the nic / full optimisations."""


def _pack(s, names):
    v = dict(s, **dict(zip(("Rx", "Ry", "Rz"), _willson_rpy(s["r"]))))
    return np.array([v[n] for n in names], float)


def _unpack(p, names, s):
    v = dict(s, **dict(zip(names, p)))
    if "Rx" in names:
        v["r"] = rpy_to_matrix(v["Rx"], v["Ry"], v["Rz"])
    return v


def _camera_error(sensor, world, image, v, objective):
    T = np.array([v["Tx"], v["Ty"], v["Tz"]])
    if objective == "hypot":
        Xd, Yd = _sensor_xy(sensor, image, v["Cx"], v["Cy"], v["sx"])
        k = 1 + v["kappa1"] * (Xd ** 2 + Yd ** 2)
        return _hypot_error(v["r"], T, v["f"], world, Xd * k, Yd * k)
    if objective == "sensor":
        args = (sensor, v["Cx"], v["Cy"], v["sx"], v["f"], v["kappa1"], v["r"], T, world, image)
        return _sensor_residuals(*args).ravel()
    return (_project(sensor, v["Cx"], v["Cy"], v["sx"], v["f"], v["kappa1"], v["r"], T, world) - image).ravel()


# -- calibration -------------------------------------------------------------------------------
def calibrate(world, image, sensor: Sensor, centre, coplanar: bool | None = None,
              optimize_centre: bool = True, optimize_sx: bool | None = None,
              objective: str = "sensor", converge: bool = True, sx: float = 1.0) -> TsaiCalibration:
    """Tsai RAC calibration with full nonlinear refinement.

    world : (n, 3) float target points (any length unit; zw = 0 for the coplanar method).
    image : (n, 2) float frame-buffer coordinates (Xf, Yf), pixels.
    sensor : fixed camera constants.   centre : (Cx, Cy) initial image centre, px.
    coplanar : None picks the method from the data; True / False forces it.
    optimize_centre : refine Cx, Cy (Willson's ``*cal_fo`` programs do).
    optimize_sx : refine sx; default False for coplanar data (Willson keeps sx fixed there),
        True otherwise.
    objective : ``"sensor"`` (Willson's undistorted sensor-plane error) or ``"image"`` (pixels),
        used by the final convergence step.
    converge : after Willson's sequence of MINPACK runs (which stop at a relative cost change of
        1e-5, see :data:`WILLSON_LMDIF`), continue with tight tolerances to the least-squares
        minimum. ``False`` reproduces Willson's published numbers.
    sx : initial horizontal scale factor.

    Raises :class:`CalibrationError` for mismatched sizes, too few points, coplanar data given
    to the non-coplanar method, coplanar data off the zw = 0 plane, collinear points.
    """
    world, image = check_data(world, image)
    if objective not in OBJECTIVES:
        raise CalibrationError(f"unknown objective {objective!r}; choose from {', '.join(OBJECTIVES)}")
    planar = is_coplanar(world) if len(world) >= 3 else True
    if coplanar is None:
        coplanar = planar
    need = 5 if coplanar else 7
    if len(world) < need:
        kind = "coplanar" if coplanar else "non-coplanar"
        raise CalibrationError(f"too few points: {len(world)}, the {kind} method needs at least {need}")
    if not coplanar and planar:
        raise CalibrationError("the world points are coplanar: use the coplanar method "
                               "(the non-coplanar system is singular for points on one plane)")
    if coplanar:
        if np.abs(world[:, 2]).max() > 1e-9 * max(np.abs(world).max(), 1.0):
            raise CalibrationError("the coplanar method needs every world point on the plane zw = 0")
        s = np.linalg.svd(world[:, :2] - world[:, :2].mean(axis=0), compute_uv=False)
        if s[1] <= 1e-9 * s[0]:
            raise CalibrationError("the world points are collinear: no calibration is possible")
    if optimize_sx is None:
        optimize_sx = not coplanar
    Cx, Cy = (float(c) for c in centre)

    if coplanar:
        stage1, s = _three_parm_coplanar(sensor, world, image, Cx, Cy, sx)
        stages = {"stage1": stage1, "stage2": dict(s)}
        if optimize_centre:
            s = _five_parm_coplanar(sensor, world, image, s, early=False)
            s = _five_parm_coplanar(sensor, world, image, s, early=True)
    else:
        stage1, s = _three_parm_noncoplanar(sensor, world, image, Cx, Cy, sx)
        stages = {"stage1": stage1, "stage2": dict(s)}
    nic = [n for n in _ORDER if n not in ("Cx", "Cy") and (n != "sx" or optimize_sx)]
    full = nic + (["Cx", "Cy"] if optimize_centre else [])
    for names in (nic, full) if optimize_centre else (nic,):
        p = _lmdif(lambda q: _camera_error(sensor, world, image, _unpack(q, names, s), "hypot"), _pack(s, names))
        s = _unpack(p, names, s)
    nfev = 0
    if converge:
        sol = least_squares(lambda q: _camera_error(sensor, world, image, _unpack(q, full, s), objective),
                            _pack(s, full), method="lm", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                            max_nfev=1000 * len(full))
        s = _unpack(sol.x, full, s)
        nfev = int(sol.nfev)
    R, T = s["r"], np.array([s["Tx"], s["Ty"], s["Tz"]])
    if s["f"] <= 0 or T[2] <= 0:
        raise CalibrationError("calibration did not converge to a camera in front of the target")
    args = (sensor, s["Cx"], s["Cy"], s["sx"], s["f"], s["kappa1"], R, T, world)
    return TsaiCalibration(sensor=sensor, Cx=float(s["Cx"]), Cy=float(s["Cy"]), sx=float(s["sx"]),
                           f=float(s["f"]), kappa1=float(s["kappa1"]), R=R, T=T, world=world, image=image,
                           coplanar=bool(coplanar), objective=objective if converge else "willson",
                           image_residuals=image - _project(*args),
                           sensor_errors=np.linalg.norm(_sensor_residuals(*args, image), axis=1),
                           optimized=tuple(full), stages=stages, nfev=nfev)


# -- OpenCV comparison -------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class OpenCVCalibration:
    """Result of :func:`calibrate_opencv`.

    K : (3, 3).   dist : (5,) OpenCV distortion (k1, k2, p1, p2, k3).
    T_camera_world : (v, 4, 4) target pose in the camera per view.
    residuals : list of (n_i, 2) observed minus projected pixels per view.
    rms : OpenCV's overall RMS reprojection error, px.
    """

    K: np.ndarray
    dist: np.ndarray
    T_camera_world: np.ndarray
    residuals: list
    rms: float

    @property
    def view_rms(self) -> np.ndarray:
        """(v,) RMS point distance per view, px."""
        return np.array([np.sqrt(np.mean(np.sum(r ** 2, axis=1))) for r in self.residuals])


def calibrate_opencv(object_points, image_points, image_size, k3: bool = False,
                     tangential: bool = False) -> OpenCVCalibration:
    """OpenCV ``calibrateCamera`` on several views of a planar target.

    object_points : list of (n_i, 3) float, target points (z = 0).
    image_points : list of (n_i, 2) float pixels.   image_size : (width, height).
    k3, tangential : also estimate k3 / p1, p2 (off by default: Zhang's model has k1, k2 only).
    """
    import cv2

    if len(object_points) != len(image_points) or not object_points:
        raise CalibrationError(f"mismatched views: {len(object_points)} target sets against "
                               f"{len(image_points)} image sets")
    obj, img = [], []
    for w, i in zip(object_points, image_points):
        w, i = check_data(w, i)
        if len(w) < 4:
            raise CalibrationError(f"too few points in a view: {len(w)}, need at least 4")
        obj.append(w.astype(np.float32))
        img.append(i.astype(np.float32).reshape(-1, 1, 2))
    flags = (0 if k3 else cv2.CALIB_FIX_K3) | (0 if tangential else cv2.CALIB_ZERO_TANGENT_DIST)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, tuple(int(s) for s in image_size), None, None,
                                                     flags=flags)
    poses, residuals = [], []
    for w, i, rv, tv in zip(obj, img, rvecs, tvecs):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cv2.Rodrigues(rv)[0], tv.ravel()
        poses.append(T)
        proj = cv2.projectPoints(w, rv, tv, K, dist)[0].reshape(-1, 2)
        residuals.append(i.reshape(-1, 2).astype(float) - proj)
    return OpenCVCalibration(K=K, dist=dist.ravel(), T_camera_world=np.array(poses), residuals=residuals,
                             rms=float(rms))
