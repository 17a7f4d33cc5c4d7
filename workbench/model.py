"""Artifacts the stages exchange: dataclasses holding numpy arrays.

No I/O and no UI here. Every length is in metres and every angle inside the
artifacts is in radians; user-facing parameters may use degrees (see
:mod:`workbench.params`).

Each artifact has ``validate()``, which the pipeline calls at the stage
boundary so that a plugin returning a malformed artifact is caught and named.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .sensor import Sensor
from .transforms import inverse, roll_matrix, rotation_error


def _check_array(name: str, a, dtype_kind: str, shape: tuple) -> None:
    if not isinstance(a, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(a).__name__}")
    if a.dtype.kind not in dtype_kind:
        raise ValueError(f"{name} has dtype {a.dtype}, expected kind {dtype_kind!r}")
    if a.ndim != len(shape):
        raise ValueError(f"{name} has shape {a.shape}, expected {len(shape)} dimensions")
    for got, want in zip(a.shape, shape):
        if want is not None and got != want:
            raise ValueError(f"{name} has shape {a.shape}, expected {shape}")


@dataclass(frozen=True, eq=False)
class PartRef:
    """The input of the read stage: a part file and what identifies its content.

    path : str
        File path to read.
    digest : str
        SHA-256 of the file bytes; part of every fingerprint downstream.
    label : str
        The path as the user gave it (a script may resolve it against its own folder);
        this is what plan.json records.
    """

    path: str
    digest: str
    label: str = ""

    def summary(self) -> str:
        return self.path

    def validate(self) -> None:
        if not self.path:
            raise ValueError("PartRef.path is empty")


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangulated part.

    vertices : (n, 3) float64
        Vertex positions in metres, in the part frame.
    faces : (m, 3) int64
        Vertex indices of each triangle, counter-clockwise seen from outside.
    surface_of_face : (m,) int64 or None
        CAD surface of each face when the file carries that structure
        (one VRML IndexedFaceSet, one OBJ group), else None.
    surface_names : tuple of str
        Name of each file surface (DEF name, group name) or ``""``.
    source : str
        The file it was read from.
    units : str
        Units of the file before conversion to metres.
    """

    vertices: np.ndarray
    faces: np.ndarray
    surface_of_face: np.ndarray | None = None
    surface_names: tuple[str, ...] = ()
    source: str = ""
    units: str = "m"

    @cached_property
    def triangles(self) -> np.ndarray:
        """(m, 3, 3) float64 corner positions of every face."""
        return self.vertices[self.faces]

    @cached_property
    def _cross(self) -> np.ndarray:
        t = self.triangles
        return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])

    @cached_property
    def face_areas(self) -> np.ndarray:
        """(m,) float64 triangle areas in square metres."""
        return 0.5 * np.linalg.norm(self._cross, axis=1)

    @cached_property
    def face_normals(self) -> np.ndarray:
        """(m, 3) float64 unit normals (zero rows for degenerate faces)."""
        c = self._cross
        n = np.linalg.norm(c, axis=1)
        out = np.zeros_like(c)
        ok = n > 0
        out[ok] = c[ok] / n[ok, None]
        return out

    def summary(self) -> str:
        return f"{len(self.faces)} triangles"

    @property
    def extent(self) -> np.ndarray:
        """(3,) float64 axis-aligned size in metres."""
        return np.ptp(self.vertices, axis=0) if len(self.vertices) else np.zeros(3)

    def validate(self) -> None:
        _check_array("Mesh.vertices", self.vertices, "f", (None, 3))
        _check_array("Mesh.faces", self.faces, "iu", (None, 3))
        if len(self.faces) == 0:
            raise ValueError("Mesh has no faces")
        if self.faces.min() < 0 or self.faces.max() >= len(self.vertices):
            raise ValueError("Mesh.faces index out of range")
        if not np.isfinite(self.vertices).all():
            raise ValueError("Mesh.vertices holds NaN or infinity")
        if self.surface_of_face is not None:
            _check_array("Mesh.surface_of_face", self.surface_of_face, "iu", (len(self.faces),))


