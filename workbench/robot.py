"""The PUMA 560: forward kinematics, closed-form inverse kinematics, manipulability (seed 3.2.4-3.2.6).

Model
-----
Standard (distal) Denavit-Hartenberg, ``T_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, with the
numbers of Corke's Robotics Toolbox model (``../shared/realdata/robot_puma560``):
``a2 = 0.4318, a3 = 0.0203, d3 = 0.15005, d4 = 0.4318`` m, twists ``(90, 0, -90, 90, -90, 0)`` deg.
The two toolboxes differ only in ``d1``: 0 in MATLAB (frame 0 on the shoulder axis), 26.45 in =
0.67183 m in Python ("from mounting surface to shoulder axis"). We use the Python value, so the
**base** frame is the mounting surface and :meth:`Robot.fk` equals Python RTB's ``fkine``; the
MATLAB model is ``puma560(d1=0)``. The **hand** frame is DH frame 6, which with ``d6 = 0`` sits at
the wrist centre; the real flange and the camera bracket belong in the cell's ``T_hand_camera``.

The chain is built in pinocchio (one revolute-z joint per DH row, the fixed
``Tz(d) Tx(a) Rx(alpha)`` of row ``i`` as the placement of joint ``i + 1``, and the last one as
the ``hand`` frame); :meth:`Robot.fk`, :meth:`Robot.jacobian` and :meth:`Robot.manipulability` use
it. :meth:`Robot.fk_batch` is the same product vectorised in numpy, for checking thousands of IK
solutions at once (the tests hold it equal to pinocchio).

Inverse kinematics
------------------
Closed form, all eight branches, vectorised over poses (:meth:`Robot.ik`). Branch ``b`` has
``arm = b & 1`` (0 right, 1 left), ``elbow = (b >> 1) & 1`` (0 up, 1 down),
``wrist = (b >> 2) & 1`` (0 no flip, 1 flip), labelled as Corke's ``ikine_a`` configuration
strings (``run``, ``lun``, ``rdn`` ... ``ldf``); the labels agree with his (tested).

1. Wrist centre ``p = t - d6 z_hand``, relative to the shoulder (``p_z -= d1``). With
   ``u = a2 c2 + a3 c23 - d4 s23`` (reach in the arm plane), ``(p_x, p_y) = Rz(q1) (u, -d3)``,
   so ``u = +-sqrt(p_x^2 + p_y^2 - d3^2)`` (right: +, left: -) and
   ``q1 = atan2(p_y, p_x) + atan2(d3, u)``.
2. ``v = p_z``: ``a3 c3 - d4 s3 = (u^2 + v^2 - a2^2 - a3^2 - d4^2) / (2 a2) = L cos(q3 + phi)``,
   ``L = sqrt(a3^2 + d4^2)``, ``phi = atan2(d4, a3)``; the two roots ``q3 = -phi -+ gamma`` are
   the elbow branches (up is the minus root for the right arm, the plus root for the left,
   whose arm plane is mirrored), and
   ``q2 = atan2(v, u) - atan2(a3 s3 + d4 c3, a2 + a3 c3 - d4 s3)``.
3. ``R_3^6 = R_0^3(q1..q3)^T R = Rz(q4) Ry(-q5) Rz(q6)`` (its third column is
   ``(-c4 s5, -s4 s5, c5)``, 0-based indices): ``q4 = atan2(R12, R02)`` (no flip, ``q5 <= 0``),
   ``q5 = atan2(-(c4 R02 + s4 R12), R22)``, and ``q6`` from what remains,
   ``Rz(q6) = (Rz(q4) Ry(-q5))^T R_3^6``, so the product is exact whatever rounding went into
   ``q4``. The flip is ``(q4 + pi, -q5, q6 + pi)``, the same rotation.

Poses whose wrist centre is out of reach are not solved at all.

**Wrist singularity.** When ``|sin q5|`` falls below ``singular_tol`` (default 1e-9: the axis
of joint 6 is then that of joint 4 to within 1e-9 rad), only ``q4 + q6`` is determined. We
then set ``q4`` to the reference (``q_ref[3]``, the current joint angle when the caller has one,
else 0), ``q5 = 0`` and put the whole rotation about the aligned axes into ``q6``. The flip
branch would only repeat this solution (``q4 + pi, q6 - pi``) and is reported as not solved;
``IKSolutions.singular`` marks such branches. Their manipulability is 0, so the reach stage drops
them (its ``min_manipulability``).

Every branch is checked by :meth:`fk_batch`: position within ``1e-9`` m and every rotation-matrix
entry within ``1e-9`` of the target, else it counts as not solved. Joint limits: each angle is
moved by a multiple of 2 pi into the limits when it can be; for joint 6 (range 532 deg) the
representative nearest ``q_ref[5]`` is taken.

Arms
----
The numbers live in an :class:`~workbench.model.Arm` artifact (data only), which the robot stage
(:mod:`workbench.stages.robot_puma`) takes from a registered preset; :func:`kinematics` builds
this module's :class:`Robot` from it and :func:`robot_of` from a cell (the cell's limits and
speeds). :func:`puma560_arm` is the PUMA 560 preset, :func:`puma560` its solver.

Speeds
------
Joint speed limits are **assumptions**: no source at hand gives the PUMA 560's joint speeds.
:data:`PUMA560_QD_MAX` is an assumed motor speed of 150 rad/s (about 1430 rpm) divided by the
gear ratios ``G`` in the realdata file (Corke's model), giving 1.4-2.8 rad/s. A cell file can set
its own (``joints.speed_deg_s``). :meth:`Robot.move_time` uses them for joint-interpolated moves.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .errors import InputError
from .model import PUMA_TWIST, Arm

INCH = 0.0254
PUMA560_D1 = 26.45 * INCH
"""Mounting surface to shoulder axis, metres (Python RTB; the realdata README rounds it to 0.672)."""

PUMA560_DH = {
    "d": (PUMA560_D1, 0.0, 0.15005, 0.4318, 0.0, 0.0),
    "a": (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
    "alpha": (math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0),
}
"""Standard DH rows of Corke's PUMA 560, metres and radians."""

