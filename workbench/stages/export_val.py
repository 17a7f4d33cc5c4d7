"""The robot program writers: VAL II (``program.v2``) and joint angles (``joints.csv``).

The program visits the chosen viewpoints in tour order (the ``tour`` artifact's ``order`` when a
route stage ran, else the selection's order) with joint-interpolated moves through precision
points: the joint angles of each viewpoint's IK branch, the tour's ``q`` when the route re-chose
branches to save joint travel (``route_joint``), else the reach stage's best-manipulability one
(:mod:`workbench.stages.reach`):

    .PROGRAM inspect()
    ; <header comments: part, cell, units, trigger>
        SET #home = #PPOINT(0.000, 45.000, -135.000, 0.000, -90.000, 0.000)
        SET #v12 = #PPOINT(...)                     one precision point per viewpoint
        SPEED 30 ALWAYS
        MOVE #home
    ; 1/34 viewpoint 12: patch 0, standoff 0.812 m, roll 0 deg, branch lun, w 0.0512
        MOVE #v12
        BREAK                                       wait until the arm is there
        DELAY 0.50                                  settle
        SIGNAL 1                                    camera trigger on ...
        DELAY 0.10
        SIGNAL -1                                   ... and off
        ...
        MOVE #home
    .END

With several setups in the cell (:mod:`workbench.cell`) the visits go setup after setup; before
each setup the arm goes home and the program tells the operator what to change and waits::

    ; setup 2/4 (turned 90 deg, far): part turned to 90 deg, file origin at (...) m
        MOVE #home                                  (the first setup starts at home already)
        BREAK
        SIGNAL 5                                    only if the setup has a signal (e.g. a
        DELAY 0.10                                  turntable's index input)
        SIGNAL -5
        TYPE "Setup 2/4: part turned to 90 deg, ..., then type PROCEED"
        PAUSE                                       resumes on PROCEED at the terminal

A one-setup cell's program has none of these lines. ``joints.csv`` puts a home row between
setups and a ``setup`` column (index into the cell's setups) on every viewpoint row.

Joint angles are degrees, J1..J6 of Corke's DH model, 3 decimals (0.001 deg moves the camera by
at most ~2e-5 m). Program name, speed, trigger signal and delays come from the cell's
``[program]`` table. A chosen viewpoint that is not reachable cannot be programmed: it is left
out with a comment saying why, and the header counts it. What is standard VAL II and what is
site-specific is in ``docs/val2.md``.

The ``reach`` list of ``plan.json`` is written by :mod:`workbench.stages.export_plan`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import __version__, hookimpl
from ..api import Writer
from ..robot import BRANCHES, robot_of


def visit_order(artifacts: dict) -> list[int]:
    """Viewpoint ids in visiting order: ``tour.order`` if a tour exists, else the selection,
    stably grouped setup after setup (by the reach stage's setup of each viewpoint)."""
    return [v for v, _, _ in _ordered(artifacts)]


def _ordered(artifacts: dict) -> list[tuple[int, int, int]]:
    """(viewpoint, setup, position in the tour or selection) of every visit, setup after setup."""
    tour = artifacts.get("tour")
    if tour is not None and getattr(tour, "order", None) is not None:
        order = [int(i) for i in tour.order]
    else:
        order = [int(i) for i in artifacts["selection"].chosen]
    setup = artifacts["reach"].setup
    return sorted(((v, max(int(setup[v]), 0), n) for n, v in enumerate(order)), key=lambda x: x[1])


@dataclass(frozen=True)
class Visit:
    """One programmed stop: viewpoint, setup, joint angles (6,) rad, camera roll, branch, manipulability."""

    viewpoint: int
    setup: int
    q: np.ndarray
    roll: float
    branch: int
    w: float


def visits(artifacts: dict) -> tuple[list[Visit], list[int]]:
    """(stops in order, chosen viewpoints left out as unreachable).

    Joint angles come from ``tour.q`` when the tour carries one row per visit (each row must be
    one of the reach stage's branches of that viewpoint, which gives its roll and branch), else
    from the reach stage's choice.
    """
    reach = artifacts["reach"]
    ordered = _ordered(artifacts)
    tour_q = getattr(artifacts.get("tour"), "q", None)
    use_tour = tour_q is not None and len(tour_q) == len(ordered) and len(ordered) > 0
    stops, skipped = [], []
    for i, s, n in ordered:
        if not reach.reachable[i]:
            skipped.append(i)
            continue
        if not use_tour:
            stops.append(Visit(i, s, reach.q[i], float(reach.roll[i]), int(reach.branch[i]),
                               float(reach.manipulability[i])))
            continue
        diff = np.abs(reach.branch_q[i] - tour_q[n]).max(axis=-1)  # (2, 8), NaN where none
        match = np.argwhere(np.nan_to_num(diff, nan=np.inf) < 1e-9)
        if not len(match):
            raise ValueError(f"tour.q[{n}] is not one of the IK branches of viewpoint {i}")
        r, b = match[0]
        stops.append(Visit(i, s, np.asarray(tour_q[n], np.float64), float(np.pi * r), int(b),
                           float(reach.branch_w[i, r, b])))
    return stops, skipped


def _deg(q) -> list[float]:
    return [round(math.degrees(float(v)), 3) + 0.0 for v in q]


def _point(values: list[float]) -> str:
    return "#PPOINT(" + ", ".join(f"{v:.3f}" for v in values) + ")"


def _setup_lines(cell, s: int, count: int, first: bool) -> list[str]:
    """Home (the program starts there), the operator's instruction and PAUSE before setup ``s``."""
    setup, prog = cell.setups[s], cell.program
    what = setup.note or setup.name or f"setup {s + 1} of cell.toml"
    lines = [f"; setup {s + 1}/{count}" + (f" ({setup.name})" if setup.name else "") + f": {what}"]
    lines += ["    BREAK"] if first else ["    MOVE #home", "    BREAK"]
    if setup.signal:
        lines += [f"    SIGNAL {setup.signal}", f"    DELAY {prog.pulse_s:.2f}", f"    SIGNAL -{setup.signal}"]
    return lines + [f'    TYPE "Setup {s + 1}/{count}: {what}, then type PROCEED"', "    PAUSE"]


def program_text(artifacts: dict, context: dict) -> str:
    """The VAL II program as text (see the module docstring)."""
    views, reach, cell = artifacts["viewpoints"], artifacts["reach"], artifacts["cell"]
    prog = cell.program
    ordered = _ordered(artifacts)
    stops, skipped = visits(artifacts)
    by_id = {v.viewpoint: v for v in stops}
    base = cell.setups[0].T_world_base[:3, 3]
    used = sorted({s for _, s, _ in ordered})
    paused = len(cell.setups) > 1
    lines = [
        f".PROGRAM {prog.name}()",
        f"; Inspection Workbench {__version__}: {context.get('part_path', '') or 'part'}",
        f"; {len(stops)} viewpoints in {'tour' if artifacts.get('tour') is not None else 'selection'} "
        f"order; {len(skipped)} chosen viewpoints not reachable, left out",
        f"; robot {cell.arm.name}, base at ({base[0]:.4f}, {base[1]:.4f}, {base[2]:.4f}) m on the table"
        + (f", cell {cell.source}" if cell.source else ", default cell"),
        "; precision points: joint angles J1..J6 in degrees (Corke's standard DH model)",
        f"; camera trigger: output {prog.signal}, {prog.pulse_s:.2f} s pulse after {prog.settle_s:.2f} s settle",
    ]
    if paused:
        lines.append(f"; {len(used)} of the cell's {len(cell.setups)} setups used; before each the arm goes "
                     "home and the program PAUSEs: make the change, then type PROCEED")
    lines.append(f"    SET #home = {_point(_deg(cell.q_home))}")
    lines += [f"    SET #v{v.viewpoint} = {_point(_deg(v.q))}" for v in stops]
    lines += [f"    SPEED {prog.speed:g} ALWAYS", "    MOVE #home"]
    current = None
    for n, (i, s, _) in enumerate(ordered, 1):
        if paused and s != current:
            lines += _setup_lines(cell, s, len(cell.setups), first=current is None)
            current = s
        head = f"; {n}/{len(ordered)} viewpoint {i}: patch {int(views.patch[i])}, standoff {views.standoffs[i]:.3f} m"
        if i not in by_id:
            lines.append(f"{head}; NOT REACHABLE ({reach.reasons[i]}), left out")
            continue
        v = by_id[i]
        lines += [
            f"{head}, roll {math.degrees(v.roll):.0f} deg, branch {BRANCHES[v.branch]}, w {v.w:.4f}",
            f"    MOVE #v{i}",
            "    BREAK",
            f"    DELAY {prog.settle_s:.2f}",
            f"    SIGNAL {prog.signal}",
            f"    DELAY {prog.pulse_s:.2f}",
            f"    SIGNAL -{prog.signal}",
        ]
    lines += ["    MOVE #home", ".END", ""]
    return "\n".join(lines)


def write_program(artifacts: dict, context: dict) -> bytes:
    return program_text(artifacts, context).encode("ascii", errors="replace")


def joint_rows(artifacts: dict) -> list[dict]:
    """Home, every reachable viewpoint in order with home between setups, home: joint angles and
    move times at full speed (from the previous row)."""
    views, cell = artifacts["viewpoints"], artifacts["cell"]
    robot = robot_of(cell)
    stops = visits(artifacts)[0]
    seq: list[Visit | None] = [None]
    for n, v in enumerate(stops):
        if n and v.setup != stops[n - 1].setup:
            seq.append(None)
        seq.append(v)
    seq.append(None)
    rows, prev = [], cell.q_home
    for n, v in enumerate(seq):
        q = cell.q_home if v is None else v.q
        rows.append({
            "step": n,
            "kind": "home" if v is None else "viewpoint",
            "setup": "" if v is None else v.setup,
            "viewpoint": "" if v is None else v.viewpoint,
            "patch": "" if v is None else int(views.patch[v.viewpoint]),
            "standoff_m": "" if v is None else f"{views.standoffs[v.viewpoint]:.6f}",
            "roll_deg": "" if v is None else f"{math.degrees(v.roll):.0f}",
            "branch": "" if v is None else BRANCHES[v.branch],
            "manipulability": "" if v is None else f"{v.w:.6f}",
            **{f"j{j + 1}_deg": f"{a:.3f}" for j, a in enumerate(_deg(q))},
            "move_s_full_speed": f"{float(robot.move_time(prev, q)):.3f}",
        })
        prev = q
    return rows


def write_joints(artifacts: dict, context: dict) -> bytes:
    rows = joint_rows(artifacts)
    lines = [",".join(rows[0])] + [",".join(str(v) for v in r.values()) for r in rows]
    return ("\n".join(lines) + "\n").encode()


REQUIRES = ("viewpoints", "selection", "reach", "cell")


@hookimpl
def workbench_register_writers(register):
    register(Writer(name="val2", filename="program.v2", write=write_program, requires=REQUIRES,
                    help="VAL II program for the PUMA 560: joint moves through the viewpoints, "
                         "camera trigger at each (see docs/val2.md)."))
    register(Writer(name="joints_csv", filename="joints.csv", write=write_joints, requires=REQUIRES,
                    help="Joint angles (degrees) of every stop in program order, with move times."))
