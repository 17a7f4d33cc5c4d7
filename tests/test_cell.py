"""Work-cell files: parsing, conventions, round trip, defaults and every bad-input case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.cell import (PLACEMENTS, choose_setups, cover_universe, default_cell, dumps, load, loads,
                            setup_pool)
from workbench.model import Cell, ProgramSettings, Setup
from workbench.robot import puma560_arm
from workbench.transforms import inverse, rpy_matrix, transform
from workbench.errors import InputError

GOOD = """
name = "test cell"
[T_world_part]
xyz = [0.1, 0.2, 0.3]
rpy_deg = [0, 0, 90]
[T_world_base]
xyz = [0.0, -0.6, 0.2]
rotation = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
[T_hand_camera]
xyz = [0, 0, 0.15]
rpy_deg = [0, 0, 0]
[joints]
min_deg = [-150, -45, -225, -110, -100, -266]
speed_deg_s = [100, 100, 100, 200, 200, 200]
home_deg = [0, 30, -120, 0, -80, 0]
[program]
name = "hood.a"
speed = 25
signal = 4
"""


def edit(old: str, new: str) -> str:
    assert old in GOOD
    return GOOD.replace(old, new)


def test_reads_a_cell_file():
    cell = loads(GOOD, "c.toml")
    cell.validate()
    assert cell.name == "test cell" and cell.source == "c.toml" and cell.arm.name == "puma560"
    (setup,) = cell.setups
    assert setup.name == setup.note == "" and setup.signal == 0
    # yaw 90 deg: part x along world y
    assert np.allclose(setup.T_world_part, [[0, -1, 0, 0.1], [1, 0, 0, 0.2], [0, 0, 1, 0.3], [0, 0, 0, 1]])
    assert np.allclose(setup.T_world_base[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert np.allclose(np.degrees(cell.qlim[0]), [-150, 160])  # max_deg left at the default
    assert np.allclose(np.degrees(cell.qd_max), [100, 100, 100, 200, 200, 200])
    assert np.allclose(np.degrees(cell.q_home), [0, 30, -120, 0, -80, 0])
    assert cell.program == ProgramSettings(name="hood.a", speed=25.0, signal=4)


def test_rpy_convention_is_fixed_axes_x_then_y_then_z():
    # R = Rz(yaw) Ry(pitch) Rx(roll): roll 90 takes y to z; then yaw 90 takes x to y
    assert np.allclose(rpy_matrix(math.pi / 2, 0, 0) @ [0, 1, 0], [0, 0, 1])
    R = rpy_matrix(math.pi / 2, 0, math.pi / 2)
    assert np.allclose(R @ [0, 1, 0], [0, 0, 1])  # roll first: y -> z, then yaw leaves z alone
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(rpy_matrix(0, math.pi / 2, 0) @ [0, 0, 1], [1, 0, 0])


def test_hand_pose_composes_the_named_transforms():
    # part at the world origin, base 1 m along world x turned by 90 deg, camera 0.1 m along hand z
    cell = Cell(setups=(Setup(np.eye(4), transform(rpy_matrix(0, 0, math.pi / 2), [1, 0, 0])),),
                T_hand_camera=transform(np.eye(3), [0, 0, 0.1]), qlim=np.radians([[-160, 160]] * 6),
                qd_max=np.ones(6), q_home=np.zeros(6), arm=puma560_arm())
    T_part_camera = transform(np.eye(3), [1.0, 1.0, 0.5])  # camera looking along world z
    T = cell.T_base_hand(T_part_camera)
    # in the base frame world (1, 1, 0.5) is (1, 0, 0.5); the hand sits 0.1 m behind the camera
    assert np.allclose(T[:3, 3], [1.0, 0.0, 0.4])
    assert np.allclose(T[:3, :3], rpy_matrix(0, 0, -math.pi / 2))
    assert np.allclose(inverse(T) @ T, np.eye(4))


def test_round_trip_is_exact():
    cell = loads(GOOD)
    again = loads(dumps(cell))
    for key in ("T_hand_camera", "qlim", "qd_max", "q_home"):
        assert np.abs(getattr(cell, key) - getattr(again, key)).max() < 1e-15, key
    for key in ("T_world_part", "T_world_base"):
        assert np.abs(getattr(cell.setups[0], key) - getattr(again.setups[0], key)).max() < 1e-15, key
    assert again.program == cell.program and again.name == cell.name
    assert "[[setup]]" not in dumps(cell)  # one part pose: the plain format


SETUPS = GOOD.replace("[T_world_part]\nxyz = [0.1, 0.2, 0.3]\nrpy_deg = [0, 0, 90]\n", "") + """
[[setup]]
name = "as placed"
[setup.T_world_part]
xyz = [0.1, 0.2, 0.3]
rpy_deg = [0, 0, 90]

