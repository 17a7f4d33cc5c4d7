"""Reachability and kinematic cost of every candidate viewpoint (seed 3.2.4-3.2.6, eq. 3.14).

For viewpoint ``i``, setup ``s`` of the cell and camera roll ``r`` in {0, 180 deg} about the
optical axis (the image turns upside down, what it covers does not change), the hand pose is

    T_base_hand = inv(T_world_base(s)) T_world_part(s) T_part_camera(i) Rz(r) inv(T_hand_camera).

All ``2 S k`` poses go through one vectorised call of :meth:`workbench.robot.Robot.ik` (eight
closed-form branches each, verified by forward kinematics, filtered by the cell's joint limits;
``q_ref`` is the cell's home pose, which fixes joint 4 at a wrist singularity and the
representative of joint 6). When the camera sits on the hand's approach axis, as in the
default cell, the 180 deg roll only turns joint 6 by pi, and those ``S k`` poses are derived
instead (:meth:`~workbench.robot.Robot.half_turned`). The setup is the one with the largest
``|det J|`` of any branch (vectorised, :meth:`~workbench.robot.Robot.manipulability_batch`,
which equals Yoshikawa's ``w = sqrt(det(J J^T))`` to rounding; ties to :data:`TIE_DIGITS`: the
first setup); in it the viewpoint keeps the roll and branch with the largest ``w`` (ties: the
first), whose ``w`` is then taken from pinocchio's Jacobian, and its cost is ``1 / w``
(eq. 3.14). So a set cover over the candidates picks, for each, its best setup: the same
optimum as a cover over every reachable (setup, candidate) pair, whose copies of a candidate
cover the same cells. A viewpoint whose best ``w`` is below
``min_manipulability`` (default 1e-3, i.e. the dissertation's display cost 1000 for "no IK") is
not reachable: near a singularity the arm cannot follow small corrections.

The Reach artifact keeps every branch of the chosen setup (``branch_q``, ``branch_within``,
``branch_w``) so that a route stage may pick another branch to save joint travel, and per
unreachable viewpoint the reason: the first of ``beyond reach``, ``inside shoulder offset``,
``joint limits`` or ``singular`` that holds for both rolls in every setup.
"""

from __future__ import annotations

import time

import numpy as np

from .. import hookimpl
from ..api import Stage
from ..model import Cell, Reach, Viewpoints
from ..params import Param
from ..robot import BRANCHES, camera_on_approach_axis, robot_of
from ..transforms import roll_matrix

NAME = "reach"
ROLLS = (0.0, np.pi)
TIE_DIGITS = 12
"""Manipulabilities equal to this many decimals tie; the first setup, roll and branch wins, so
rounding noise does not pick between a wrist flip and its twin."""

PARAMS = (
    Param("min_manipulability", "float", 1e-3, min=0.0, max=1.0,
          help="Viewpoints whose best manipulability sqrt(det(J J^T)) is below this are "
               "unreachable (near a singularity); their cost 1/w would exceed its inverse."),
    Param("rolls", "choice", "both", choices=("both", "0"),
          help="Try the camera rolled 0 and 180 deg about its axis (both), or only as planned (0)."),
)


