"""route_joint on a real part: the default flow up to the tour, then the CLI's program and joints.

The B-pillar is the quickest sample part to plan, with well over five selected viewpoints. Every
figure is recomputed here from the reach and cell artifacts: the joint travel time (setup by
setup: between two setups the robot goes home and nothing is timed), the branch dynamic
programme, forward kinematics of every stop.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from workbench.pipeline import Pipeline
from workbench.plugins import load_registry
from workbench.robot import robot_of
from workbench.transforms import inverse

from test_val2 import parse

ROOT = Path(__file__).resolve().parents[1]
PART = ROOT / "sample_parts" / "bpillar.wrl"


@pytest.fixture(scope="module")
def runs():
    """Artifacts of the default flow with route=route_joint, and with the default route_best."""
    pipe = Pipeline(load_registry())
    pipe.open(PART)
    best = pipe.run().artifacts
    pipe.choose("route", "route_joint")
    joint = pipe.run().artifacts
    return joint, best


def seconds(q: np.ndarray, qd_max: np.ndarray) -> np.ndarray:
    """(k-1,) move times along joint rows q (k, 6): max_j |dq_j| / qd_max_j."""
    return (np.abs(np.diff(q, axis=0)) / qd_max).max(axis=1)


def runs_of(tour) -> list[slice]:
    """The visits of each setup: the tour works setup after setup, with no move between two."""
    cuts = np.flatnonzero(np.diff(tour.setups)) + 1
    bounds = [0, *cuts.tolist(), len(tour.order)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def options_of(reach, i: int) -> np.ndarray:
    """(m, 6) the IK solutions a route may use at viewpoint i: within limits, w >= the minimum."""
    ok = reach.branch_within[i] & (np.nan_to_num(reach.branch_w[i]) >= reach.min_manipulability)
    return reach.branch_q[i][ok]


def best_branches(options: list[np.ndarray], qd_max: np.ndarray) -> float:
    """Least total move time over every branch sequence along a fixed order (Viterbi)."""
    total = np.zeros(len(options[0]))
    for prev, cur in zip(options[:-1], options[1:]):
        step = (np.abs(cur[None, :, :] - prev[:, None, :]) / qd_max).max(axis=2)
        total = (total[:, None] + step).min(axis=0)
    return float(total.min())


def order_time(tour, reach, qd_max, q=None) -> float:
    """Joint time of the tour's order setup by setup: along the joint rows ``q`` (k, 6), or with
    the branch programme when None."""
    total = 0.0
    for run in runs_of(tour):
        ids = tour.order[run]
        if q is None:
            total += best_branches([options_of(reach, i) for i in ids], qd_max)
        else:
            total += float(seconds(q[run], qd_max).sum())
    return total


def test_tour_visits_every_selected_viewpoint_once(runs):
    joint, _ = runs
    chosen, tour, reach = joint["selection"].chosen, joint["tour"], joint["reach"]
    assert len(chosen) >= 5 and reach.reachable[chosen].all()
    assert len(tour.order) == len(chosen) == len(set(tour.order.tolist()))
    assert sorted(tour.order.tolist()) == sorted(chosen.tolist())
    assert tour.cost == "joint" and tour.q.shape == (len(chosen), 6)
    assert tour.setups.tolist() == reach.setup[tour.order].tolist()
    assert (np.diff(tour.setups) >= 0).all()


def test_every_stop_is_within_limits_and_puts_the_camera_on_its_viewpoint(runs):
    joint, _ = runs
    tour, reach, cell, views = joint["tour"], joint["reach"], joint["cell"], joint["viewpoints"]
    robot = robot_of(cell)
    assert (tour.q >= cell.qlim[:, 0]).all() and (tour.q <= cell.qlim[:, 1]).all()
    for i, q, setup in zip(tour.order, tour.q, tour.setups):
        assert any(np.abs(q - o).max() < 1e-12 for o in options_of(reach, i))
        T_hand = robot.fk(q)
        # one of the two camera rolls about the optical axis (0, 180 deg)
        err = [np.abs(T_hand - reach.T_base_hand[i, r]).max() for r in range(2)]
        assert min(err) < 1e-9
        T_cam = inverse(cell.T_base_part(int(setup))) @ T_hand @ cell.T_hand_camera
        assert np.linalg.norm(T_cam[:3, 3] - views.positions[i]) < 1e-9
        assert np.dot(T_cam[:3, 2], views.directions[i]) > 1 - 1e-12


def test_joint_time_is_the_sum_of_segment_times_and_the_branch_optimum(runs):
    joint, _ = runs
    tour, reach, cell = joint["tour"], joint["reach"], joint["cell"]
    assert tour.joint_time == pytest.approx(order_time(tour, reach, cell.qd_max, tour.q), rel=1e-12)
    # the programme's optimum along this order, and never worse than the reach stage's branches
    assert tour.joint_time == pytest.approx(order_time(tour, reach, cell.qd_max), rel=1e-12)
    fixed = order_time(tour, reach, cell.qd_max, reach.q[tour.order])
    assert tour.joint_time <= fixed + 1e-12
    assert tour.stats["time_chosen_branches"] == pytest.approx(fixed, rel=1e-12)


def test_joint_route_beats_the_default_order_with_the_same_branch_choice(runs):
    """route_joint scores the default route's order with its branch programme among its starts."""
    joint, best = runs
    reach, cell = joint["reach"], joint["cell"]
    assert best["tour"].method.endswith("+improved") and np.isnan(best["tour"].joint_time)
    assert best["tour"].setups.tolist() == reach.setup[best["tour"].order].tolist()
    assert sorted(best["tour"].order.tolist()) == sorted(joint["tour"].order.tolist())
    default_order = order_time(best["tour"], reach, cell.qd_max)
    assert joint["tour"].joint_time <= default_order + 1e-12
    # its "spatial" start is the default route's order, setup by setup
    setups = joint["tour"].stats.get("by_setup", [joint["tour"].stats])
    assert sum(s["joint_candidates"]["spatial"] for s in setups) == pytest.approx(default_order, rel=1e-12)