[[setup]]
note = "turn the table to 180 deg"
signal = 5
[setup.T_world_part]
xyz = [0.1, 0.2, 0.3]
rpy_deg = [0, 0, -90]
[setup.T_world_base]
xyz = [0.2, 1.0, 0.2]
rpy_deg = [0, 0, -90]
"""


def test_setups_in_order_with_the_shared_or_their_own_base():
    cell = loads(SETUPS, "s.toml")
    cell.validate()
    first, second = cell.setups
    assert (first.name, first.note, first.signal) == ("as placed", "", 0)
    assert (second.name, second.note, second.signal) == ("", "turn the table to 180 deg", 5)
    assert np.allclose(first.T_world_base[:3, 3], [0.0, -0.6, 0.2])  # the top-level base
    assert np.allclose(second.T_world_base[:3, 3], [0.2, 1.0, 0.2])
    # the part turned by 180 deg, the base moved round to face it: the same view from the base
    p = np.array([0.3, -0.1, 0.05, 1.0])
    assert np.allclose(cell.T_base_part(0) @ p, cell.T_base_part(1) @ p)
    again = loads(dumps(cell))
    assert [s.name for s in again.setups] == ["as placed", ""] and again.setups[1].signal == 5
    for a, b in zip(cell.setups, again.setups):
        assert np.abs(a.T_world_part - b.T_world_part).max() < 1e-15
        assert np.abs(a.T_world_base - b.T_world_base).max() < 1e-15


@pytest.mark.parametrize("text, where, message", [
    (edit("rotation = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]", "rotation = [[0, -1, 0], [1, 0.1, 0], [0, 0, 1]]"),
     "T_world_base.rotation", "not orthonormal"),
    (edit("rotation = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]", "rotation = [[0, 1, 0], [1, 0, 0], [0, 0, 1]]"),
     "T_world_base.rotation", "reflection"),
    (edit("rotation = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]", "rotation = [[0, -1], [1, 0, 0], [0, 0, 1]]"),
     r"T_world_base.rotation\[0\]", "list of 3 numbers"),
    (edit("[T_hand_camera]\nxyz = [0, 0, 0.15]\nrpy_deg = [0, 0, 0]\n", ""), "T_hand_camera", "missing field"),
    (edit("xyz = [0.1, 0.2, 0.3]\n", ""), "T_world_part.xyz", "missing field"),
    (edit("xyz = [0, 0, 0.15]\nrpy_deg = [0, 0, 0]", "xyz = [0, 0, 0.15]"), "T_hand_camera.rotation",
     "exactly one of"),
    (edit("rpy_deg = [0, 0, 90]", "rpy_deg = [0, 0, 90]\nrotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]"),
     "T_world_part.rpy_deg", "exactly one of"),
    (edit("min_deg = [-150,", "min_deg = [-150, 230, -225, -110, -100, -266]\n#"), r"joints.min_deg\[1\]",
     "J2 min 230 deg > max 225 deg"),
    (edit("speed_deg_s = [100,", "speed_deg_s = [100, 0, 100, 200, 200, 200]\n#"), r"joints.speed_deg_s\[1\]",
     "must be > 0"),
    (edit("home_deg = [0, 30,", "home_deg = [0, 300,"), r"joints.home_deg\[1\]", "outside the limits"),
    (edit("xyz = [0.1, 0.2, 0.3]", "xyz = [0.1, 0.2]"), "T_world_part.xyz", "list of 3 numbers"),
    (edit("xyz = [0.1, 0.2, 0.3]", 'xyz = [0.1, 0.2, "a"]'), "T_world_part.xyz", "list of 3 numbers"),
    (edit("xyz = [0.1, 0.2, 0.3]", "xyz = [0.1, 0.2, nan]"), "T_world_part.xyz", "NaN"),
    (edit("[T_world_part]", "[T_world_part]\nyxz = [1, 2, 3]"), "T_world_part.yxz", "unknown field"),
    (edit('name = "test cell"', 'name = "test cell"\nbase = 3'), "base", "unknown field"),
    (edit('name = "test cell"', 'robot = "kuka"'), "robot", "the robot stage provides 'puma560'"),
    (edit("[T_world_part]", "[[setup]]\n[setup.T_world_part]\nxyz = [0, 0, 0]\nrpy_deg = [0, 0, 0]\n"
                            "[T_world_part]"), "setup", "not both"),
    (SETUPS.replace('name = "as placed"', 'name = "say \\"hi\\""'), r"setup\[0\].name", "without double quotes"),
    (SETUPS.replace("signal = 5", "signal = 1000"), r"setup\[1\].signal", "not an output signal"),
    (SETUPS.replace("[setup.T_world_base]\nxyz = [0.2, 1.0, 0.2]", "[setup.T_world_base]\nxyz = [0.2, 1.0]"),
     r"setup\[1\].T_world_base.xyz", "list of 3 numbers"),
    (SETUPS.replace("[T_world_base]\nxyz = [0.0, -0.6, 0.2]\nrotation = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]\n", ""),
     r"setup\[0\].T_world_base", "missing field"),
    (SETUPS.replace('name = "as placed"', 'nmae = "as placed"'), r"setup\[0\].nmae", "unknown field"),
    (edit("speed = 25", "speed = 250"), "program.speed", r"not in \(0, 100\]"),
    (edit("signal = 4", "signal = 1.5"), "program.signal", "an integer"),
    (edit('name = "hood.a"', 'name = "9lives"'), "program.name", "not a program name"),
    (edit("[joints]", "joints = 3\n[jointz]"), None, "unknown field|expected a table"),
    ("[T_world_part\nxyz = 1", None, "not valid TOML"),
])
def test_bad_cell_files_name_the_field(text, where, message):
    with pytest.raises(InputError, match=message) as err:
        loads(text, "bad.toml")
    head = str(err.value).split(": ")[0]
    assert head.startswith("bad.toml")
    if where is not None:
        assert head.split(":", 1)[1] == where.replace("\\", "")


def test_load_reports_a_missing_file(tmp_path):
    with pytest.raises(InputError, match="nope.toml"):
        load(str(tmp_path / "nope.toml"))
    p = tmp_path / "c.toml"
    p.write_text(GOOD)
    assert load(str(p)).source == str(p)


def test_validate_catches_malformed_cells():
    good = loads(GOOD)
    bad = Cell(**{**good.__dict__, "setups": (Setup(np.eye(4), np.diag([1.0, 2.0, 1.0, 1.0])),)})
    with pytest.raises(ValueError, match=r"setups\[0\].T_world_base rotation"):
        bad.validate()
    bad = Cell(**{**good.__dict__, "setups": ()})
    with pytest.raises(ValueError, match="non-empty"):
        bad.validate()
    bad = Cell(**{**good.__dict__, "qlim": good.qlim[:, ::-1].copy()})
    with pytest.raises(ValueError, match="min > max"):
        bad.validate()
    bad = Cell(**{**good.__dict__, "program": ProgramSettings(speed=0.0)})
    with pytest.raises(ValueError, match="program.speed"):
        bad.validate()


def test_setup_pool_stands_the_part_in_front_of_the_base():
    # the corners of a 1.0 x 0.5 x 0.07 m box as the part's vertices
    corners = np.array([[x, y, z, 1.0] for x in (0.0, 1.0) for y in (0.0, 0.5) for z in (-0.07, 0.0)])
    pool = setup_pool(corners[:, :3])
    assert len(pool) == 24
    assert [(p, y) for p, y, _ in pool[:4]] == [("high", 0.0), ("low", 0.0), ("far", 0.0), ("high", 45.0)]
    for placement, yaw, T in pool:
        c = (T @ corners.T).T[:, :3]
        gap, rise = PLACEMENTS[placement]
        assert c[:, 0].min() == pytest.approx(gap)  # nearest side gap metres along base x
        assert c[:, 2].max() == pytest.approx(rise)  # top rise metres above the mounting surface
        assert c[:, 1].mean() == pytest.approx(0.0)  # centred on base x
    # yaw 0: the part's -y side (1.0 m long) faces the robot; yaw 90: its x = 0 end (0.5 m)
    c0 = (pool[0][2] @ corners.T).T
    assert np.ptp(c0[:, 1]) == pytest.approx(1.0) and np.ptp(c0[:, 0]) == pytest.approx(0.5)
    near_side = corners[(pool[0][2] @ corners.T).T[:, 0] < 0.2 + 1e-9]
    assert np.allclose(near_side[:, 1], 0.0)
    c90 = (pool[6][2] @ corners.T).T
    assert np.ptp(c90[:, 1]) == pytest.approx(0.5) and np.allclose(corners[c90[:, 0] < 0.2 + 1e-9][:, 0], 0.0)


def test_greedy_setups_add_cells_and_complete_patches():
    # 3 patches of 2, 2 and 1 cells; 4 viewpoints; 3 candidate setups reaching some of them
    covers = [np.array([0, 1]), np.array([2]), np.array([3]), np.array([4])]
    patch = np.array([0, 0, 1, 1, 2])
    masks = np.array([[True, False, False, False],    # cells 0, 1: completes patch 0 -> 2 + 3
                      [False, True, True, True],      # cells 2, 3, 4: patches 1, 2 -> 3 + 6
                      [True, True, False, False]])    # cells 0, 1, 2
    chosen, gains = choose_setups(masks, covers, patch, max_setups=3)
    assert chosen == [1, 0] and gains == [9, 5]  # then nothing is left to gain
    assert choose_setups(masks, covers, patch, max_setups=1) == ([1], [9])


def test_cover_universe_falls_back_to_faces():
    from test_reach import views_from_camera_poses
    views = views_from_camera_poses(np.stack([np.eye(4)] * 2))
    views = type(views)(**{**views.__dict__, "faces": (np.array([7, 3]), np.array([3, 9]))})
    covers, patch = cover_universe(views)
    assert [c.tolist() for c in covers] == [[1, 0], [0, 2]]  # faces 3, 7, 9 renumbered 0, 1, 2
    assert patch.tolist() == [1, 0, 1]  # the last viewpoint covering a face gives its patch


def test_default_cell_without_viewpoints_is_one_placement():
    box = np.array([[0.0, 0.0, -0.07], [1.0, 0.5, 0.0]])
    cell = default_cell(box)
    cell.validate()
    (setup,) = cell.setups
    assert setup.name == "" and cell.stats == {"pool": 24}
    # part centred on the world origin, resting on z = 0
    lo = (setup.T_world_part @ np.c_[box, np.ones(2)].T).T[:, :3]
    assert np.allclose(lo, [[-0.5, -0.25, 0.0], [0.5, 0.25, 0.07]])
    # the high placement: joint 1's axis 0.2 m outside the -y side, mounting surface 0.2 m above the
    # top, base x along world +y (facing the part)
    assert np.allclose(setup.T_world_base[:3, 3], [0.0, -0.45, 0.27])
    assert np.allclose(setup.T_world_base[:3, 0], [0, 1, 0], atol=1e-15)
    assert np.allclose(cell.q_home, np.radians([0, 45, -135, 0, -90, 0]))
