"""The work cell: where the part and the robot stand, and where the camera sits on the hand.

Every transform is named ``T_a_b``: the pose of frame ``b`` in frame ``a`` (a (4, 4) matrix that
maps coordinates in ``b`` to coordinates in ``a``). Frames:

- ``world``: the inspection table, z up;
- ``part``: the frame of the part file (the mesh's coordinates);
- ``base``: the robot's mounting surface, z along joint 1 (the arm's DH frame 0; for the PUMA 560
  ``d1 = 0.67183`` m below the shoulder, see :mod:`workbench.robot`);
- ``hand``: DH frame 6 (at the PUMA's wrist centre, z the approach direction);
- ``camera``: x right, y down, z along the optical axis, origin the front nodal point
  (:meth:`workbench.model.Viewpoints.T_part_camera`).

A viewpoint's hand pose is ``T_base_hand = inv(T_world_base) T_world_part T_part_camera
inv(T_hand_camera)``.

Setups
------
One base cannot see a sheet-metal part from all sides (the camera works 0.75 m or more from the
surface, the PUMA's wrist reaches 0.86 m from its shoulder), so a cell may hold several
**setups**: poses of the part (re-fixtured, turned) and optionally of the base (another
station). The robot works setup after setup; between two the program goes home and pauses
(VAL II ``PAUSE``) while the operator makes the change its ``note`` describes. Each viewpoint is
taken in the setup where its manipulability is best (:mod:`workbench.stages.reach`).

File format (TOML)
------------------
::

    name = "hood"                  # optional
    robot = "puma560"              # optional; must name the robot stage's arm (robot.preset)

    [T_world_part]                 # the part on the table
    xyz = [0.0, 0.0, 0.07]         # metres
    rpy_deg = [0.0, 0.0, 0.0]      # or: rotation = [[...], [...], [...]]

    [T_world_base]                 # the robot's mounting surface in the table frame
    xyz = [0.0, -0.55, 0.3]
    rpy_deg = [0.0, 0.0, 90.0]

    [T_hand_camera]                # the camera on the hand
    xyz = [0.0, 0.0, 0.15]
    rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]

    [joints]                       # all optional; defaults: the arm's (robot stage)
    min_deg = [-160, -45, -225, -110, -100, -266]
    max_deg = [160, 225, 45, 170, 100, 266]
    speed_deg_s = [137.3, 79.7, 160.0, 113.0, 119.5, 112.1]
    home_deg = [0, 45, -135, 0, -90, 0]

    [program]                      # all optional: the VAL II program (workbench/stages/export_val.py)
    name = "inspect"               # .PROGRAM name: a letter, then letters, digits, '.' or '_'; <= 15
    speed = 30                     # SPEED, percent of the monitor speed, 0 < speed <= 100
    signal = 1                     # output signal that triggers the camera (site wiring)
    settle_s = 0.5                 # DELAY after reaching a viewpoint, before the trigger
    pulse_s = 0.1                  # trigger pulse length (SIGNAL n, DELAY, SIGNAL -n)

Several setups replace the top-level ``[T_world_part]`` by one ``[[setup]]`` table each, in the
order the robot works them (giving both is an error)::

    [[setup]]
    name = "yaw 0, near"           # optional label
    note = "part on fixture A"     # optional: what the operator does (PAUSE message); printable
                                   # ASCII without double quotes, <= 120 characters
    signal = 0                     # optional: output pulsed on reaching this setup (0: none)
    [setup.T_world_part]
    xyz = [0.0, 0.0, 0.0]
    rpy_deg = [0.0, 0.0, 0.0]
    [setup.T_world_base]           # optional: this setup's base (another station); default the
    xyz = [0.0, -0.55, 0.3]        # top-level [T_world_base], which may then be left out if
    rpy_deg = [0.0, 0.0, 90.0]     # every setup has its own

Rotations: each transform gives **either** ``rpy_deg = [roll, pitch, yaw]`` (degrees, about the
fixed x, y, z axes in that order, i.e. ``R = Rz(yaw) Ry(pitch) Rx(roll)``) **or** ``rotation``,
the 3 x 3 matrix by rows (orthonormal to 1e-6 with determinant +1; it is then re-orthonormalised
exactly). Both are accepted because a calibration hands over a matrix while a person measures
angles.

Every error is an :class:`~workbench.errors.InputError` naming the file and the field
(``cell.toml:T_world_base.rotation: ...``, ``cell.toml:setup[2].T_world_part.xyz: ...``): a TOML
syntax error, a missing field, an unknown field (a typo must not be silently ignored), a wrong
length or type, a non-orthonormal rotation, both or neither of ``rpy_deg`` / ``rotation``, both
or neither of ``T_world_part`` / ``[[setup]]``, a robot other than the robot stage's, a joint
limit with min > max, a speed <= 0, a home pose outside the limits, a bad program setting or
setup note.

Default cells
-------------
Without a file, :func:`default_cell` places the robot for the part and its candidate viewpoints
(dissertation 3.2, robot placement): a pool of setups, the part turned by 0, 45, ..., 315 deg
in front of a floor-mounted base at three distances and heights (:data:`PLACEMENTS`), is screened
by inverse kinematics of every candidate, and setups are chosen greedily, each adding the most
newly covered cells (plus :data:`PATCH_BONUS` per patch it completes), until a setup would add
less than :data:`MIN_GAIN` of the cells or ``max_setups`` are chosen.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np

from .errors import InputError
from .model import SETUP_TRANSFORMS, Arm, Cell, ProgramSettings, Setup, Viewpoints
from .robot import camera_on_approach_axis, kinematics, puma560_arm
from .transforms import inverse, roll_matrix, rotation_error, rpy_matrix, transform

DEFAULT_T_HAND_CAMERA_Z = 0.15
"""Assumed wrist centre to camera front nodal point along the approach axis, metres: the PUMA's
flange plus a camera bracket; measure yours and put it in the cell file."""


# -- reading ------------------------------------------------------------------

def _numbers(value, where: str, path: str, length: int) -> np.ndarray:
    ok = isinstance(value, list) and len(value) == length and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if not ok:
        raise InputError(f"expected a list of {length} numbers, got {value!r}", path=path, where=where)
    a = np.array(value, dtype=np.float64)
    if not np.isfinite(a).all():
        raise InputError("holds NaN or infinity", path=path, where=where)
    return a


def _table(doc: dict, key: str, path: str, known: tuple[str, ...], required: bool, prefix: str = "") -> dict:
    where = prefix + key
    if key not in doc:
        if required:
            raise InputError("missing field", path=path, where=where)
        return {}
    table = doc[key]
    if not isinstance(table, dict):
        raise InputError("expected a table ([section])", path=path, where=where)
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise InputError(f"unknown field (known: {', '.join(known)})", path=path, where=f"{where}.{unknown[0]}")
    return table


def _transform(doc: dict, key: str, path: str, prefix: str = "") -> np.ndarray:
    table = _table(doc, key, path, ("xyz", "rpy_deg", "rotation"), required=True, prefix=prefix)
    key = prefix + key
    if "xyz" not in table:
        raise InputError("missing field", path=path, where=f"{key}.xyz")
    t = _numbers(table["xyz"], f"{key}.xyz", path, 3)
    has_rpy, has_rot = "rpy_deg" in table, "rotation" in table
    if has_rpy == has_rot:
        raise InputError("give exactly one of rpy_deg = [roll, pitch, yaw] or rotation = 3x3 rows",
                         path=path, where=f"{key}.{'rpy_deg' if has_rpy else 'rotation'}")
    if has_rpy:
        R = rpy_matrix(*np.radians(_numbers(table["rpy_deg"], f"{key}.rpy_deg", path, 3)))
    else:
        rows = table["rotation"]
        where = f"{key}.rotation"
        if not isinstance(rows, list) or len(rows) != 3:
            raise InputError(f"expected 3 rows of 3 numbers, got {rows!r}", path=path, where=where)
        R = np.array([_numbers(r, f"{where}[{i}]", path, 3) for i, r in enumerate(rows)])
        err = rotation_error(R)
        if err > 1e-6:
            raise InputError(f"not orthonormal: max |R^T R - I| = {err:.3g} (tolerance 1e-6)",
                             path=path, where=where)
        if np.linalg.det(R) < 0:
            raise InputError("a reflection (determinant -1), not a rotation", path=path, where=where)
        U, _, Vt = np.linalg.svd(R)
        R = U @ Vt
    return transform(R, t)


def _joints(doc: dict, path: str, arm: Arm) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    table = _table(doc, "joints", path, ("min_deg", "max_deg", "speed_deg_s", "home_deg"), required=False)
    lo, hi = np.degrees(arm.qlim[:, 0]), np.degrees(arm.qlim[:, 1])
    speed = np.degrees(arm.qd_max)
    home = np.degrees(arm.q_home)
    if "min_deg" in table:
        lo = _numbers(table["min_deg"], "joints.min_deg", path, 6)
    if "max_deg" in table:
        hi = _numbers(table["max_deg"], "joints.max_deg", path, 6)
    bad = np.flatnonzero(lo > hi)
    if len(bad):
        j = int(bad[0])
        raise InputError(f"J{j + 1} min {lo[j]:g} deg > max {hi[j]:g} deg", path=path,
                         where=f"joints.min_deg[{j}]")
    if "speed_deg_s" in table:
        speed = _numbers(table["speed_deg_s"], "joints.speed_deg_s", path, 6)
        bad = np.flatnonzero(speed <= 0)
        if len(bad):
            raise InputError(f"J{bad[0] + 1} speed {speed[bad[0]]:g} deg/s must be > 0", path=path,
                             where=f"joints.speed_deg_s[{bad[0]}]")
    if "home_deg" in table:
        home = _numbers(table["home_deg"], "joints.home_deg", path, 6)
    bad = np.flatnonzero((home < lo) | (home > hi))
    if len(bad):
        j = int(bad[0])
        raise InputError(f"J{j + 1} home {home[j]:g} deg is outside the limits "
                         f"{lo[j]:g} .. {hi[j]:g} deg", path=path, where=f"joints.home_deg[{j}]")
    return np.radians(np.stack([lo, hi], axis=1)), np.radians(speed), np.radians(home)


def _typed(table: dict, key: str, want: type, where: str, path: str):
    value = table[key]
    ok = (isinstance(value, str) if want is str else
          isinstance(value, int) and not isinstance(value, bool) if want is int else
          isinstance(value, (int, float)) and not isinstance(value, bool))
    if not ok:
        raise InputError(f"expected {'a string' if want is str else 'an integer' if want is int else 'a number'}, "
                         f"got {value!r}", path=path, where=where)
    return want(value)


def _program(doc: dict, path: str) -> ProgramSettings:
    table = _table(doc, "program", path, ("name", "speed", "signal", "settle_s", "pulse_s"), required=False)
    defaults = ProgramSettings()
    values = {key: _typed(table, key, type(getattr(defaults, key)), f"program.{key}", path) for key in table}
    settings = ProgramSettings(**values)
    bad = settings.problem()
    if bad:
        raise InputError(bad[1], path=path, where=f"program.{bad[0]}")
    return settings


def _setups(doc: dict, path: str) -> tuple[Setup, ...]:
    has_part, has_setups = "T_world_part" in doc, "setup" in doc
    if has_part and has_setups:
        raise InputError("give the part pose either as [T_world_part] (one setup) or in [[setup]] tables, "
                         "not both", path=path, where="setup")
    if not has_setups:
        return (Setup(_transform(doc, "T_world_part", path), _transform(doc, "T_world_base", path)),)
    tables = doc["setup"]
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise InputError("expected one or more [[setup]] tables", path=path, where="setup")
    base = _transform(doc, "T_world_base", path) if "T_world_base" in doc else None
    setups = []
    for i, table in enumerate(tables):
        prefix = f"setup[{i}]."
        known = ("name", "note", "signal", *SETUP_TRANSFORMS)
        unknown = sorted(set(table) - set(known))
        if unknown:
            raise InputError(f"unknown field (known: {', '.join(known)})", path=path, where=prefix + unknown[0])
        if "T_world_base" not in table and base is None:
            raise InputError("missing field (no top-level [T_world_base] either)", path=path,
                             where=prefix + "T_world_base")
        T_world_base = _transform(table, "T_world_base", path, prefix) if "T_world_base" in table else base
        labels = {key: _typed(table, key, want, prefix + key, path)
                  for key, want in (("name", str), ("note", str), ("signal", int)) if key in table}
        setup = Setup(_transform(table, "T_world_part", path, prefix), T_world_base, **labels)
        bad = setup.problem()
        if bad:
            raise InputError(bad[1], path=path, where=prefix + bad[0])
        setups.append(setup)
    return tuple(setups)


def loads(text: str, path: str = "cell.toml", arm: Arm | None = None) -> Cell:
    """The :class:`Cell` in TOML ``text`` for ``arm`` (default the PUMA 560); InputError naming
    ``path`` and the field if invalid."""
    arm = arm or puma560_arm()
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", path=path) from None
    known = ("name", "robot", "T_world_part", "T_world_base", "T_hand_camera", "setup", "joints", "program")
    unknown = sorted(set(doc) - set(known))
    if unknown:
        raise InputError(f"unknown field (known: {', '.join(known)})", path=path, where=unknown[0])
    for key in ("name", "robot"):
        if key in doc and not isinstance(doc[key], str):
            raise InputError(f"expected a string, got {doc[key]!r}", path=path, where=key)
    if doc.get("robot", arm.name) != arm.name:
        raise InputError(f"the cell is for robot {doc['robot']!r}, but the robot stage provides {arm.name!r} "
                         f"(set robot.preset={doc['robot']} if that preset is registered)", path=path, where="robot")
    setups = _setups(doc, path)
    qlim, qd_max, q_home = _joints(doc, path, arm)
    return Cell(setups=setups, T_hand_camera=_transform(doc, "T_hand_camera", path), qlim=qlim,
                qd_max=qd_max, q_home=q_home, arm=arm, program=_program(doc, path),
                name=doc.get("name", ""), source=path)


def load(path: str, arm: Arm | None = None) -> Cell:
    """Read a cell file; InputError naming the file for I/O and content errors."""
    try:
        with open(path, "rb") as fh:
            text = fh.read().decode("utf-8")
    except OSError as exc:
        raise InputError(exc.strerror or "cannot read file", path=str(path)) from None
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", path=str(path)) from None
    return loads(text, str(path), arm)


# -- writing -----------------------------------------------------------------

def _fmt(values) -> str:
    """Shortest round-trip decimals; rounding residue below 1e-15 (cos 90 deg) written as 0."""
    return "[" + ", ".join(repr(0.0 if abs(v) < 1e-15 else float(v)) for v in values) + "]"


def _transform_lines(header: str, T: np.ndarray) -> list[str]:
    rows = ", ".join(_fmt(r) for r in T[:3, :3])
    return ["", f"[{header}]", f"xyz = {_fmt(T[:3, 3])}", f"rotation = [{rows}]"]


def dumps(cell: Cell) -> str:
    """TOML text that :func:`loads` reads back to the same cell (rotations as matrices)."""
    lines = ["# Inspection work cell. T_a_b = pose of frame b in frame a; world = the table.",
             "# Lengths in metres, angles in degrees; see workbench/cell.py for the format."]
    if cell.name:
        lines.append(f"name = {json.dumps(cell.name)}")
    lines.append(f'robot = "{cell.arm.name}"')
    single = len(cell.setups) == 1 and not (cell.setups[0].name or cell.setups[0].note or cell.setups[0].signal)
    if single:
        lines += _transform_lines("T_world_part", cell.setups[0].T_world_part)
        lines += _transform_lines("T_world_base", cell.setups[0].T_world_base)
    lines += _transform_lines("T_hand_camera", cell.T_hand_camera)
    lines += ["", "[joints]",
              f"min_deg = {_fmt(np.degrees(cell.qlim[:, 0]))}",
              f"max_deg = {_fmt(np.degrees(cell.qlim[:, 1]))}",
              f"speed_deg_s = {_fmt(np.degrees(cell.qd_max))}",
              f"home_deg = {_fmt(np.degrees(cell.q_home))}",
              "", "[program]", f'name = "{cell.program.name}"', f"speed = {cell.program.speed:.10g}",
              f"signal = {cell.program.signal}", f"settle_s = {cell.program.settle_s:.10g}",
              f"pulse_s = {cell.program.pulse_s:.10g}"]
    if not single:
        for i, setup in enumerate(cell.setups):
            lines += ["", f"# setup {i + 1} of {len(cell.setups)}", "[[setup]]", f'name = "{setup.name}"',
                      f'note = "{setup.note}"', f"signal = {setup.signal}"]
            lines += _transform_lines("setup.T_world_part", setup.T_world_part)[1:]
            lines += _transform_lines("setup.T_world_base", setup.T_world_base)[1:]
    return "\n".join(lines + [""])


# -- defaults ----------------------------------------------------------------

PLACEMENTS = {"high": (0.2, -0.2), "low": (0.2, 0.2), "far": (0.6, 0.6)}
"""(gap, rise) in metres of the default setup pool: the part's side nearest the robot ``gap``
in front of joint 1's axis, its top ``rise`` above the mounting surface. The high and low
placements see the top and the facing side's fillets, the far one the flanges of the facing
side, which the camera views from 0.75 m out at table height. Chosen by a search over base positions on the
sample parts (report of issue 6: gap 0.2 .. 1.4 m, rise -0.6 .. 1.0 m, floor and ceiling mounts);
no single base reaches most patches of the hood or the fender."""

YAWS_DEG = (0, 45, 90, 135, 180, 225, 270, 315)
"""Turns of the part about the table's z axis in the default setup pool."""

