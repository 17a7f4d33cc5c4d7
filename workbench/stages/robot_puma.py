"""The robot stage: a PUMA-type arm from a registered preset (seed 3.2.4).

Presets come from the ``workbench_register_robots`` hook: ``Preset(name, make)`` with
``make() -> workbench.model.Arm``. This module registers ``puma560`` (Corke's model, see
:mod:`workbench.robot`); a plugin may register any other arm of the PUMA family (6R, shoulder
offset, spherical wrist: :class:`~workbench.model.Arm` lists what the closed-form IK needs) and
choose it with ``robot.preset``. The cell stage takes the arm's joint limits, speeds and home
unless the cell file sets its own.
"""

from __future__ import annotations

from .. import hookimpl
from ..api import Preset, Stage
from ..errors import ParameterError
from ..model import Arm
from ..params import Param
from ..robot import puma560_arm

NAME = "robot_puma"

PARAMS = (Param("preset", "str", "puma560", help="Registered robot preset (a PUMA-type arm)."),)


def run(inputs, params, progress) -> Arm:
    presets = inputs["robots"]
    name = params["preset"]
    if name not in presets:
        raise ParameterError(f"unknown robot preset {name!r} (known: {', '.join(sorted(presets)) or 'none'})",
                             path="robot.preset")
    arm = presets[name].make()
    if not isinstance(arm, Arm):
        raise ParameterError(f"robot preset {name!r} made a {type(arm).__name__}, not a "
                             "workbench.model.Arm", path="robot.preset")
    try:
        arm.validate()
    except ValueError as exc:
        raise ParameterError(f"robot preset {name!r}: {exc}", path="robot.preset") from None
    progress(1, 1, arm.summary())
    return arm


@hookimpl
def workbench_register_robots(register):
    register(Preset(name="puma560", make=puma560_arm,
                    help="Unimation PUMA 560, Corke's DH model and limits (speeds assumed)"))


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="robot", name=NAME, run=run, requires=("robots",), params=PARAMS,
                   help="PUMA-type arm from a registered preset: DH rows, joint limits, speeds, home."))