@dataclass(frozen=True, eq=False)
class Surfaces:
    """The part split into CAD surfaces (dissertation Def. 2.4.1).

    surface_of_face : (m,) int64
        Surface index of every face, ``0 .. count-1``.
    count : int
        Number of surfaces.
    method : str
        How they were found: ``file``, ``growth`` or ``feature``.
    """

    surface_of_face: np.ndarray
    count: int
    method: str

    @cached_property
    def faces_of_surface(self) -> list[np.ndarray]:
        """Face indices of each surface, a list of (k,) int64."""
        order = np.argsort(self.surface_of_face, kind="stable")
        bounds = np.searchsorted(self.surface_of_face[order], np.arange(self.count + 1))
        return [order[bounds[i]:bounds[i + 1]] for i in range(self.count)]

    def summary(self) -> str:
        return f"{self.count} surfaces ({self.method})"

    def validate(self) -> None:
        _check_array("Surfaces.surface_of_face", self.surface_of_face, "iu", (None,))
        if self.count < 1:
            raise ValueError("Surfaces.count must be at least 1")
        s = self.surface_of_face
        if s.min() < 0 or s.max() >= self.count:
            raise ValueError("Surfaces.surface_of_face out of range 0..count-1")
        if len(np.unique(s)) != self.count:
            raise ValueError("Surfaces has empty surfaces")


@dataclass(frozen=True, eq=False)
class Adjacency:
    """Adjacency of surfaces: the edges of the initial FPAG (Def. 2.4.8-2.4.9).

    pairs : (e, 2) int64
        Adjacent surface pairs, ``i < j``, sorted, unique.
    threshold : float
        Vertex-to-surface distance below which an edge is a border edge, metres.
    border_edges : int
        Number of border edges found.
    """

    pairs: np.ndarray
    threshold: float
    border_edges: int = 0

    def summary(self) -> str:
        return f"{len(self.pairs)} adjacent pairs"

    def validate(self) -> None:
        _check_array("Adjacency.pairs", self.pairs, "iu", (None, 2))
        if len(self.pairs) and not (self.pairs[:, 0] < self.pairs[:, 1]).all():
            raise ValueError("Adjacency.pairs must have i < j")