MAX_SETUPS = 6
MIN_GAIN = 0.02
"""A default setup must add at least this fraction of the cells (bonus included)."""
PATCH_BONUS = 3
"""Cells a default setup's gain counts for each patch it completes (every cell then covered)."""


def setup_pool(vertices: np.ndarray) -> list[tuple[str, float, np.ndarray]]:
    """The default setups to choose from: (placement, yaw in degrees, T_base_part (4, 4)).

    The base frame's x axis (joint 1 at zero) points at the part. The part's bounding box,
    centred, turned by the yaw (at yaw 0 its -y side faces the robot), stands with its nearest
    side at ``gap`` along x and its top at ``rise`` (:data:`PLACEMENTS`).
    """
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = 0.5 * (lo + hi)
    T_centre = transform(np.eye(3), [-centre[0], -centre[1], -lo[2]])
    local = vertices[:, :2] - centre[:2]
    height = float(hi[2] - lo[2])
    pool = []
    for yaw in YAWS_DEG:
        R = rpy_matrix(0.0, 0.0, math.radians(yaw - 90.0))  # yaw 0: the part's -y side faces the robot
        near_side = float(-(local @ R[:2, :2].T)[:, 0].min())
        for placement, (gap, rise) in PLACEMENTS.items():
            T = transform(np.eye(3), [gap + near_side, 0.0, rise - height]) @ transform(R, np.zeros(3)) @ T_centre
            pool.append((placement, float(yaw), T))
    return pool


