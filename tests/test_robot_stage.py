"""The robot stage: presets from the registry, a third party's arm through the whole flow."""

from __future__ import annotations

import numpy as np
import pytest

from workbench import hookimpl
from workbench.api import Preset, Progress
from workbench.cell import loads
from workbench.errors import ParameterError, InputError
from workbench.model import Arm
from workbench.pipeline import Pipeline
from workbench.plugins import load_registry
from workbench.robot import kinematics, puma560, puma560_arm
from workbench.stages import robot_puma
from workbench.transforms import inverse


def long_arm() -> Arm:
    """A PUMA-type arm with 0.6 m links instead of 0.43 m: reach 1.2 m from the shoulder."""
    base = puma560_arm()
    return Arm(name="puma-long", d=np.array([0.8, 0.0, 0.15, 0.6, 0.0, 0.0]),
               a=np.array([0.0, 0.6, 0.02, 0.0, 0.0, 0.0]), alpha=base.alpha.copy(), qlim=base.qlim.copy(),
               qd_max=base.qd_max.copy() / 2, q_home=base.q_home.copy(), description="test arm")


class LongArmPlugin:
    @hookimpl
    def workbench_register_robots(self, register):
        register(Preset(name="puma-long", make=long_arm, help="test"))
        register(Preset(name="not-puma", make=lambda: Arm(**{**long_arm().__dict__, "name": "not-puma",
                                                             "a": np.array([0.1, 0.6, 0.02, 0, 0, 0.0])})))
        register(Preset(name="no-arm", make=lambda: "a string"))


def run_stage(registry, preset):
    return robot_puma.run({"robots": registry.robots}, {"preset": preset}, Progress())


def test_the_builtin_preset_is_corkes_puma():
    reg = load_registry()
    assert set(reg.robots) == {"puma560"} and reg.robots["puma560"].plugin == "workbench.stages.robot_puma"
    arm = run_stage(reg, "puma560")
    arm.validate()
    assert arm.d[0] == pytest.approx(26.45 * 0.0254) and arm.a[1] == arm.d[3] == 0.4318
    q = np.radians([10, 50, -140, 5, -60, 20])
    assert np.abs(kinematics(arm).fk(q) - puma560().fk(q)).max() == 0.0
    with pytest.raises(ParameterError, match="unknown robot preset 'kuka'.*puma560") as err:
        run_stage(reg, "kuka")
    assert str(err.value).startswith("robot.preset")


def test_a_third_party_arm_is_checked():
    reg = load_registry(extra=[("long", LongArmPlugin())])
    assert not reg.problems and run_stage(reg, "puma-long").a[1] == 0.6
    with pytest.raises(ParameterError, match="not PUMA-type"):
        run_stage(reg, "not-puma")
    with pytest.raises(ParameterError, match="made a str"):
        run_stage(reg, "no-arm")


def test_a_third_party_arm_drives_cell_reach_and_program(three_surfaces):
    pipe = Pipeline(load_registry(extra=[("long", LongArmPlugin())]))
    pipe.open(three_surfaces)
    pipe.set("robot.preset", "puma-long")
    a = pipe.run(upto="reach").artifacts
    cell, reach, views = a["cell"], a["reach"], a["viewpoints"]
    assert a["robot"].name == cell.arm.name == "puma-long"
    assert np.array_equal(cell.qd_max, long_arm().qd_max)  # the arm's speeds, no cell file
    robot = kinematics(cell.arm, cell.qlim)
    ok = np.flatnonzero(reach.reachable)
    assert len(ok)
    for i in ok:  # the long arm's forward kinematics puts the camera on the viewpoint
        T_cam = inverse(cell.T_base_part(int(reach.setup[i]))) @ robot.fk(reach.q[i]) @ cell.T_hand_camera
        assert np.linalg.norm(T_cam[:3, 3] - views.positions[i]) < 1e-9
    # the fingerprint follows the preset: back to the PUMA 560 re-runs robot, cell and reach
    pipe.set("robot.preset", "puma560")
    r = pipe.run(upto="reach")
    assert {k: r.records[k].status for k in ("view", "robot", "cell", "reach")} == {
        "view": "cached", "robot": "done", "cell": "done", "reach": "done"}


def test_a_cell_file_must_be_for_the_stage_arm():
    text = ("robot = \"puma560\"\n[T_world_part]\nxyz = [0, 0, 0]\nrpy_deg = [0, 0, 0]\n[T_world_base]\n"
            "xyz = [0, -0.5, 0]\nrpy_deg = [0, 0, 90]\n[T_hand_camera]\nxyz = [0, 0, 0.15]\nrpy_deg = [0, 0, 0]\n")
    with pytest.raises(InputError, match="for robot 'puma560', but the robot stage provides 'puma-long'"):
        loads(text, "c.toml", long_arm())
    cell = loads(text.replace('robot = "puma560"\n', ""), "c.toml", long_arm())
    assert cell.arm.name == "puma-long"
    assert np.allclose(cell.qd_max, long_arm().qd_max, rtol=1e-14, atol=0)  # via degrees