@dataclass(frozen=True, eq=False)
class Patch:
    """A flat patch (Def. 2.4.6).

    id : int
        Patch index.
    faces : (k,) int64
        Mesh faces of the patch.
    surfaces : (s,) int64
        Surfaces merged into it.
    normal_sum : (3,) float64
        Area-weighted, unnormalised normal sum (eq. 2.13 times the area).
    area : float
        Area in square metres.
    theta_mda : float
        Maximum deviation angle in radians (eq. 2.14).
    """

    id: int
    faces: np.ndarray
    surfaces: np.ndarray
    normal_sum: np.ndarray
    area: float
    theta_mda: float

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit average normal (the maximum-area direction, eq. 2.17)."""
        n = np.linalg.norm(self.normal_sum)
        return self.normal_sum / n if n > 0 else np.zeros(3)


@dataclass(frozen=True, eq=False)
class Patches:
    """The result of FPAG merging.

    patches : tuple of Patch
    patch_of_face : (m,) int64
    theta_th : float
        Flatness threshold used, radians.
    merges : int
        Number of successful merges.
    """

    patches: tuple[Patch, ...]
    patch_of_face: np.ndarray
    theta_th: float
    merges: int = 0
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.patches)

    def summary(self) -> str:
        return f"{len(self.patches)} flat patches"

    def validate(self) -> None:
        _check_array("Patches.patch_of_face", self.patch_of_face, "iu", (None,))
        for i, p in enumerate(self.patches):
            if p.id != i:
                raise ValueError(f"Patches.patches[{i}].id is {p.id}")
            _check_array(f"Patch {i} faces", p.faces, "iu", (None,))
            _check_array(f"Patch {i} normal_sum", p.normal_sum, "f", (3,))
            if not np.isfinite(p.normal_sum).all():
                raise ValueError(f"Patch {i} has a NaN normal")


@dataclass(frozen=True, eq=False)
class Viewpoints:
    """Camera viewpoints planned for the patches (every generated one, or candidates).

    Viewpoint ``i`` looks along ``directions[i]`` from ``positions[i]``; the image's long side
    runs along ``right = cross(direction, up)`` and its short side along ``up``. The camera
    frame (x right, y down, z forward) in the part frame is :meth:`T_part_camera`.

    positions : (k, 3) float64
        Front nodal point of the lens, part frame, metres.
    directions : (k, 3) float64
        Unit optical axis, pointing at the part.
    ups : (k, 3) float64
        Unit image up vector, orthogonal to the direction.
    standoffs : (k,) float64
        Distance along the axis from the viewpoint to the look-at point, metres.
    patch : (k,) int64
        Patch the viewpoint was planned for.
    faces : tuple of (j,) int64
        Faces each viewpoint is planned to cover.
    bound_by : tuple of str
        The constraint that set each standoff: ``fov``, ``focus`` or ``resolution``.
    sensor : object
        The :class:`workbench.sensor.Sensor` they were planned with.
    uncovered_faces : (u,) int64
        Faces no viewpoint could be planned for.
    uncovered_reasons : tuple of str
        Why, one per uncovered face.
    cells : tuple of (j,) int64, optional
        Cell ids each candidate covers (cell-based planners), else empty.
    cell_patch : (c,) int64, optional
        Patch of every non-empty cell; the cover universe is ``range(c)``. Empty for
        planners without cells.
    method : str
        The planner that made them.
    """

    positions: np.ndarray
    directions: np.ndarray
    ups: np.ndarray
    standoffs: np.ndarray
    patch: np.ndarray
    faces: tuple[np.ndarray, ...]
    bound_by: tuple[str, ...]
    sensor: object
    uncovered_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    uncovered_reasons: tuple[str, ...] = ()
    cells: tuple[np.ndarray, ...] = ()
    cell_patch: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    method: str = ""
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.positions)

    def summary(self) -> str:
        return f"{len(self)} viewpoints"

    def T_part_cameras(self) -> np.ndarray:
        """(k, 4, 4) every viewpoint's :meth:`T_part_camera`, vectorised."""
        T = np.zeros((len(self), 4, 4))
        T[:, :3, 0] = np.cross(self.directions, self.ups)
        T[:, :3, 1] = -self.ups
        T[:, :3, 2] = self.directions
        T[:, :3, 3] = self.positions
        T[:, 3, 3] = 1.0
        return T

    def T_part_camera(self, i: int) -> np.ndarray:
        """(4, 4) pose of viewpoint ``i``'s camera frame (x right, y down, z forward)."""
        z = self.directions[i]
        up = self.ups[i]
        x = np.cross(z, up)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, -up, z, self.positions[i]
        return T

    def validate(self) -> None:
        k = len(self.positions)
        _check_array("Viewpoints.positions", self.positions, "f", (None, 3))
        _check_array("Viewpoints.directions", self.directions, "f", (k, 3))
        _check_array("Viewpoints.ups", self.ups, "f", (k, 3))
        _check_array("Viewpoints.standoffs", self.standoffs, "f", (k,))
        _check_array("Viewpoints.patch", self.patch, "iu", (k,))
        if len(self.faces) != k or len(self.bound_by) != k:
            raise ValueError("Viewpoints.faces and bound_by need one entry per viewpoint")
        if self.cells and len(self.cells) != k:
            raise ValueError("Viewpoints.cells needs one entry per viewpoint or none")
        if len(self.uncovered_reasons) != len(self.uncovered_faces):
            raise ValueError("Viewpoints.uncovered_reasons needs one reason per uncovered face")
        for name, a in (("positions", self.positions), ("directions", self.directions), ("ups", self.ups)):
            if not np.isfinite(a).all():
                raise ValueError(f"Viewpoints.{name} holds NaN")
        if k and not np.allclose(np.linalg.norm(self.directions, axis=1), 1.0, atol=1e-6):
            raise ValueError("Viewpoints.directions must be unit vectors")
        if k and not np.allclose(np.einsum("ij,ij->i", self.directions, self.ups), 0.0, atol=1e-6):
            raise ValueError("Viewpoints.ups must be orthogonal to the directions")