PUMA560_QLIM_DEG = ((-160.0, 160.0), (-45.0, 225.0), (-225.0, 45.0),
                    (-110.0, 170.0), (-100.0, 100.0), (-266.0, 266.0))
"""Joint limits, degrees (Wang & Chen 1991, as in Corke's model)."""

PUMA560_GEAR = (-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686)
"""Gear ratios G of Corke's model (realdata JSON ``dynamics_per_link``)."""

PUMA560_HOME_DEG = (0.0, 45.0, -135.0, 0.0, -90.0, 0.0)
"""Default home: upper arm raised 45 deg, forearm level over the table, camera looking down."""

ASSUMED_MOTOR_SPEED = 150.0
"""rad/s at the motor; an assumption, see the module docstring."""

PUMA560_QD_MAX = tuple(ASSUMED_MOTOR_SPEED / abs(g) for g in PUMA560_GEAR)
"""Assumed joint speed limits, rad/s: (2.40, 1.39, 2.79, 1.97, 2.09, 1.96)."""

BRANCHES = tuple("rl"[b & 1] + "ud"[(b >> 1) & 1] + "nf"[(b >> 2) & 1] for b in range(8))
"""Branch labels by index: arm (r/l), elbow (u/d), wrist (n/f), as Corke's configuration strings."""

POSITION_TOL = 1e-9
ROTATION_TOL = 1e-9


