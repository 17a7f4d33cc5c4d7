"""VAL II program and joint CSV: parse our own program back and check it against the plan."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workbench.cell import default_cell
from workbench.model import ProgramSettings
from workbench.transforms import inverse, transform
from workbench.model import Selection, Setup
from workbench.robot import BRANCHES, puma560
from workbench.stages.export_plan import reach_records
from workbench.stages.export_val import (joint_rows, program_text, write_joints,
                                         write_program)
from workbench.stages.reach import evaluate

from test_reach import Q_GOOD, camera_poses_at, make_cell, views_from_camera_poses

ROOT = Path(__file__).resolve().parents[1]
POINT = re.compile(r"^\s+SET #(\w+) = #PPOINT\(([^)]*)\)$")


def parse(text: str) -> dict:
    """A small VAL II reader for what we write: points, moves, speed, triggers, comments."""
    lines = text.splitlines()
    head = re.fullmatch(r"\.PROGRAM ([A-Za-z][\w.]*)\(\)", lines[0])
    assert head, lines[0]
    assert lines[-1] == ".END"
    out = {"name": head.group(1), "points": {}, "moves": [], "speed": None, "triggers": [],
           "comments": [], "delays": [], "messages": [], "pauses": []}
    for line in lines[1:-1]:
        if line.startswith(";"):
            out["comments"].append(line)
            continue
        m = POINT.match(line)
        if m:
            values = [float(v) for v in m.group(2).split(",")]
            assert len(values) == 6
            out["points"][m.group(1)] = np.array(values)
            continue
        words = line.split()
        if words[0] == "SPEED":
            assert out["moves"] == [], "SPEED must come before the first move"
            out["speed"] = float(words[1])
            assert words[2:] == ["ALWAYS"]
        elif words[0] == "MOVE":
            assert words[1].startswith("#") and words[1][1:] in out["points"], line
            out["moves"].append(words[1][1:])
        elif words[0] == "SIGNAL":
            out["triggers"].append((len(out["moves"]), int(words[1])))
        elif words[0] == "DELAY":
            out["delays"].append(float(words[1]))
        elif words[0] == "TYPE":
            m = re.fullmatch(r'\s+TYPE "([ -!#-~]*)"', line)
            assert m, line
            out["messages"].append((len(out["moves"]), m.group(1)))
        elif words[0] == "PAUSE":
            assert words == ["PAUSE"], line
            out["pauses"].append(len(out["moves"]))
        else:
            assert words == ["BREAK"], line
    return out


def check_program(text: str, views, reach, cell, order):
    """Every point within limits, FK of every point = the viewpoint's hand pose in its setup, in
    order setup after setup, home and a pause before each setup of a multi-setup cell."""
    prog = parse(text)
    robot = puma560(qlim=cell.qlim)
    assert prog["name"] == cell.program.name and prog["speed"] == cell.program.speed
    assert prog["moves"][0] == "home" and prog["moves"][-1] == "home"
    grouped = sorted(order, key=lambda i: max(int(reach.setup[i]), 0))  # stable: tour order within
    visits = [int(m[1:]) for m in prog["moves"][1:-1] if m != "home"]
    assert visits == [i for i in grouped if reach.reachable[i]]
    setups = [max(int(reach.setup[i]), 0) for i in grouped]
    changes = [n for n in range(1, len(setups)) if setups[n] != setups[n - 1]]
    homes = [n for n, m in enumerate(prog["moves"][1:-1], 1) if m == "home"]
    assert len(homes) == len(changes)  # home between two setups, nowhere else
    if len(cell.setups) > 1:
        assert prog["pauses"] == [1] + [h + 1 for h in homes]  # after reaching home each time
        for (k, message), s in zip(prog["messages"], sorted(set(setups))):
            assert message.startswith(f"Setup {s + 1}/{len(cell.setups)}: ") and message.endswith("PROCEED")
    else:
        assert prog["pauses"] == [] and prog["messages"] == []
    assert np.allclose(prog["points"]["home"], np.degrees(cell.q_home), atol=5e-4)
    for i in visits:
        comment = [c for c in prog["comments"] if f" viewpoint {i}: " in c]
        assert len(comment) == 1 and f"patch {int(views.patch[i])}" in comment[0]
        assert f"standoff {views.standoffs[i]:.3f} m" in comment[0]
        roll_deg, label = re.search(r"roll (\d+) deg, branch (\w+),", comment[0]).groups()
        r, b = int(roll_deg) // 180, BRANCHES.index(label)
        q = np.radians(prog["points"][f"v{i}"])
        assert robot.within_limits(q)
        assert np.abs(q - reach.branch_q[i, r, b]).max() < np.radians(5e-4)  # the branch it names
        T_hand = robot.fk(q)
        want = cell.T_base_hand(views.T_part_camera(i) @ _roll(math.pi * r), int(reach.setup[i]))
        # 3-decimal degrees: <= 0.0005 deg per joint, under 1e-4 m and 1e-4 at the camera
        assert np.abs(T_hand[:3, 3] - want[:3, 3]).max() < 1e-4
        assert np.abs(T_hand[:3, :3] - want[:3, :3]).max() < 1e-4
        T_cam = inverse(cell.T_base_part(int(reach.setup[i]))) @ T_hand @ cell.T_hand_camera
        assert np.linalg.norm(T_cam[:3, 3] - views.positions[i]) < 1e-4
        assert np.dot(T_cam[:3, 2], views.directions[i]) > 1 - 1e-8
    # one trigger pulse (on, off) after each viewpoint's move, none at home
    n = cell.program.signal
    moved = [k for k, m in enumerate(prog["moves"], 1) if m != "home"]
    camera = [t for t in prog["triggers"] if abs(t[1]) == n and prog["moves"][t[0] - 1] != "home"]
    assert camera == [x for k in moved for x in ((k, n), (k, -n))]
    assert prog["delays"][:2] == ([cell.program.settle_s, cell.program.pulse_s] if visits else [])
    return prog


def _roll(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


@pytest.fixture
def plan():
    cell = make_cell()
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    views = views_from_camera_poses(np.concatenate([camera_poses_at(cell, Q_GOOD), far[None]]))
    reach = evaluate(views, cell)
    return {"viewpoints": views, "reach": reach, "cell": cell,
            "selection": Selection(chosen=np.array([0, 1, 2, 3]), method="test", status="all")}


def test_program_parses_back_to_the_plan(plan):
    text = program_text(plan, {"part_path": "part.wrl"})
    prog = check_program(text, plan["viewpoints"], plan["reach"], plan["cell"], [0, 1, 2, 3])
    assert len(prog["points"]) == 4  # home and three viewpoints; the unreachable one is left out
    assert any("viewpoint 3" in c and "NOT REACHABLE (beyond reach)" in c for c in prog["comments"])
    assert "; 3 viewpoints in selection order; 1 chosen viewpoints not reachable" in text
    assert write_program(plan, {"part_path": "part.wrl"}) == text.encode()


def test_tour_order_and_site_settings():
    cell = dataclasses.replace(make_cell(), program=ProgramSettings(name="hood2", speed=12.5, signal=7,
                                                                    settle_s=1.25, pulse_s=0.05))
    views = views_from_camera_poses(camera_poses_at(cell, Q_GOOD))
    arts = {"viewpoints": views, "reach": evaluate(views, cell), "cell": cell,
            "selection": Selection(chosen=np.array([0, 1, 2]), method="test", status="all"),
            "tour": SimpleNamespace(order=np.array([2, 0, 1]))}
    text = program_text(arts, {})
    prog = check_program(text, views, arts["reach"], cell, [2, 0, 1])
    assert prog["moves"] == ["home", "v2", "v0", "v1", "home"]
    assert "    SPEED 12.5 ALWAYS" in text and "    SIGNAL -7" in text and "    DELAY 1.25" in text


def test_tour_joint_angles_are_used_when_the_route_rechose_branches():
    cell = make_cell()
    views = views_from_camera_poses(camera_poses_at(cell, Q_GOOD))
    reach = evaluate(views, cell)
    # viewpoint 1 via another branch within limits, on the 180 deg roll
    r, b = 1, int(np.flatnonzero(reach.branch_within[1, 1] & (np.arange(8) != reach.branch[1]))[0])
    q = np.stack([reach.q[2], reach.branch_q[1, r, b], reach.q[0]])
    arts = {"viewpoints": views, "reach": reach, "cell": cell,
            "selection": Selection(chosen=np.array([0, 1, 2]), method="test", status="all"),
            "tour": SimpleNamespace(order=np.array([2, 1, 0]), q=q)}
    text = program_text(arts, {})
    check_program(text, views, reach, cell, [2, 1, 0])
    assert f"roll 180 deg, branch {BRANCHES[b]}," in text
    bad = {**arts, "tour": SimpleNamespace(order=np.array([2, 1, 0]), q=q + 0.1)}
    with pytest.raises(ValueError, match=r"tour.q\[0\] is not one of the IK branches of viewpoint 2"):
        program_text(bad, {})


def test_joint_csv_matches_the_program(plan):
    rows = joint_rows(plan)
    assert [r["kind"] for r in rows] == ["home", "viewpoint", "viewpoint", "viewpoint", "home"]
    prog = parse(program_text(plan, {}))
    for r in rows[1:-1]:
        got = np.array([float(r[f"j{j}_deg"]) for j in range(1, 7)])
        assert np.array_equal(got, prog["points"][f"v{r['viewpoint']}"])
    robot = puma560(qlim=plan["cell"].qlim, qd_max=plan["cell"].qd_max)
    q1 = plan["reach"].q[0]
    assert float(rows[1]["move_s_full_speed"]) == pytest.approx(
        float(robot.move_time(plan["cell"].q_home, q1)), abs=1e-3)
    text = write_joints(plan, {}).decode()
    assert text.splitlines()[0].startswith("step,kind,setup,viewpoint,patch,standoff_m,roll_deg,branch")
    assert len(text.splitlines()) == 6


def test_reach_records_for_plan_json(plan):
    recs = reach_records(plan)
    assert [r["reachable"] for r in recs] == [True, True, True, False]
    assert recs[3]["reason"] == "beyond reach" and recs[3]["q"] is None
    assert recs[0]["q"] == pytest.approx(np.degrees(plan["reach"].q[0]), abs=5e-4)
    assert recs[0]["cost"] == pytest.approx(1 / recs[0]["manipulability"], rel=1e-6)


def test_program_for_the_hood_parses_back():
    vc = pytest.importorskip("workbench.stages.view_cells")
    if not (ROOT / "sample_parts" / "hood.wrl").is_file():
        pytest.skip("sample parts missing")
    from workbench.pipeline import Pipeline
    from workbench.plugins import BUILTIN_MODULES, load_registry
    from workbench.setcover import solve_cover
    extra = [] if vc.__name__ in BUILTIN_MODULES else [("view_cells", vc)]
    pipe = Pipeline(load_registry(extra=extra), {"view": "view_cells"})
    pipe.open(ROOT / "sample_parts" / "hood.wrl")
    res = pipe.run(upto="view")
    mesh, views = res.artifacts["mesh"], res.artifacts["viewpoints"]
    cell = default_cell(mesh.vertices)
    reach = evaluate(views, cell)
    ok = np.flatnonzero(reach.reachable)
    cover = solve_cover(len(views.cell_patch), [views.cells[j] for j in ok], reach.cost[ok],
                        solver="greedy", time_limit=5.0)
    chosen = ok[cover.chosen]
    arts = {"viewpoints": views, "reach": reach, "cell": cell,
            "selection": Selection(chosen=chosen, method="cover", status=cover.status)}
    prog = check_program(program_text(arts, {}), views, reach, cell, list(chosen))
    assert len(prog["moves"]) == len(chosen) + 2


def two_setup_plan():
    """Setup 0 as in test_reach, setup 1 the part 2.3 m further along x with its own base and a
    turntable signal; viewpoints 0-2 are planned in setup 0, 3-4 in setup 1 (beyond reach in 0)."""
    one = make_cell()
    moved = Setup(transform(np.eye(3), [2.6, 0.0, 0.0]), one.setups[0].T_world_base, name="moved",
                  note="slide the part 2.3 m along x", signal=5)
    cell = dataclasses.replace(one, setups=(one.setups[0], moved))
    T0 = camera_poses_at(one, Q_GOOD)
    T1 = inverse(cell.T_base_part(1)) @ puma560(qlim=cell.qlim).fk_batch(Q_GOOD[:2]) @ cell.T_hand_camera
    views = views_from_camera_poses(np.concatenate([T0, T1]))
    reach = evaluate(views, cell)
    return {"viewpoints": views, "reach": reach, "cell": cell,
            "selection": Selection(chosen=np.array([3, 0, 4, 1, 2]), method="test", status="all")}


def test_two_setups_run_one_after_the_other_with_a_pause():
    plan = two_setup_plan()
    reach = plan["reach"]
    assert reach.setup.tolist() == [0, 0, 0, 1, 1]
    assert reach.stats["reachable_in_setup"] == [3, 2] and reach.stats["assigned_to_setup"] == [3, 2]
    text = program_text(plan, {})
    prog = check_program(text, plan["viewpoints"], reach, plan["cell"], [3, 0, 4, 1, 2])
    assert prog["moves"] == ["home", "v0", "v1", "v2", "home", "v3", "v4", "home"]
    assert prog["pauses"] == [1, 5]
    assert prog["messages"] == [(1, "Setup 1/2: setup 1 of cell.toml, then type PROCEED"),
                                (5, "Setup 2/2: slide the part 2.3 m along x, then type PROCEED")]
    assert (5, 5) in prog["triggers"] and (5, -5) in prog["triggers"]  # the setup's signal, at home
    assert "; setup 2/2 (moved): slide the part 2.3 m along x" in text
    rows = joint_rows(plan)
    assert [(r["kind"], r["setup"]) for r in rows] == [("home", ""), ("viewpoint", 0), ("viewpoint", 0),
                                                      ("viewpoint", 0), ("home", ""), ("viewpoint", 1),
                                                      ("viewpoint", 1), ("home", "")]
    assert [r["viewpoint"] for r in rows if r["kind"] == "viewpoint"] == [0, 1, 2, 3, 4]
    robot = puma560(qlim=plan["cell"].qlim, qd_max=plan["cell"].qd_max)
    assert float(rows[4]["move_s_full_speed"]) == pytest.approx(  # the last stop of setup 0 -> home
        float(robot.move_time(reach.q[2], plan["cell"].q_home)), abs=1e-3)
    assert [r["setup"] for r in reach_records(plan)] == [0, 0, 0, 1, 1]