@dataclass(frozen=True, eq=False)
class Selection:
    """The viewpoints chosen for the plan.

    chosen : (s,) int64
        Viewpoint ids, ascending.
    method : str
        ``all`` (every generated viewpoint), ``cover`` (set cover) ...
    status : str
        ``optimal`` only when proven; else ``feasible``, ``greedy`` or ``all``.
    objective, bound, gap : float
        Objective value, best bound, relative gap (NaN when not applicable).
    solver : str
    """

    chosen: np.ndarray
    method: str
    status: str
    objective: float = float("nan")
    bound: float = float("nan")
    gap: float = float("nan")
    solver: str = ""
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.chosen)

    def summary(self) -> str:
        return f"{len(self.chosen)} viewpoints chosen ({self.status})"

    def validate(self) -> None:
        _check_array("Selection.chosen", self.chosen, "iu", (None,))


@dataclass(frozen=True, eq=False)
class Coverage:
    """What the chosen viewpoints really see, by the independent verifier.

    face_fraction : (m,) float64
        Fraction of each face's sample points seen by at least one chosen viewpoint.
    area_percent : float
        Covered area over total area, percent.
    patch_percent : (p,) float64
        Covered area of each patch, percent.
    uncovered_faces : (u,) int64
        Faces not fully covered.
    uncovered_reasons : tuple of str
        For each, the first constraint that fails for its best viewpoint
        (``facing``, ``occluded``, ``frustum``, ``focus``, ``resolution``, ``no viewpoint``).
    samples, rays : int
        Sample points tested and rays cast.
    """

    face_fraction: np.ndarray
    area_percent: float
    patch_percent: np.ndarray
    uncovered_faces: np.ndarray
    uncovered_reasons: tuple[str, ...]
    samples: int = 0
    rays: int = 0
    stats: dict = field(default_factory=dict)

    def summary(self) -> str:
        return f"{self.area_percent:.2f} % of the area covered"

    def validate(self) -> None:
        _check_array("Coverage.face_fraction", self.face_fraction, "f", (None,))
        _check_array("Coverage.uncovered_faces", self.uncovered_faces, "iu", (None,))
        if len(self.uncovered_reasons) != len(self.uncovered_faces):
            raise ValueError("Coverage.uncovered_reasons needs one reason per uncovered face")
        if not 0.0 <= self.area_percent <= 100.0 + 1e-9:
            raise ValueError(f"Coverage.area_percent {self.area_percent} is not a percentage")


CELL_TRANSFORMS = ("T_world_part", "T_world_base", "T_hand_camera")
SETUP_TRANSFORMS = ("T_world_part", "T_world_base")
PROGRAM_NAME = re.compile(r"[A-Za-z][A-Za-z0-9._]{0,14}")

PUMA_TWIST = (np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0)
"""DH twists alpha_1..6 of a PUMA-type arm (radians), which the closed-form IK needs."""


def _check_float_array(name: str, a, shape: tuple) -> None:
    if not isinstance(a, np.ndarray) or a.dtype.kind != "f" or a.shape != shape:
        raise ValueError(f"{name} must be a float array of shape {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} holds NaN or infinity")


def _check_rigid(name: str, T) -> None:
    _check_float_array(name, T, (4, 4))
    if rotation_error(T[:3, :3]) > 1e-9 or np.linalg.det(T[:3, :3]) < 0:
        raise ValueError(f"{name} rotation is not orthonormal with det +1")
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name} last row is not 0 0 0 1")


def _check_joints(name: str, qlim, qd_max, q_home) -> None:
    _check_float_array(f"{name}.qlim", qlim, (6, 2))
    _check_float_array(f"{name}.qd_max", qd_max, (6,))
    _check_float_array(f"{name}.q_home", q_home, (6,))
    if (qlim[:, 0] > qlim[:, 1]).any():
        raise ValueError(f"{name}.qlim has min > max")
    if (qd_max <= 0).any():
        raise ValueError(f"{name}.qd_max must be > 0")
    if ((q_home < qlim[:, 0]) | (q_home > qlim[:, 1])).any():
        raise ValueError(f"{name}.q_home is outside the joint limits")