def reachable_views(arm_robot, T_base_part: np.ndarray, T_part_camera: np.ndarray, T_hand_camera: np.ndarray,
                    q_home: np.ndarray, min_manipulability: float = 1e-3) -> np.ndarray:
    """(s, k) bool: camera poses (k, 4, 4) that the robot reaches in each of the setups
    ``T_base_part`` (s, 4, 4) with either roll at ``w >= min``.

    The reach stage's test (:mod:`workbench.stages.reach`) with the vectorised manipulability,
    for screening setups; every pose goes through one IK call.
    """
    s, k = len(T_base_part), len(T_part_camera)
    rolled = T_part_camera[:, None] @ np.stack([roll_matrix(0.0), roll_matrix(math.pi)])
    T_hand = inverse(T_hand_camera)
    T = np.stack([T_bp @ rolled @ T_hand for T_bp in T_base_part]).reshape(-1, 2, 4, 4)
    # the wrist centre's distance from the shoulder decides "beyond reach" before any IK
    wrist = T[..., :3, 3] - arm_robot.d[5] * T[..., :3, 2] - [0.0, 0.0, arm_robot.d[0]]
    dist = np.sqrt(np.maximum((wrist ** 2).sum(axis=-1) - arm_robot.d[2] ** 2, 0.0))
    lo, hi = arm_robot.reach
    near = np.flatnonzero(((dist >= lo - 1e-9) & (dist <= hi + 1e-9)).any(axis=1))
    best = np.zeros(len(T))
    if len(near):
        _, w = arm_robot.ik_memo_rolls(T[near], q_home, camera_on_approach_axis(T_hand_camera))
        best[near] = w.reshape(-1, 2, 8).max(axis=(1, 2))
    best = best.reshape(s, k)
    return (best > 0.0) & (best >= min_manipulability)