def test_cli_program_and_joints_follow_the_tour(runs, tmp_path):
    joint, _ = runs
    tour = joint["tour"]
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "plan", str(PART), "--use", "route=route_joint",
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    plan = json.loads((out / "plan.json").read_text())
    assert plan["tour"]["order"] == tour.order.tolist()
    assert plan["tour"]["cost"] == "joint"
    assert plan["tour"]["joint_time"] == pytest.approx(tour.joint_time, rel=1e-6)

    prog = parse((out / "program.v2").read_text())
    visits = [m for m in prog["moves"] if m != "home"]
    assert visits == [f"v{i}" for i in tour.order]
    assert prog["moves"][0] == prog["moves"][-1] == "home"
    points = np.array([prog["points"][f"v{i}"] for i in tour.order])
    assert np.abs(points - np.degrees(tour.q)).max() <= 5e-4 + 1e-9  # 3 decimals

    with open(out / "joints.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    stops = [r for r in rows if r["kind"] == "viewpoint"]
    assert [int(r["viewpoint"]) for r in stops] == tour.order.tolist()
    assert [int(r["setup"]) for r in stops] == tour.setups.tolist()
    # home at both ends and between two setups
    assert sum(r["kind"] == "home" for r in rows) == len(runs_of(tour)) + 1
    angles = np.array([[float(r[f"j{j}_deg"]) for j in range(1, 7)] for r in stops])
    assert np.abs(angles - np.degrees(tour.q)).max() <= 5e-4 + 1e-9
    # moves from one viewpoint to the next, each rounded to 1 ms, add up to the tour's joint time
    moves = np.array([float(b["move_s_full_speed"]) for a, b in zip(rows[:-1], rows[1:])
                      if a["kind"] == b["kind"] == "viewpoint"])
    assert len(moves) == len(tour.order) - len(runs_of(tour))
    assert moves.sum() == pytest.approx(tour.joint_time, abs=5e-4 * len(moves) + 1e-9)