@dataclass(frozen=True, eq=False)
class Arm:
    """A PUMA-type 6R arm (shoulder offset, spherical wrist) in standard DH: the robot stage's result.

    Data only; :func:`workbench.robot.kinematics` builds the solver (pinocchio model, closed-form
    IK) from it. Row ``i`` is ``T_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; the closed form
    needs ``a1 = d2 = a4 = a5 = a6 = d5 = 0``, ``a2 > 0`` and the twists :data:`PUMA_TWIST`, while
    ``d1, d3, d4, d6, a2, a3`` are free, so any arm of this family can be registered as a preset.
    The base frame is DH frame 0, the hand frame DH frame 6.

    name : str
        Preset name (``puma560``).
    d, a, alpha : (6,) float64
        DH rows: offsets and lengths in metres, twists in radians.
    qlim : (6, 2) float64
        Joint limits, radians (min, max); a cell file may narrow or replace them.
    qd_max : (6,) float64
        Joint speed limits, rad/s.
    q_home : (6,) float64
        Home joint angles, radians: start and end of a program unless the cell file says otherwise.
    description : str
        One line naming the model and the sources of its numbers.
    """

    name: str
    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    qlim: np.ndarray
    qd_max: np.ndarray
    q_home: np.ndarray
    description: str = ""

    def summary(self) -> str:
        return f"{self.name}: reach {self.a[1] + np.hypot(self.a[2], self.d[3]):.3f} m from the shoulder"

    def validate(self) -> None:
        if not self.name:
            raise ValueError("Arm.name is empty")
        for key in ("d", "a", "alpha"):
            _check_float_array(f"Arm.{key}", getattr(self, key), (6,))
        _check_joints("Arm", self.qlim, self.qd_max, self.q_home)
        zero = np.array([self.a[0], self.d[1], self.a[3], self.a[4], self.a[5], self.d[4]])
        if np.abs(zero).max() > 0 or np.abs(self.alpha - PUMA_TWIST).max() > 1e-12:
            raise ValueError(f"Arm {self.name!r} is not PUMA-type: the closed-form IK needs a1 = d2 = a4 = "
                             "a5 = a6 = d5 = 0 and twists (90, 0, -90, 90, -90, 0) deg")
        if self.a[1] <= 0:
            raise ValueError(f"Arm {self.name!r}: a2 must be > 0")


@dataclass(frozen=True)
class ProgramSettings:
    """Site settings of the robot program (see the ``[program]`` table)."""

    name: str = "inspect"
    speed: float = 30.0
    signal: int = 1
    settle_s: float = 0.5
    pulse_s: float = 0.1

    def problem(self) -> tuple[str, str] | None:
        """(field, message) of the first invalid setting, or None."""
        if not PROGRAM_NAME.fullmatch(self.name):
            return "name", (f"{self.name!r} is not a program name (a letter, then up to 14 letters, "
                            "digits, '.' or '_')")
        if not 0 < self.speed <= 100:
            return "speed", f"{self.speed:g} is not in (0, 100] percent"
        if not 1 <= self.signal <= 999:
            return "signal", f"{self.signal} is not an output signal number 1 .. 999"
        for key in ("settle_s", "pulse_s"):
            if not 0 <= getattr(self, key) <= 60:
                return key, f"{getattr(self, key):g} s is not in [0, 60] s"
        return None


SETUP_NOTE = re.compile(r"[ -!#-~]{0,120}")
"""What a setup's operator note may hold: printable ASCII without double quotes, <= 120 characters
(it becomes a VAL II string)."""


@dataclass(frozen=True, eq=False)
class Setup:
    """One placement of the part and the robot: the robot works setup after setup, and between two
    the operator re-fixtures the part (or moves the robot) while the program waits.

    T_world_part, T_world_base : (4, 4) float64
        The part and the robot's mounting surface on the table, metres.
    name : str
        Short label (``turned 90``).
    note : str
        What the operator does to get there (shown by the program's PAUSE); :data:`SETUP_NOTE`.
    signal : int
        Output pulsed when the program reaches this setup, e.g. to index a turntable (0: none).
    """

    T_world_part: np.ndarray
    T_world_base: np.ndarray
    name: str = ""
    note: str = ""
    signal: int = 0

    @property
    def T_base_part(self) -> np.ndarray:
        """(4, 4) the part in the robot base frame."""
        return inverse(self.T_world_base) @ self.T_world_part

    def problem(self) -> tuple[str, str] | None:
        """(field, message) of the first invalid label, note or signal, or None."""
        if not SETUP_NOTE.fullmatch(self.name):
            return "name", "must be printable ASCII without double quotes, at most 120 characters"
        if not SETUP_NOTE.fullmatch(self.note):
            return "note", "must be printable ASCII without double quotes, at most 120 characters"
        if not 0 <= self.signal <= 999:
            return "signal", f"{self.signal} is not an output signal number 1 .. 999 (0: none)"
        return None


