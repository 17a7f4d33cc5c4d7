"""The ``plan.json`` and ``run.json`` writers (schema ``workbench.plan/1``, DESIGN.md 4).

Lengths in metres, angles in degrees, positions in the part frame. Keys of
stages that did not run are left out.

``plan.json`` is a pure function of the part and the parameters, so a ``--script``
replay and an interactive export write the same bytes. Wall-clock figures (stage
timings, rates) would break that, so they go to ``run.json`` beside it; this is the one
place we depart from DESIGN.md, which lists ``timings`` in the plan.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .. import __version__, hookimpl
from ..api import Writer
from ..robot import BRANCHES

SCHEMA = "workbench.plan/1"


def _r(x: float, nd: int = 9) -> float:
    return round(float(x), nd)


def _num(x: float):
    return None if x is None or not math.isfinite(x) else _r(x)


def _matrix(T) -> list[list[float]]:
    return [[_r(v) for v in row] for row in T]


VOLATILE = frozenset({"seconds", "viewpoints_per_second", "rays_per_second"})
"""Stats keys that depend on the machine's speed: kept out of plan.json."""


def _plain(obj):
    """JSON-safe copy of a stats dict (numpy scalars and arrays become numbers and lists)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _plain(obj.tolist())
    if isinstance(obj, float):
        return _num(obj)
    return obj


def plan_dict(artifacts: dict, context: dict) -> dict:
    """The plan as plain data."""
    mesh = artifacts["mesh"]
    out: dict = {
        "schema": SCHEMA,
        "workbench": __version__,
        "part": {
            "path": context.get("part_path", mesh.source),
            "digest": context.get("part_digest", ""),
            "units": mesh.units,
            "triangles": int(len(mesh.faces)),
            "vertices": int(len(mesh.vertices)),
            "extent": [_r(v) for v in mesh.extent],
        },
        "parameters": context.get("parameters", {}),
        "stages": context.get("stages", {}),
    }
    surfaces = artifacts.get("surfaces")
    if surfaces is not None:
        out["part"]["surfaces"] = int(surfaces.count)
        out["part"]["surface_method"] = surfaces.method
    adjacency = artifacts.get("adjacency")
    if adjacency is not None:
        out["adjacency"] = {"pairs": int(len(adjacency.pairs)), "border_edges": int(adjacency.border_edges),
                            "threshold": adjacency.threshold}
    patches = artifacts.get("patches")
    if patches is not None:
        out["patches"] = [
            {
                "id": p.id,
                "faces": [int(f) for f in p.faces],
                "surfaces": [int(s) for s in p.surfaces],
                "normal": [_r(v) for v in p.normal],
                "area": _r(p.area, 12),
                "theta_mda": _r(math.degrees(p.theta_mda), 9),
            }
            for p in patches.patches
        ]
        out["merge"] = {"theta_th": _r(math.degrees(patches.theta_th)), "merges": patches.merges}
    sensor = artifacts.get("sensor")
    if sensor is not None:
        out["sensor"] = {k: (_r(v, 12) if isinstance(v, float) else v) for k, v in sensor.as_dict().items()}
    views = artifacts.get("viewpoints")
    if views is not None:
        out["viewpoints"] = [
            {
                "id": i,
                "patch": int(views.patch[i]),
                "position": [_r(v) for v in views.positions[i]],
                "direction": [_r(v) for v in views.directions[i]],
                "up": [_r(v) for v in views.ups[i]],
                "standoff": _r(views.standoffs[i]),
                "bound_by": views.bound_by[i],
                "faces": [int(f) for f in views.faces[i]],
                **({"cells": [int(c) for c in views.cells[i]]} if views.cells else {}),
            }
            for i in range(len(views))
        ]
        out["planning"] = {
            "method": views.method,
            "uncovered": [{"face": int(f), "reason": r}
                          for f, r in zip(views.uncovered_faces, views.uncovered_reasons)],
            "stats": _plain(views.stats),
        }
    selection = artifacts.get("selection")
    if selection is not None:
        out["selection"] = {
            "viewpoints": [int(i) for i in selection.chosen],
            "method": selection.method,
            "solver": selection.solver,
            "status": selection.status,
            "objective": _num(selection.objective),
            "bound": _num(selection.bound),
            "gap": _num(selection.gap),
        }
    if "reach" in artifacts:
        out["reach"] = reach_records(artifacts)
    cell = artifacts.get("cell")
    if cell is not None:
        out["cell"] = {"source": cell.source, "robot": cell.arm.name,
                       "T_hand_camera": _matrix(cell.T_hand_camera),
                       "setups": [{"name": s.name, "note": s.note, "signal": s.signal,
                                   "T_world_part": _matrix(s.T_world_part),
                                   "T_world_base": _matrix(s.T_world_base)} for s in cell.setups]}
    tour = artifacts.get("tour")
    if tour is not None:
        out["tour"] = {
            "order": [int(v) for v in tour.order],
            "length": _r(tour.length),
            "euclidean_length": _r(tour.euclidean_length),
            "method": tour.method,
            "cost": tour.cost,
            "bound": _num(tour.bound),
            "detours": int(tour.blocked.sum()),
            "flagged": [int(i) for i in tour.flagged.nonzero()[0]],
            "joint_time": _num(tour.joint_time),
            "setups": [int(v) for v in tour.setups] if len(tour.setups) else [0] * len(tour.order),
        }
    coverage = artifacts.get("coverage")
    if coverage is not None:
        out["coverage"] = {
            "area_percent": _r(coverage.area_percent, 6),
            "patch_percent": [_r(v, 6) for v in coverage.patch_percent],
            "samples": int(coverage.samples),
            "rays": int(coverage.rays),
            "uncovered": [{"face": int(f), "reason": r}
                          for f, r in zip(coverage.uncovered_faces, coverage.uncovered_reasons)],
            "stats": _plain(coverage.stats),
        }
    if context.get("warnings"):
        out["warnings"] = list(context["warnings"])
    return out


def run_dict(artifacts: dict, context: dict) -> dict:
    """How the run went: timings, stage states, machine-dependent rates."""
    stats = {}
    for name in ("patches", "viewpoints", "selection", "coverage"):
        art = artifacts.get(name)
        if art is not None and getattr(art, "stats", None):
            stats[name] = {k: _num(v) if isinstance(v, float) else v
                           for k, v in art.stats.items() if k in VOLATILE}
    return {
        "schema": "workbench.run/1",
        "workbench": __version__,
        "timings": {k: _r(v, 6) for k, v in context.get("timings", {}).items()},
        "stages": context.get("stages", {}),
        "plugins": context.get("plugins", {}),
        "rates": stats,
    }


def reach_records(artifacts: dict) -> list[dict]:
    """plan.json ``reach``: per viewpoint reachable, setup, q (degrees), branch, roll, manipulability, cost."""
    reach = artifacts["reach"]
    out = []
    for i in range(len(reach)):
        ok = bool(reach.reachable[i])
        out.append({
            "viewpoint": i,
            "reachable": ok,
            "setup": int(reach.setup[i]) if ok else None,
            "q": [round(math.degrees(float(v)), 3) + 0.0 for v in reach.q[i]] if ok else None,
            "branch": BRANCHES[reach.branch[i]] if ok else None,
            "roll": round(math.degrees(reach.roll[i])) if ok else None,
            "manipulability": round(float(reach.manipulability[i]), 9),
            "cost": round(float(reach.cost[i]), 9) if ok else None,
            "branches_within_limits": int(np.count_nonzero(reach.branch_within[i])),
            **({} if ok else {"reason": reach.reasons[i]}),
        })
    return out




def write_plan(artifacts: dict, context: dict) -> bytes:
    return (json.dumps(plan_dict(artifacts, context), indent=1) + "\n").encode()


def write_run(artifacts: dict, context: dict) -> bytes:
    return (json.dumps(run_dict(artifacts, context), indent=1) + "\n").encode()


@hookimpl
def workbench_register_writers(register):
    register(Writer(name="plan_json", filename="plan.json", write=write_plan, requires=("mesh",),
                    help="The plan: part, parameters, patches, viewpoints, coverage (JSON)."))
    register(Writer(name="run_json", filename="run.json", write=write_run, requires=("mesh",),
                    help="Timings and rates of the run (machine-dependent, JSON)."))