def cover_universe(views: Viewpoints) -> tuple[list[np.ndarray], np.ndarray]:
    """(elements each viewpoint covers, patch of every element): the cells of a cell-based view
    stage, else the faces each viewpoint is planned for (renumbered 0 .. n-1)."""
    if views.cells and len(views.cell_patch):
        return [np.asarray(c, np.int64) for c in views.cells], np.asarray(views.cell_patch, np.int64)
    faces = np.unique(np.concatenate([np.asarray(f, np.int64) for f in views.faces])) if len(views) else \
        np.zeros(0, np.int64)
    covers = [np.searchsorted(faces, np.asarray(f, np.int64)) for f in views.faces]
    patch = np.zeros(len(faces), np.int64)
    for j, c in enumerate(covers):
        patch[c] = views.patch[j]
    return covers, patch


def choose_setups(masks: np.ndarray, covers: list[np.ndarray], patch: np.ndarray,
                  max_setups: int = MAX_SETUPS) -> tuple[list[int], list[int]]:
    """Greedy choice of setups from reachability ``masks`` (s, k) bool over k viewpoints.

    Each step takes the setup that adds the most newly covered elements plus
    :data:`PATCH_BONUS` per newly completed patch (ties: the first); it stops at ``max_setups``
    or when the best gain is below :data:`MIN_GAIN` of the elements. Returns (chosen setup
    indices, their gains).
    """
    n = len(patch)
    covered_by = np.zeros((len(masks), n), bool)
    for s, mask in enumerate(masks):
        ids = np.flatnonzero(mask)
        if len(ids):
            covered_by[s, np.concatenate([covers[j] for j in ids])] = True
    patches = np.unique(patch)
    member = patch[None, :] == patches[:, None]  # (p, n)
    covered = np.zeros(n, bool)
    chosen, gains = [], []
    while len(chosen) < max_setups:
        new = covered_by | covered
        full = ~(member[None] & ~new[:, None, :]).any(axis=2)  # (s, p) every element covered
        full_now = ~(member & ~covered).any(axis=1)
        gain = (new & ~covered).sum(axis=1) + PATCH_BONUS * (full & ~full_now).sum(axis=1)
        best = int(np.argmax(gain))
        if chosen and gain[best] < max(MIN_GAIN * n, 1e-9):
            break
        chosen.append(best)
        gains.append(int(gain[best]))
        covered = new[best]
    return chosen, gains