@dataclass(frozen=True, eq=False)
class Cell:
    """A work cell (see :mod:`workbench.cell` for the frames and the file format).

    setups : tuple of Setup
        At least one; a cell file with one part pose has exactly one, with empty name and note.
    T_hand_camera : (4, 4) float64
        The camera on the hand, metres.
    qlim : (6, 2) float64
        Joint limits in use, radians (the arm's unless the cell file sets them).
    qd_max : (6,) float64
        Joint speed limits in use, rad/s.
    q_home : (6,) float64
        Home joint angles, radians (start and end of a program, and between setups).
    arm : Arm
        The robot model (the robot stage's artifact).
    program : ProgramSettings
        Program name, speed and camera trigger for the VAL II writer.
    name, source : str
        Label, and the file it came from (``""`` for built-in defaults).
    stats : dict
        How default setups were chosen (cells each adds), empty for a cell file.
    """

    setups: tuple[Setup, ...]
    T_hand_camera: np.ndarray
    qlim: np.ndarray
    qd_max: np.ndarray
    q_home: np.ndarray
    arm: Arm
    program: ProgramSettings = ProgramSettings()
    name: str = ""
    source: str = ""
    stats: dict = field(default_factory=dict)

    def T_base_part(self, setup: int = 0) -> np.ndarray:
        """(4, 4) the part in the robot base frame in setup ``setup``."""
        return self.setups[setup].T_base_part

    def T_base_hand(self, T_part_camera: np.ndarray, setup: int = 0) -> np.ndarray:
        """(..., 4, 4) hand poses for camera poses (..., 4, 4) in the part frame, in ``setup``."""
        return self.T_base_part(setup) @ T_part_camera @ inverse(self.T_hand_camera)

    def summary(self) -> str:
        t = self.setups[0].T_world_base[:3, 3]
        where = self.source or "defaults"
        more = f", {len(self.setups)} setups" if len(self.setups) > 1 else ""
        return f"{self.arm.name} at ({t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}) m{more} ({where})"

    def validate(self) -> None:
        if not isinstance(self.setups, tuple) or not self.setups or \
                not all(isinstance(s, Setup) for s in self.setups):
            raise ValueError("Cell.setups must be a non-empty tuple of Setup")
        for i, setup in enumerate(self.setups):
            for name in SETUP_TRANSFORMS:
                _check_rigid(f"Cell.setups[{i}].{name}", getattr(setup, name))
            bad = setup.problem()
            if bad:
                raise ValueError(f"Cell.setups[{i}].{bad[0]}: {bad[1]}")
        _check_rigid("Cell.T_hand_camera", self.T_hand_camera)
        _check_joints("Cell", self.qlim, self.qd_max, self.q_home)
        if not isinstance(self.arm, Arm):
            raise ValueError(f"Cell.arm must be an Arm, got {type(self.arm).__name__}")
        self.arm.validate()
        bad = self.program.problem()
        if bad:
            raise ValueError(f"Cell.program.{bad[0]}: {bad[1]}")