def dh_matrix(q: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """(..., 4, 4) ``Rz(q) Tz(d) Tx(a) Rx(alpha)`` for angles ``q`` of any shape."""
    q = np.asarray(q, dtype=np.float64)
    c, s = np.cos(q), np.sin(q)
    ca, sa = math.cos(alpha), math.sin(alpha)
    T = np.zeros(q.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = c, -s * ca, s * sa, a * c
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = s, c * ca, -c * sa, a * s
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
    T[..., 3, 3] = 1.0
    return T


def _rz(q: np.ndarray) -> np.ndarray:
    return dh_matrix(q, 0.0, 0.0, 0.0)[..., :3, :3]


def _ry(q: np.ndarray) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    R = np.zeros(np.shape(q) + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def check_poses(T, name: str = "T_base_hand") -> np.ndarray:
    """``T`` as a (n, 4, 4) float64 array of rigid transforms; ValueError naming ``name`` if not.

    A single (4, 4) pose becomes n = 1.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape == (4, 4):
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"{name} must be a (4, 4) or (n, 4, 4) array, got shape {T.shape}")
    if not np.isfinite(T).all():
        raise ValueError(f"{name} holds NaN or infinity")
    R = T[:, :3, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2)) if len(T) else np.zeros(0)
    bad = np.flatnonzero((err > 1e-6) | (np.linalg.det(R) < 0) |
                         (np.abs(T[:, 3] - (0, 0, 0, 1)).max(axis=1) > 0))
    if len(bad):
        raise ValueError(f"{name}[{bad[0]}] is not a rigid transform (rotation not orthonormal "
                         f"with det +1, or last row not 0 0 0 1)")
    return T


def camera_on_approach_axis(T_hand_camera: np.ndarray, tol: float = 1e-12) -> bool:
    """Whether the camera's optical axis is the hand's approach axis (z): then rolling the camera
    half a turn turns the hand half a turn about its own z (:meth:`Robot.half_turned`)."""
    T = np.asarray(T_hand_camera, dtype=np.float64)
    return bool(abs(T[2, 2] - 1.0) <= tol and abs(T[0, 3]) <= tol and abs(T[1, 3]) <= tol)


def snap_poses(T: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses rounded to :data:`IK_MEMO_GRID` (a power of two: the scaling is exact)."""
    return np.round(T / IK_MEMO_GRID) * IK_MEMO_GRID


@dataclass(frozen=True, eq=False)
class IKSolutions:
    """All eight closed-form branches for ``n`` poses.

    q : (n, 8, 6) float64
        Joint angles, radians, branch order of :data:`BRANCHES`; NaN where not solved.
    solved : (n, 8) bool
        The branch exists and its forward kinematics reproduces the pose.
    within : (n, 8) bool
        Solved and inside the joint limits.
    singular : (n, 8) bool
        The branch is wrist singular (``|sin q5| < singular_tol``): ``q5 = 0``, ``q4 = q_ref[3]``.
        Only the branches whose forearm points along the hand's approach axis are; the others
        of the same pose usually are not.
    reason : (n,) str
        ``""`` when some branch is within limits, else ``beyond reach``,
        ``inside shoulder offset`` or ``joint limits``.
    """

    q: np.ndarray
    solved: np.ndarray
    within: np.ndarray
    singular: np.ndarray
    reason: np.ndarray


IK_MEMO_POSES = 100_000
"""Poses whose IK solutions :meth:`Robot.ik_memo` keeps per arm (about 0.5 kB each); a full
store starts over."""
IK_MEMO_GRID = 2.0 ** -40
"""Poses are snapped to this grid (about 1e-12 m and rad) before :meth:`Robot.ik_memo` solves and
keys them, so that one pose computed along two routes (the cell's setup screening and the reach
stage multiply the same transforms in another order) is solved once."""
IK_MEMO_ARMS = 4
_IK_MEMO: OrderedDict = OrderedDict()
_IK_LOCK = threading.Lock()


class _IKStore:
    """Rows of kept IK results and the pose bytes that index them."""

    def __init__(self, capacity: int = IK_MEMO_POSES):
        self.capacity = capacity
        self.used = 0
        self.index: dict[bytes, int] = {}
        self.q = np.empty((capacity, 8, 6))
        self.solved = np.empty((capacity, 8), bool)
        self.within = np.empty((capacity, 8), bool)
        self.singular = np.empty((capacity, 8), bool)
        self.reason = np.empty(capacity, dtype=object)
        self.w = np.empty((capacity, 8))

    def add(self, keys: list[bytes], sol: "IKSolutions", w: np.ndarray) -> np.ndarray:
        """Rows given to ``keys``, after the rows in use (the caller makes room). A pose twice
        in ``keys`` takes two rows; the index keeps the last."""
        n = self.used
        self.used += len(keys)
        rows = np.arange(n, n + len(keys))
        self.q[rows], self.solved[rows], self.within[rows] = sol.q, sol.solved, sol.within
        self.singular[rows], self.reason[rows], self.w[rows] = sol.singular, sol.reason, w
        self.index.update(zip(keys, rows.tolist()))
        return rows

    def take(self, rows: np.ndarray) -> tuple["IKSolutions", np.ndarray]:
        return (IKSolutions(self.q[rows], self.solved[rows], self.within[rows], self.singular[rows],
                            self.reason[rows]), self.w[rows])


class Robot:
    """A PUMA-560-type arm (spherical wrist, shoulder offset) with limits and speeds.

    Parameters
    ----------
    d, a, alpha : (6,) float
        Standard DH rows. Required structure (checked): ``a1 = d2 = a4 = a5 = a6 = d5 = 0``
        and the PUMA's twists, so that the closed form applies.
    qlim : (6, 2) float
        Joint limits, radians, ``min <= max``.
    qd_max : (6,) float
        Joint speed limits, rad/s, > 0.
    """

    def __init__(self, d, a, alpha, qlim, qd_max, name: str = "puma560"):
        self.d = np.asarray(d, dtype=np.float64).reshape(6)
        self.a = np.asarray(a, dtype=np.float64).reshape(6)
        self.alpha = np.asarray(alpha, dtype=np.float64).reshape(6)
        self.qlim = np.asarray(qlim, dtype=np.float64).reshape(6, 2)
        self.qd_max = np.asarray(qd_max, dtype=np.float64).reshape(6)
        self.name = name
        zero = np.array([self.a[0], self.d[1], self.a[3], self.a[4], self.a[5], self.d[4]])
        if np.abs(zero).max() > 0 or np.abs(self.alpha - PUMA_TWIST).max() > 1e-12:
            raise ValueError("the closed-form IK needs the PUMA structure: a1 = d2 = a4 = a5 = a6 = "
                             "d5 = 0 and twists (90, 0, -90, 90, -90, 0) deg")
        if self.a[1] <= 0:
            raise ValueError("a2 must be > 0")
        if not (self.qlim[:, 0] <= self.qlim[:, 1]).all():
            j = int(np.flatnonzero(self.qlim[:, 0] > self.qlim[:, 1])[0])
            raise ValueError(f"joint {j + 1} limit min > max")
        if not (self.qd_max > 0).all():
            raise ValueError("joint speed limits must be > 0")
        self.model = pin.Model()
        self.model.name = name
        parent, placement = 0, pin.SE3.Identity()
        for i in range(6):
            parent = self.model.addJoint(parent, pin.JointModelRZ(), placement, f"j{i + 1}")
            placement = pin.SE3(dh_matrix(0.0, self.d[i], self.a[i], self.alpha[i]))
        self.hand = self.model.addFrame(pin.Frame("hand", parent, placement, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()

    # -- forward kinematics, Jacobian ---------------------------------------
    def fk(self, q) -> np.ndarray:
        """(4, 4) T_base_hand at joint angles ``q`` (6,), by pinocchio."""
        q = np.asarray(q, dtype=np.float64).reshape(6)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.hand].homogeneous.copy()

    def fk_batch(self, q) -> np.ndarray:
        """(..., 4, 4) T_base_hand for joint angles (..., 6): the DH product, vectorised."""
        q = np.asarray(q, dtype=np.float64)
        T = dh_matrix(q[..., 0], self.d[0], self.a[0], self.alpha[0])
        for i in range(1, 6):
            T = T @ dh_matrix(q[..., i], self.d[i], self.a[i], self.alpha[i])
        return T

    def jacobian(self, q) -> np.ndarray:
        """(6, 6) geometric Jacobian of the hand, rows (v, omega) in base axes, by pinocchio."""
        q = np.asarray(q, dtype=np.float64).reshape(6)
        return pin.computeFrameJacobian(self.model, self.data, q, self.hand,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)

    def manipulability(self, q) -> np.ndarray:
        """Yoshikawa's ``w = sqrt(det(J J^T))`` for joint angles (..., 6); NaN rows give NaN.

        For a square J this is ``|det J|``, independent of the reference point and axes.
        """
        q = np.asarray(q, dtype=np.float64)
        flat = q.reshape(-1, 6)
        w = np.full(len(flat), np.nan)
        for i in np.flatnonzero(np.isfinite(flat).all(axis=1)):
            J = self.jacobian(flat[i])
            w[i] = math.sqrt(max(np.linalg.det(J @ J.T), 0.0))
        return w.reshape(q.shape[:-1])

    def manipulability_batch(self, q) -> np.ndarray:
        """``|det J|`` for joint angles (..., 6), vectorised in numpy (NaN rows give NaN).

        The geometric Jacobian from the DH frames, column ``i`` = ``(z_{i-1} x (p_6 - p_{i-1}),
        z_{i-1})``; equal to :meth:`manipulability` to rounding (tested), for screening many
        poses at once (default cells' setups).
        """
        q = np.asarray(q, dtype=np.float64)
        flat = q.reshape(-1, 6)
        T = np.broadcast_to(np.eye(4), (len(flat), 4, 4))
        z, p = [], []
        for i in range(6):
            z.append(T[:, :3, 2])
            p.append(T[:, :3, 3])
            T = T @ dh_matrix(flat[:, i], self.d[i], self.a[i], self.alpha[i])
        J = np.empty((len(flat), 6, 6))
        for i in range(6):
            J[:, :3, i] = np.cross(z[i], T[:, :3, 3] - p[i])
            J[:, 3:, i] = z[i]
        return np.abs(np.linalg.det(J)).reshape(q.shape[:-1])

    # -- limits, time --------------------------------------------------------
    def within_limits(self, q, tol: float = 1e-12) -> np.ndarray:
        """(...,) bool: every joint of (..., 6) inside ``qlim`` (NaN is outside)."""
        q = np.asarray(q, dtype=np.float64)
        return ((q >= self.qlim[:, 0] - tol) & (q <= self.qlim[:, 1] + tol)).all(axis=-1)

    def move_time(self, q_from, q_to, speed: float = 1.0) -> np.ndarray:
        """Seconds for joint-interpolated moves (..., 6) -> (..., 6) at ``speed`` x the limits.

        The slowest joint sets the time (constant speed, accelerations neglected).
        """
        dq = np.abs(np.asarray(q_to, dtype=np.float64) - np.asarray(q_from, dtype=np.float64))
        return (dq / (self.qd_max * speed)).max(axis=-1)

    @property
    def reach(self) -> tuple[float, float]:
        """(min, max) distance of the wrist centre from the shoulder point in the arm plane."""
        L = math.hypot(self.a[2], self.d[3])
        return abs(self.a[1] - L), self.a[1] + L

    # -- inverse kinematics ----------------------------------------------------
    def ik(self, T, q_ref=None, singular_tol: float = 1e-9) -> IKSolutions:
        """Every closed-form branch for poses ``T`` (n, 4, 4) = T_base_hand (or one (4, 4)).

        ``q_ref`` (6,) picks joint 4 at a wrist singularity and joint 6's representative;
        default zeros. See the module docstring for the method. Poses whose wrist centre is
        beyond reach or inside the shoulder offset are not solved at all (no branch, none
        singular).
        """
        T = check_poses(T)
        q_ref = np.zeros(6) if q_ref is None else np.asarray(q_ref, dtype=np.float64).reshape(6)
        n = len(T)
        d1, a2, a3, d3, d4, d6 = self.d[0], self.a[1], self.a[2], self.d[2], self.d[3], self.d[5]
        p = T[:, :3, 3] - d6 * T[:, :3, 2]
        px, py, pz = p[:, 0], p[:, 1], p[:, 2] - d1
        rho2 = px * px + py * py
        inside = rho2 < d3 * d3
        u_abs = np.sqrt(np.maximum(rho2 - d3 * d3, 0.0))
        L = math.hypot(a3, d4)
        cos_arg = (u_abs ** 2 + pz ** 2 - a2 * a2 - a3 * a3 - d4 * d4) / (2 * a2 * L)
        beyond = np.abs(cos_arg) > 1 + 1e-12
        q = np.full((n, 8, 6), np.nan)
        solved = np.zeros((n, 8), bool)
        singular = np.zeros((n, 8), bool)
        live = np.flatnonzero(~inside & ~beyond)
        if len(live):
            q[live], solved[live], singular[live] = self._branches(
                T[live], px[live], py[live], pz[live], u_abs[live], cos_arg[live], q_ref, singular_tol)
        within = solved & self.within_limits(q)
        reason = np.full(n, "", dtype=object)
        reason[~within.any(axis=1)] = "joint limits"
        reason[beyond] = "beyond reach"
        reason[inside] = "inside shoulder offset"
        return IKSolutions(q=q, solved=solved, within=within, singular=singular, reason=reason)

    def _branches(self, T, px, py, pz, u_abs, cos_arg, q_ref, singular_tol):
        """(q (m, 8, 6), solved (m, 8), singular (m, 8)) for m poses whose wrist centre the arm
        reaches: steps 1-3 of the module docstring for the four arm and elbow branches, their
        wrist flips ``(q4 + pi, -q5, q6 + pi)``, every branch checked by FK."""
        m = len(T)
        a2, a3, d3, d4 = self.a[1], self.a[2], self.d[2], self.d[3]
        R = T[:, :3, :3]
        phi = math.atan2(d4, a3)
        gamma = np.arccos(np.clip(cos_arg, -1.0, 1.0))
        q = np.empty((m, 4, 3))
        for arm in (0, 1):
            u = u_abs if arm == 0 else -u_abs
            q1 = np.arctan2(py, px) + np.arctan2(d3, u)
            for elbow in (0, 1):
                up_sign = -1.0 if arm == 0 else 1.0  # elbow up on the right arm is the minus root
                q3 = -phi + (up_sign if elbow == 0 else -up_sign) * gamma
                c3, s3 = np.cos(q3), np.sin(q3)
                q2 = np.arctan2(pz, u) - np.arctan2(a3 * s3 + d4 * c3, a2 + a3 * c3 - d4 * s3)
                b = arm | elbow << 1
                q[:, b, 0], q[:, b, 1], q[:, b, 2] = q1, q2, q3

        # the rotation of T_0^3 = A1 A2 A3 (R_3^6 at q4 = q5 = q6 = 0 is I for these twists)
        R03 = (dh_matrix(q[..., 0], self.d[0], self.a[0], self.alpha[0])
               @ dh_matrix(q[..., 1], self.d[1], self.a[1], self.alpha[1])
               @ dh_matrix(q[..., 2], self.d[2], self.a[2], self.alpha[2]))[..., :3, :3]
        M = np.swapaxes(R03, -1, -2) @ R[:, None]  # R_3^6 = R03^T R, shape (m, 4, 3, 3)
        s5_abs = np.hypot(M[..., 0, 2], M[..., 1, 2])
        singular = s5_abs < singular_tol
        q4 = np.where(singular, q_ref[3], np.arctan2(M[..., 1, 2], M[..., 0, 2]))
        c4, s4 = np.cos(q4), np.sin(q4)
        q5 = np.where(singular, 0.0, np.arctan2(-(c4 * M[..., 0, 2] + s4 * M[..., 1, 2]), M[..., 2, 2]))
        N = np.swapaxes(_rz(q4) @ _ry(-q5), -1, -2) @ M
        q6 = np.arctan2(N[..., 1, 0], N[..., 0, 0])
        full = np.empty((m, 8, 6))
        full[:, :4, :3] = full[:, 4:, :3] = q
        full[:, :4, 3], full[:, :4, 4], full[:, :4, 5] = q4, q5, q6
        full[:, 4:, 3], full[:, 4:, 4], full[:, 4:, 5] = q4 + np.pi, -q5, q6 + np.pi
        singular = np.concatenate([singular, singular], axis=1)

        q = self._into_limits(full, q_ref)
        T_fk = self.fk_batch(q)
        pos_err = np.linalg.norm(T_fk[..., :3, 3] - T[:, None, :3, 3], axis=-1)
        rot_err = np.abs(T_fk[..., :3, :3] - R[:, None]).max(axis=(-1, -2))
        solved = (pos_err < POSITION_TOL) & (rot_err < ROTATION_TOL)
        solved[:, 4:] &= ~singular[:, 4:]
        q[~solved] = np.nan
        return q, solved, singular

    def _into_limits(self, q: np.ndarray, q_ref: np.ndarray, joints: slice = slice(None)) -> np.ndarray:
        """Each angle of ``joints`` (``q`` holds those columns) moved by 2 pi k (k in -2..2) into
        the limits, nearest ``q_ref``, if possible."""
        q = (q + np.pi) % (2 * np.pi) - np.pi
        shifts = 2 * np.pi * np.arange(-2, 3)
        cand = q[..., None] + shifts  # (..., j, 5)
        lo, hi = self.qlim[joints, 0, None] - 1e-12, self.qlim[joints, 1, None] + 1e-12
        ok = (cand >= lo) & (cand <= hi)
        dist = np.where(ok, np.abs(cand - q_ref[joints, None]), np.inf)
        best = np.take_along_axis(cand, dist.argmin(axis=-1)[..., None], axis=-1)[..., 0]
        return np.where(ok.any(axis=-1), best, q)

    def ik_memo(self, T, q_ref=None) -> tuple[IKSolutions, np.ndarray]:
        """:meth:`ik` and the vectorised manipulability of every branch within limits
        (``w : (n, 8)``, 0 elsewhere), each pose's results kept between calls.

        A re-plan after a theta_th change brings back the candidates of every unchanged patch,
        and the cell's setup screening and the reach stage pose them again: only new poses are
        solved. The results are identical to :meth:`ik` and :meth:`manipulability_batch` of the
        poses snapped to :data:`IK_MEMO_GRID` (the same arithmetic per pose), whatever was
        solved before.
        """
        T = snap_poses(check_poses(T))
        q_ref = np.zeros(6) if q_ref is None else np.asarray(q_ref, dtype=np.float64).reshape(6)
        arm_key = b"".join(x.tobytes() for x in (self.d, self.a, self.alpha, self.qlim, q_ref))
        keys = [t.tobytes() for t in T]
        with _IK_LOCK:  # held throughout: a concurrent call could reuse the rows
            store = _IK_MEMO.pop(arm_key, None) or _IKStore()
            _IK_MEMO[arm_key] = store
            while len(_IK_MEMO) > IK_MEMO_ARMS:
                _IK_MEMO.popitem(last=False)
            rows = np.array([store.index.get(k, -1) for k in keys], dtype=np.int64)
            missing = np.flatnonzero(rows < 0)
            if store.used + len(missing) > store.capacity:  # start over
                store.index.clear()
                store.used = 0
                rows[:] = -1
                missing = np.arange(len(keys))
            if len(missing):
                sol = self.ik(T[missing], q_ref)
                w = np.zeros(sol.within.shape)
                w[sol.within] = self.manipulability_batch(sol.q[sol.within])
                if len(missing) > store.capacity:
                    return sol, w
                rows[missing] = store.add([keys[i] for i in missing], sol, w)
            return store.take(rows)

    def half_turned(self, sol: IKSolutions, w: np.ndarray, q_ref=None) -> tuple[IKSolutions, np.ndarray]:
        """The solutions of the poses ``T Rz(pi)``, the hand turned half a turn about its approach
        axis, from ``sol`` and ``w`` (n, 8), those of ``T`` from :meth:`ik_memo`: every branch
        with joint 6 turned by pi into its limits nearest ``q_ref[5]``, the rest unchanged.

        Exact for this arm: its last DH row (``a6 = 0``, ``alpha6 = 0``) makes
        ``T_0^6(q6 + pi) = T_0^6(q6) Rz(pi)``, and ``|det J|`` does not depend on q6.
        """
        q_ref = np.zeros(6) if q_ref is None else np.asarray(q_ref, dtype=np.float64).reshape(6)
        q = sol.q.copy()
        q[..., 5:] = self._into_limits(q[..., 5:] + np.pi, q_ref, slice(5, 6))
        within = sol.solved & self.within_limits(q)
        reason = sol.reason.copy()
        kinematic = (reason == "") | (reason == "joint limits")
        reason[kinematic] = np.where(within[kinematic].any(axis=1), "", "joint limits")
        w_turned = np.where(within & sol.within, w, 0.0)
        newly = within & ~sol.within  # w (n, 8) is 0 outside the limits: computed for these
        if newly.any():
            w_turned[newly] = self.manipulability_batch(q[newly])
        return IKSolutions(q=q, solved=sol.solved, within=within, singular=sol.singular,
                           reason=reason), w_turned

    def ik_memo_rolls(self, T, q_ref=None, half_turn: bool = False) -> tuple[IKSolutions, np.ndarray]:
        """:meth:`ik_memo` of pose pairs ``T`` (n, 2, 4, 4), flattened to 2n poses in order.

        With ``half_turn`` the second pose of each pair is the first turned half a turn about the
        hand's approach axis (the camera rolled 180 deg, when it sits on that axis: see
        :func:`camera_on_approach_axis`), and its solutions come from :meth:`half_turned` instead
        of a second solve.
        """
        T = np.asarray(T, dtype=np.float64)
        if not half_turn:
            return self.ik_memo(T.reshape(-1, 4, 4), q_ref)
        sol, w = self.ik_memo(T[:, 0], q_ref)
        turned, w_turned = self.half_turned(sol, w, q_ref)

        def pairs(a, b):
            return np.stack([a, b], axis=1).reshape(-1, *a.shape[1:])

        return IKSolutions(*(pairs(getattr(sol, f), getattr(turned, f))
                             for f in ("q", "solved", "within", "singular", "reason"))), pairs(w, w_turned)

    def solve(self, T, q_ref=None, field: str = "T_base_hand") -> tuple[np.ndarray, np.ndarray]:
        """Solutions within limits for one pose: ``(q (s, 6), branch ids (s,))``.

        Raises InputError naming ``field`` when the pose is outside the workspace or every branch
        violates a joint limit (with the joints at fault); ValueError when ``T`` is not a rigid
        transform.
        """
        T = check_poses(T, field)
        sol = self.ik(T, q_ref)
        ok = np.flatnonzero(sol.within[0])
        if len(ok) == 0:
            why = sol.reason[0]
            if why == "beyond reach":
                p = T[0, :3, 3] - self.d[5] * T[0, :3, 2]
                lo, hi = self.reach
                raise InputError(f"pose outside the workspace (wrist centre at "
                                 f"{np.round(p, 4).tolist()} m in the base frame; the arm reaches "
                                 f"{lo:.4f} .. {hi:.4f} m from the shoulder)", path=field)
            if why == "inside shoulder offset":
                raise InputError(f"pose outside the workspace (wrist centre closer than "
                                 f"the shoulder offset d3 = {self.d[2]:.5f} m to the waist axis)", path=field)
            solved = np.flatnonzero(sol.solved[0])
            out = sorted({j + 1 for b in solved for j in range(6)
                          if not self.qlim[j, 0] - 1e-12 <= sol.q[0, b, j] <= self.qlim[j, 1] + 1e-12})
            raise InputError(f"every IK branch violates a joint limit (joints "
                             f"{', '.join(f'J{j}' for j in out)})", path=field)
        return sol.q[0, ok], ok


def puma560_arm(d1: float = PUMA560_D1) -> Arm:
    """The PUMA 560 preset: Corke's DH rows, limits and gears, assumed speeds, our home pose."""
    d = list(PUMA560_DH["d"])
    d[0] = d1
    return Arm(name="puma560", d=np.array(d), a=np.array(PUMA560_DH["a"]),
               alpha=np.array(PUMA560_DH["alpha"]), qlim=np.radians(np.array(PUMA560_QLIM_DEG)),
               qd_max=np.array(PUMA560_QD_MAX), q_home=np.radians(np.array(PUMA560_HOME_DEG)),
               description="Unimation PUMA 560, Corke's standard DH model (d1 = 0.6718 m, "
                           "mounting surface); joint speeds assumed")


def kinematics(arm: Arm, qlim=None, qd_max=None) -> Robot:
    """The solver for ``arm``, with optional limits (6, 2) rad and speeds (6,) rad/s instead of its own."""
    return Robot(arm.d, arm.a, arm.alpha, arm.qlim if qlim is None else qlim,
                 arm.qd_max if qd_max is None else qd_max, name=arm.name)


def puma560(qlim=None, qd_max=None, d1: float = PUMA560_D1) -> Robot:
    """Corke's PUMA 560 (``d1 = 0`` gives the MATLAB model), with optional limits / speeds.

    qlim : (6, 2) radians, default :data:`PUMA560_QLIM_DEG`; qd_max : (6,) rad/s, default
    :data:`PUMA560_QD_MAX`.
    """
    return kinematics(puma560_arm(d1), qlim, qd_max)


def robot_of(cell) -> Robot:
    """The cell's arm with the cell's joint limits and speeds."""
    return kinematics(cell.arm, cell.qlim, cell.qd_max)