def evaluate(views: Viewpoints, cell: Cell, min_manipulability: float = 1e-3, rolls=ROLLS,
             progress=None) -> Reach:
    """The :class:`Reach` of every viewpoint; see the module docstring."""
    t0 = time.perf_counter()
    robot = robot_of(cell)
    k, S = len(views), len(cell.setups)
    T_part_camera = views.T_part_cameras()[:, None] @ np.stack([roll_matrix(r) for r in ROLLS])  # (k, 2, 4, 4)
    T_base_hand = np.stack([cell.T_base_hand(T_part_camera, s) for s in range(S)], axis=1)  # (k, S, 2, 4, 4)
    active = np.array([r in rolls for r in ROLLS])
    sol, w_batch = robot.ik_memo_rolls(T_base_hand.reshape(-1, 2, 4, 4), cell.q_home,
                                       camera_on_approach_axis(cell.T_hand_camera))
    q_all = sol.q.reshape(k, S, 2, 8, 6)
    within = sol.within.reshape(k, S, 2, 8) & active[None, None, :, None]
    # the setup and branch from the vectorised |det J|, then pinocchio's w for the chosen branch
    w_all = np.where(within, w_batch.reshape(k, S, 2, 8), 0.0)
    rows = np.arange(k)
    setup_i = np.round(w_all.reshape(k, S, 16).max(axis=2), TIE_DIGITS).argmax(axis=1)
    within_s = within[rows, setup_i]
    q_s = q_all[rows, setup_i]
    w = np.where(within_s, w_all[rows, setup_i], np.nan)
    score = np.where(within_s, np.nan_to_num(w, nan=-1.0), -1.0).reshape(k, 16)
    best = np.round(score, TIE_DIGITS).argmax(axis=1)
    best_w = np.maximum(score[rows, best], 0.0)
    roll_i, branch = best // 8, best % 8
    q_best = q_s.reshape(k, 16, 6)[rows, best]
    has = best_w > 0.0
    best_w[has] = robot.manipulability(q_best[has])  # the chosen branch's w from pinocchio's Jacobian
    if progress is not None:
        progress(1, 1, "manipulability")
    reachable = (best_w > 0.0) & (best_w >= min_manipulability)
    q = np.where(reachable[:, None], q_best, np.nan)
    cost = np.full(k, np.inf)
    cost[reachable] = 1.0 / best_w[reachable]

    why = sol.reason.reshape(k, S, 2)[:, :, active].reshape(k, -1)
    reasons = []
    for i in range(k):
        if reachable[i]:
            reasons.append("")
        elif within[i].any():
            reasons.append("singular")
        else:
            reasons.append(next((r for r in ("joint limits", "inside shoulder offset", "beyond reach")
                                 if (why[i] == r).all()), "joint limits"))
    counts = {r: reasons.count(r) for r in sorted(set(reasons)) if r}
    w_in = w_all.reshape(k, S, 16).max(axis=2)
    reachable_in = (w_in > 0.0) & (w_in >= min_manipulability)
    stats = {
        "candidates": k,
        "reachable": int(reachable.sum()),
        "unreachable_by_reason": counts,
        "roll_180": int((reachable & (roll_i == 1)).sum()),
        "branches": {BRANCHES[b]: int((reachable & (branch == b)).sum()) for b in range(8)},
        "wrist_singular_viewpoints": int(sol.singular.reshape(k, S * 16).any(axis=1).sum()),
        "seconds": time.perf_counter() - t0,
    }
    if S > 1:
        stats["setups"] = S
        stats["reachable_in_setup"] = [int(reachable_in[:, s].sum()) for s in range(S)]
        stats["assigned_to_setup"] = [int((reachable & (setup_i == s)).sum()) for s in range(S)]
    stats.update(coverage_of(views, reachable))
    return Reach(reachable=reachable, setup=np.where(reachable, setup_i, -1).astype(np.int64), q=q,
                 branch=np.where(reachable, branch, -1).astype(np.int64),
                 roll=np.where(reachable, np.array(ROLLS)[roll_i], np.nan), manipulability=best_w,
                 cost=cost, T_base_hand=T_base_hand[rows, setup_i], branch_q=q_s,
                 branch_within=within_s, branch_w=w, reasons=tuple(reasons),
                 min_manipulability=min_manipulability, stats=stats)


def coverage_of(views: Viewpoints, reachable: np.ndarray) -> dict:
    """What the reachable candidates can cover: cells and patches (cell-based candidates only).

    A patch counts as reached when every one of its non-empty cells is covered by some
    reachable candidate; ``uncoverable_cells_by_patch`` lists the cells no reachable one covers
    (cells no candidate at all covers included).
    """
    if not views.cells or not len(views.cell_patch):
        patches = np.unique(views.patch)
        hit = np.unique(views.patch[reachable])
        return {"patches_with_reachable_viewpoint": int(len(hit)), "patches": int(len(patches))}
    covered = np.zeros(len(views.cell_patch), bool)
    for j in np.flatnonzero(reachable):
        covered[views.cells[j]] = True
    patches = np.unique(views.cell_patch)
    missing = {int(p): np.flatnonzero(~covered & (views.cell_patch == p)).tolist()
               for p in patches if (~covered & (views.cell_patch == p)).any()}
    return {
        "cells": int(len(covered)),
        "cells_reachable": int(covered.sum()),
        "patches": int(len(patches)),
        "patches_reached": int(len(patches) - len(missing)),
        "uncoverable_cells_by_patch": missing,
    }


def run(inputs, params, progress) -> Reach:
    views: Viewpoints = inputs["viewpoints"]
    cell: Cell = inputs["cell"]
    rolls = ROLLS if params["rolls"] == "both" else ROLLS[:1]
    reach = evaluate(views, cell, params["min_manipulability"], rolls, progress)
    s = reach.stats
    progress(1, 1, reach.summary())
    if len(views) and not reach.reachable.any():
        progress.warn(f"no viewpoint is reachable in cell {cell.name or cell.source or 'defaults'} "
                      f"({', '.join(f'{r}: {c}' for r, c in s['unreachable_by_reason'].items())}); "
                      "move the robot base or the part (cell.file)")
    elif s.get("uncoverable_cells_by_patch"):
        missing = s["uncoverable_cells_by_patch"]
        progress.warn(f"{s['cells'] - s['cells_reachable']} of {s['cells']} cells are covered by no "
                      f"reachable viewpoint; by patch (cells): "
                      + ", ".join(f"{p} ({len(c)})" for p, c in sorted(missing.items())))
    return reach


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="reach", name=NAME, run=run, requires=("viewpoints", "cell"), params=PARAMS,
                   help="Inverse kinematics of every viewpoint (every setup, 8 branches, 2 camera rolls), "
                        "best manipulability, cost 1/w."))