@dataclass(frozen=True, eq=False)
class Reach:
    """Inverse kinematics of every viewpoint in a work cell.

    Each viewpoint is evaluated in every setup of the cell and keeps the setup, camera roll and
    branch with the largest manipulability; the per-branch arrays are those of that setup.

    reachable : (k,) bool
        Some setup, roll and branch is within the joint limits with ``w >= min_manipulability``.
    setup : (k,) int64
        Chosen setup (index into ``Cell.setups``), -1 when unreachable.
    q : (k, 6) float64
        Joint angles of the chosen setup, roll and branch, radians; NaN rows when unreachable.
    branch : (k,) int64
        Chosen branch (index into :data:`workbench.robot.BRANCHES`), -1 when unreachable.
    roll : (k,) float64
        Chosen camera roll about the optical axis, radians (0 or pi); NaN when unreachable.
    manipulability : (k,) float64
        Best ``w`` (0 when no branch is within limits).
    cost : (k,) float64
        ``1 / w`` for reachable viewpoints, ``inf`` otherwise (eq. 3.14).
    T_base_hand : (k, 2, 4, 4) float64
        Hand pose in the base frame for each roll of :data:`ROLLS`, in the chosen setup (for an
        unreachable viewpoint the setup with the largest ``|det J|``, setup 0 if none is within
        limits); so are ``branch_q``, ``branch_within`` and ``branch_w``.
    branch_q : (k, 2, 8, 6) float64
        Every solved branch per roll (NaN where the branch does not exist).
    branch_within : (k, 2, 8) bool
        Solved and within the joint limits.
    branch_w : (k, 2, 8) float64
        Manipulability of each branch within limits (NaN elsewhere).
    reasons : tuple of str
        Per viewpoint ``""`` when reachable, else why not.
    min_manipulability : float
    """

    reachable: np.ndarray
    setup: np.ndarray
    q: np.ndarray
    branch: np.ndarray
    roll: np.ndarray
    manipulability: np.ndarray
    cost: np.ndarray
    T_base_hand: np.ndarray
    branch_q: np.ndarray
    branch_within: np.ndarray
    branch_w: np.ndarray
    reasons: tuple[str, ...]
    min_manipulability: float = 1e-3
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.reachable)

    def summary(self) -> str:
        return f"{int(self.reachable.sum())} of {len(self)} viewpoints reachable"

    def T_part_camera(self, views: Viewpoints, i: int) -> np.ndarray:
        """(4, 4) viewpoint ``i``'s camera pose with the chosen roll applied."""
        return views.T_part_camera(i) @ roll_matrix(0.0 if np.isnan(self.roll[i]) else self.roll[i])

    def validate(self) -> None:
        k = len(self.reachable)
        _check_array("Reach.reachable", self.reachable, "b", (None,))
        _check_array("Reach.setup", self.setup, "iu", (k,))
        _check_array("Reach.q", self.q, "f", (k, 6))
        _check_array("Reach.branch", self.branch, "iu", (k,))
        _check_array("Reach.roll", self.roll, "f", (k,))
        _check_array("Reach.manipulability", self.manipulability, "f", (k,))
        _check_array("Reach.cost", self.cost, "f", (k,))
        _check_array("Reach.T_base_hand", self.T_base_hand, "f", (k, 2, 4, 4))
        _check_array("Reach.branch_q", self.branch_q, "f", (k, 2, 8, 6))
        _check_array("Reach.branch_within", self.branch_within, "b", (k, 2, 8))
        _check_array("Reach.branch_w", self.branch_w, "f", (k, 2, 8))
        if len(self.reasons) != k:
            raise ValueError("Reach.reasons needs one entry per viewpoint")
        r = self.reachable
        if not np.isfinite(self.q[r]).all() or np.isfinite(self.q[~r]).any():
            raise ValueError("Reach.q must be finite exactly for the reachable viewpoints")
        if (self.setup[r] < 0).any() or (self.setup[~r] != -1).any():
            raise ValueError("Reach.setup must be >= 0 when reachable, -1 otherwise")
        if ((self.branch[r] < 0) | (self.branch[r] > 7)).any() or (self.branch[~r] != -1).any():
            raise ValueError("Reach.branch must be 0..7 when reachable, -1 otherwise")
        if not np.allclose(self.cost[r] * self.manipulability[r], 1.0) or np.isfinite(self.cost[~r]).any():
            raise ValueError("Reach.cost must be 1 / manipulability when reachable, inf otherwise")
        if (self.manipulability[r] < self.min_manipulability).any():
            raise ValueError("Reach has reachable viewpoints below min_manipulability")



