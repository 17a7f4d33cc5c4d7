"""Minimum viewpoint set by set covering / partitioning (dissertation 3.1.4, 3.2.3).

One global model over all patches: the rows are the surface cells ``range(len(cell_patch))``
of a cell-based view stage, the columns its candidates, ``a_ij = 1`` when candidate ``j``
covers cell ``i`` (``Viewpoints.cells[j]``). See :mod:`workbench.setcover` for the solvers,
time limit, status honesty and the greedy fallback.

Cells that no candidate covers cannot be covered by any selection: they are reported per patch
(``stats["uncovered_cells_by_patch"]``) with a warning, and the model is solved for the rest.

Kinematics (3.2): with ``reachable_only`` (the default) candidates the robot cannot reach leave
the model, so a cell only unreachable candidates cover is reported like an uncoverable one.
``weight=kinematic`` is the weighted set cover of eq. 3.14, cost ``1 / w`` with ``w`` the best
manipulability of the candidate (from the reach stage); ``weight=unit`` asks for the fewest
viewpoints. With several setups in the cell each candidate comes with the setup where its ``w`` is
best, which is the cover over every reachable (setup, candidate) pair: copies of a candidate in
other setups cover the same cells at a higher cost.
"""

from __future__ import annotations

import numpy as np

from .. import hookimpl
from ..api import Stage
from ..errors import InputError
from ..model import Reach, Selection, Viewpoints
from ..params import Param
from ..setcover import solve_cover

NAME = "select_cover"

PARAMS = (
    Param("mode", "choice", "cover", choices=("cover", "partition"),
          help="cover: every cell seen at least once; partition: exactly once (may be infeasible)."),
    Param("solver", "choice", "cbc", choices=("cbc", "highs", "greedy"),
          help="ILP solver (CBC or HiGHS), or Chvatal's greedy heuristic with its bound."),
    Param("time_limit", "float", 30.0, unit="s", min=0.1, max=3600.0,
          help="Solver time limit; after it the best solution found is used, with its gap."),
    Param("weight", "choice", "kinematic", choices=("unit", "kinematic"),
          help="unit: fewest viewpoints; kinematic: least total 1/manipulability (eq. 3.14)."),
    Param("reachable_only", "bool", True,
          help="Leave out candidates the robot cannot reach (reach stage)."),
)


def _columns(views: Viewpoints) -> tuple[int, list[np.ndarray]]:
    """(number of cells, per candidate its cell ids); InputError for a planner without cells."""
    n_cells = len(views.cell_patch)
    if len(views) and not views.cells:
        raise InputError(f"select_cover needs candidates with surface cells, but the view stage "
                         f"{views.method or '?'!r} provides none; choose a cell-based view stage "
                         "(--use view=view_cells)", path=NAME)
    columns = [np.asarray(c, np.int64).ravel() for c in views.cells]
    for j, c in enumerate(columns):
        bad = c[(c < 0) | (c >= n_cells)]
        if len(bad):
            raise InputError(f"candidate {j} covers cell {int(bad[0])}, outside the {n_cells} "
                             "cells of viewpoints.cell_patch", path=NAME)
    return n_cells, columns


def run(inputs, params, progress) -> Selection:
    views: Viewpoints = inputs["viewpoints"]
    reach: Reach = inputs["reach"]
    n_cells, columns = _columns(views)
    if params["reachable_only"] or params["weight"] == "kinematic":
        keep = np.flatnonzero(reach.reachable)
    else:
        keep = np.arange(len(views))
    if params["weight"] == "kinematic" and not params["reachable_only"]:
        raise InputError("weight=kinematic has no cost for unreachable candidates; "
                         "use reachable_only=true or weight=unit", path=f"{NAME}.reachable_only")
    costs = reach.cost[keep] if params["weight"] == "kinematic" else None
    result = solve_cover(n_cells, [columns[j] for j in keep], costs, mode=params["mode"],
                         solver=params["solver"], time_limit=params["time_limit"], progress=progress)
    chosen = keep[result.chosen].astype(np.int64)
    if result.status == "infeasible":
        raise InputError("no set of candidates covers every cell exactly once (set partitioning "
                         "is infeasible); use select.mode=cover", path=f"{NAME}.mode")

    by_patch: dict[int, list[int]] = {}
    for cell in result.uncovered_rows:
        by_patch.setdefault(int(views.cell_patch[cell]), []).append(int(cell))
    if by_patch:
        patches = ", ".join(f"{p} ({len(c)})" for p, c in sorted(by_patch.items()))
        reasons = {d.get("cell"): d.get("reason") for d in views.stats.get("uncovered_cells", ())
                   if isinstance(d, dict)}
        first = int(result.uncovered_rows[0])
        why = f"; cell {first}: {reasons[first]}" if reasons.get(first) else ""
        progress.warn(f"{len(result.uncovered_rows)} of {n_cells} cells no candidate covers, "
                      f"left out of the selection; by patch (cells): {patches}{why}")
    if result.status == "feasible":
        progress.warn(f"{result.solver}: not proven optimal within {params['time_limit']:g} s "
                      f"(objective {result.objective:g}, bound {result.bound:g}, gap {result.gap:.2%})")
    elif result.status == "greedy" and params["solver"] != "greedy":
        progress.warn(f"{result.message}; gap {result.gap:.2%}")

    stats = {
        "rows": n_cells,
        "rows_uncovered": len(result.uncovered_rows),
        "columns": len(keep),
        "columns_unreachable": len(columns) - len(keep),
        "nonzeros": int(sum(len(columns[j]) for j in keep)),
        "weight": params["weight"],
        "time_limit": params["time_limit"],
        "seconds": result.seconds,
        "message": result.message,
        "uncovered_cells_by_patch": by_patch,
    }
    if len(chosen) and reach.setup[chosen].max() > 0:
        stats["chosen_by_setup"] = np.bincount(np.maximum(reach.setup[chosen], 0)).tolist()
    return Selection(chosen=chosen, method=params["mode"], status=result.status,
                     objective=result.objective, bound=result.bound, gap=result.gap,
                     solver=result.solver, stats=stats)


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="select", name=NAME, run=run, requires=("viewpoints", "reach"), params=PARAMS,
                   help="Fewest viewpoints covering every surface cell (ILP set cover, one model "
                        "over all patches; needs view=view_cells)."))