def default_cell(vertices: np.ndarray, name: str = "", arm: Arm | None = None, views: Viewpoints | None = None,
                 max_setups: int = MAX_SETUPS, min_manipulability: float = 1e-3) -> Cell:
    """A cell for a part given by its vertices (n, 3), part frame, and its candidate viewpoints.

    Setups are chosen from :func:`setup_pool` by :func:`choose_setups` (without viewpoints: the
    first of the pool). The world frame is the table of the first setup: the part's bounding box
    centred on the origin in x and y, resting on z = 0. The camera sits
    :data:`DEFAULT_T_HAND_CAMERA_Z` along the hand's approach axis, its image x along the hand's x;
    limits, speeds and home are the arm's.
    """
    arm = arm or puma560_arm()
    T_hand_camera = transform(np.eye(3), [0.0, 0.0, DEFAULT_T_HAND_CAMERA_Z])
    pool = setup_pool(vertices)
    stats: dict = {"pool": len(pool)}
    if views is None or not len(views):
        chosen = [0]
    else:
        robot = kinematics(arm)
        T_part_camera = views.T_part_cameras()
        masks = reachable_views(robot, np.stack([T for _, _, T in pool]), T_part_camera, T_hand_camera,
                                arm.q_home, min_manipulability)
        covers, patch = cover_universe(views)
        chosen, gains = choose_setups(masks, covers, patch, max_setups)
        stats.update(universe="cells" if views.cells else "faces", elements=int(len(patch)), gains=gains)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = 0.5 * (lo + hi)
    T_world_part0 = transform(np.eye(3), [-centre[0], -centre[1], -lo[2]])
    T_world_base = T_world_part0 @ inverse(pool[chosen[0]][2])
    yaw0 = pool[chosen[0]][1]
    setups = []
    for n, s in enumerate(chosen):
        placement, yaw, T_base_part = pool[s]
        T_world_part = T_world_base @ T_base_part
        turn = (yaw - yaw0) % 360
        x, y, z = T_world_part[:3, 3]
        note = f"part turned to {turn:.0f} deg, file origin at ({x:.3f}, {y:.3f}, {z:.3f}) m"
        label = f"turned {turn:.0f} deg, {placement}"
        setups.append(Setup(T_world_part, T_world_base, name=label, note=note) if len(chosen) > 1 else
                      Setup(T_world_part, T_world_base))
    return Cell(setups=tuple(setups), T_hand_camera=T_hand_camera, qlim=arm.qlim.copy(),
                qd_max=arm.qd_max.copy(), q_home=arm.q_home.copy(), arm=arm, name=name, stats=stats)