@dataclass(frozen=True, eq=False)
class Tour:
    """The inspection route: an open path through the chosen viewpoints.

    order : (k,) int64
        Viewpoint ids (into Viewpoints) in visiting order.
    groups : (k,) int64
        Group of each entry of ``order`` (all 0 without clustering).
    length : float
        Travel length under the cost used, metres (detours included).
    euclidean_length : float
        Sum of straight segment lengths, metres.
    method : str
        ``tlt``, ``olt``, ``best`` or a plugin's name, with ``+improved`` when local search ran.
    bound : float
        Theorem 4.3.1 bound for TLT results, else NaN.
    blocked : (k-1,) bool
        The straight segment ``order[i] -> order[i+1]`` crosses the safety shell.
    segment_lengths : (k-1,) float64
        Travel length of every segment (the detour's when blocked).
    flagged : (k-1,) bool
        Blocked with no safe detour found: the robot must not take it unchecked.
    waypoints : tuple of (p, 3) float64
        Intermediate detour points of every segment (empty when straight).
    joint_time : float
        Joint-space travel time in seconds where a robot model was used, else NaN.
    q : (k, 6) float64 or (0, 6)
        Joint angles at every visit (IK branch re-chosen along the order), when known.
    setups : (k,) int64 or (0,)
        Setup of every visit, non-decreasing: the route works setup after setup, and the segment
        from the last visit of one setup to the first of the next is no travel (length 0, no
        detour: the robot goes home while the part is re-fixtured). Empty: one setup.
    cost : str
        ``euclidean``, ``collision`` or ``joint``.
    """

    order: np.ndarray
    groups: np.ndarray
    length: float
    euclidean_length: float
    method: str
    bound: float = float("nan")
    blocked: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    segment_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flagged: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    waypoints: tuple[np.ndarray, ...] = ()
    joint_time: float = float("nan")
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    setups: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    cost: str = "euclidean"
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.order)

    def summary(self) -> str:
        extra = f", {int(self.blocked.sum())} detours" if self.blocked.any() else ""
        extra += f", {int(self.flagged.sum())} FLAGGED" if self.flagged.any() else ""
        extra += f", {len(np.unique(self.setups))} setups" if len(np.unique(self.setups)) > 1 else ""
        return f"{len(self.order)} viewpoints, {self.length:.3f} m ({self.method}){extra}"

    def validate(self) -> None:
        k = len(self.order)
        for name, a, kinds, shape in (("order", self.order, "iu", (k,)), ("groups", self.groups, "iu", (k,)),
                                      ("blocked", self.blocked, "b", (max(k - 1, 0),)),
                                      ("segment_lengths", self.segment_lengths, "f", (max(k - 1, 0),)),
                                      ("flagged", self.flagged, "b", (max(k - 1, 0),))):
            if not isinstance(a, np.ndarray) or a.dtype.kind not in kinds or a.shape != shape:
                raise ValueError(f"Tour.{name} must be a numpy array of kind {kinds!r} and shape {shape}")
        if len(np.unique(self.order)) != k or (k and self.order.min() < 0):
            raise ValueError("Tour.order must list distinct viewpoint ids")
        if len(self.q) not in (0, k):
            raise ValueError("Tour.q needs one joint vector per visit or none")
        if not isinstance(self.setups, np.ndarray) or self.setups.dtype.kind not in "iu" or \
                len(self.setups) not in (0, k):
            raise ValueError("Tour.setups needs one setup id per visit or none")
        if len(self.setups) and ((np.diff(self.setups) < 0).any() or self.setups.min() < 0):
            raise ValueError("Tour.setups must be non-negative and non-decreasing (setup after setup)")
        if len(self.waypoints) != max(k - 1, 0):
            raise ValueError("Tour.waypoints needs one entry per segment")
        if not np.isfinite(self.length) or self.length < 0:
            raise ValueError(f"Tour.length {self.length} is not a length")
        if abs(self.segment_lengths.sum() - self.length) > 1e-6 * max(1.0, self.length):
            raise ValueError("Tour.length is not the sum of segment_lengths")


ARTIFACT_TYPES: dict[str, type] = {
    "part": PartRef,
    "mesh": Mesh,
    "surfaces": Surfaces,
    "adjacency": Adjacency,
    "patches": Patches,
    "sensor": Sensor,
    "viewpoints": Viewpoints,
    "selection": Selection,
    "coverage": Coverage,
    "robot": Arm,
    "cell": Cell,
    "reach": Reach,
    "tour": Tour,
}
"""Artifact name -> type, for validation at stage boundaries."""
