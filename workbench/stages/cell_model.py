"""The cell stage: the work cell from a TOML file, or setups chosen for the part's candidates.

``cell.file`` names a cell file (format in :mod:`workbench.cell`); empty means built-in
defaults (:func:`workbench.cell.default_cell`: up to ``max_setups`` setups of the part in front
of a floor-mounted robot, chosen greedily by how many surface cells the candidate viewpoints the
robot reaches in each would add). The arm, and the joint limits, speeds and home a file does not
set, come from the robot stage. The ``cell_toml`` writer saves the cell in use as ``cell.toml``,
a starting point for a file of one's own.

The stage's cache fingerprint holds the file *name*, not its content: after editing the file,
change the parameter (or re-open the part) to read it again.
"""

from __future__ import annotations

from pathlib import Path

from .. import hookimpl
from ..api import Stage, Writer
from ..cell import MAX_SETUPS, Cell, default_cell, dumps, load
from ..model import Mesh
from ..params import Param

NAME = "work_cell"

PARAMS = (
    Param("file", "str", "", help="Work-cell TOML file (part pose or setups, robot base, hand-camera "
                                  "transform, joint limits); empty: defaults chosen for the part."),
    Param("max_setups", "int", MAX_SETUPS, min=1, max=16,
          help="Most setups (part re-fixtured or turned between them) of a default cell; 1: a single "
               "placement. Ignored with a cell file."),
)


def run(inputs, params, progress) -> Cell:
    mesh: Mesh = inputs["mesh"]
    path = params["file"].strip()
    if path:
        cell = load(path, inputs["robot"])
    else:
        progress(0, 1, "choosing setups")
        cell = default_cell(mesh.vertices, name=Path(mesh.source).stem if mesh.source else "",
                            arm=inputs["robot"], views=inputs["viewpoints"], max_setups=params["max_setups"])
    progress(1, 1, cell.summary())
    return cell


def write_cell(artifacts, context) -> bytes:
    return dumps(artifacts["cell"]).encode()


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="cell", name=NAME, run=run, requires=("mesh", "robot", "viewpoints"), params=PARAMS,
                   help="Work cell: part setups on the table, robot base, camera on the hand, limits."))


@hookimpl
def workbench_register_writers(register):
    register(Writer(name="cell_toml", filename="cell.toml", write=write_cell, requires=("cell",),
                    help="The work cell in use (TOML), to edit and pass back as cell.file."))
