"""Benchmark: PUMA 560 inverse kinematics and the reach stage, against Robotics Toolbox for Python.

1. IK solves per second on random poses: ours (all 8 branches of a pose in one vectorised call,
   FK-verified and limit-filtered) against rtb's ``Puma560.ikine_a`` (one branch per call, so a
   pose's 8 branches are 8 calls), in the same run.
2. For every sample part: the cell-based candidates (``view_cells``), the time to choose the
   default cell's setups, the reach evaluation time for all candidates (every setup x 2 rolls x
   8 branches, manipulability from pinocchio), the time rtb's ``ikine_a`` takes for the same
   poses, and what the default cell reaches: candidates, cells, patches fully reached (every
   cell covered by some reachable candidate), area; also for one setup (``max_setups = 1``,
   the greedy choice's first pick) for comparison.
3. The analogue of the dissertation's Tables 3.2 and 3.3 per part: the viewpoints a set cover
   chooses with the kinematic cost ``1 / w`` (eq. 3.14, reachable candidates only) and without it
   (unit costs, every candidate, as the dissertation's "no constraint" run), each chosen
   viewpoint's cost, and the sum ``z``. Both cover the cells that reachable candidates can cover;
   an unreachable viewpoint shows the dissertation's display cost 1000.

    python bench/robot.py [--parts sample_parts/hood.wrl ...] [--poses 2000] [--solver cbc]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workbench.cell import default_cell  # noqa: E402
from workbench.robot import BRANCHES, puma560  # noqa: E402
from workbench.setcover import solve_cover  # noqa: E402
from workbench.stages.reach import evaluate  # noqa: E402

UNREACHABLE_COST = 1000.0
"""The dissertation's display cost for a viewpoint without inverse kinematics (Table 3.2)."""


def ik_rates(n_poses: int) -> dict:
    import roboticstoolbox as rtb

    robot = puma560()
    p560 = rtb.models.DH.Puma560()
    rng = np.random.default_rng(0)
    T = robot.fk_batch(rng.uniform(robot.qlim[:, 0], robot.qlim[:, 1], (n_poses, 6)))
    t0 = time.perf_counter()
    sol = robot.ik(T)
    ours = time.perf_counter() - t0
    m = min(n_poses, 250)
    t0 = time.perf_counter()
    for Ti in T[:m]:
        for label in BRANCHES:
            p560.ikine_a(Ti, config=label)
    theirs = (time.perf_counter() - t0) * n_poses / m
    return {"poses": n_poses, "ours_s": ours, "rtb_s": theirs, "solved": int(sol.solved.sum())}


def reached(reach, views, patches) -> tuple[int, int, float]:
    """(patches fully reached, patches, reached area fraction) from the reach stage's statistics."""
    s = reach.stats
    missing = s["uncoverable_cells_by_patch"]
    total = sum(p.area for p in patches.patches)
    area = sum(p.area * (1 - len(missing.get(p.id, [])) / max(int((views.cell_patch == p.id).sum()), 1))
               for p in patches.patches) / total
    return s["patches_reached"], s["patches"], area


def part_report(path: str, solver: str) -> None:
    from workbench.pipeline import Pipeline
    from workbench.plugins import BUILTIN_MODULES, load_registry
    from workbench.stages import view_cells

    extra = [] if view_cells.__name__ in BUILTIN_MODULES else [("view_cells", view_cells)]
    pipe = Pipeline(load_registry(extra=extra), {"view": "view_cells"})
    pipe.open(path)
    res = pipe.run(upto="view")
    mesh, patches, views = res.artifacts["mesh"], res.artifacts["patches"], res.artifacts["viewpoints"]
    single = evaluate(views, default_cell(mesh.vertices, views=views, max_setups=1))
    t0 = time.perf_counter()
    cell = default_cell(mesh.vertices, views=views)
    t_cell = time.perf_counter() - t0
    t0 = time.perf_counter()
    reach = evaluate(views, cell)
    t_reach = time.perf_counter() - t0
    n_setups = len(cell.setups)
    T_all = np.stack([cell.T_base_hand(views.T_part_cameras()[:, None], s) for s in range(n_setups)], axis=1)
    rtb_s = rtb_reach_seconds(T_all)

    s = reach.stats
    full, n_patches, area = reached(reach, views, patches)
    full_1, _, area_1 = reached(single, views, patches)
    print(f"\n## {Path(path).name}: {len(views)} candidates, {s['cells']} cells, {n_patches} patches; "
          f"{n_setups} setups chosen in {t_cell:.3f} s (gains {cell.stats['gains']} cells + bonus)")
    poses = 2 * n_setups * len(views)
    print(f"reach: {t_reach:.3f} s for {poses} poses x 8 branches ({poses / t_reach:,.0f} poses/s); rtb "
          f"ikine_a on the same poses x 8 configs: {rtb_s:.1f} s ({rtb_s / t_reach:.0f} x)")
    print(f"reached: candidates {s['reachable']}/{len(views)} ({s['reachable'] / len(views):.0%}), "
          f"cells {s['cells_reachable']}/{s['cells']} ({s['cells_reachable'] / s['cells']:.0%}), "
          f"patches fully {full}/{n_patches} ({full / n_patches:.0%}), area {area:.1%}; per setup "
          f"{s.get('assigned_to_setup', [s['reachable']])}; unreachable: {s['unreachable_by_reason']}")
    print(f"one setup (max_setups = 1, the greedy first pick): patches fully {full_1}/{n_patches} ({full_1 / n_patches:.0%}), area {area_1:.1%}")

    coverable = np.zeros(len(views.cell_patch), bool)
    for j in np.flatnonzero(reach.reachable):
        coverable[views.cells[j]] = True
    rows = np.flatnonzero(coverable)
    remap = -np.ones(len(coverable), np.int64)
    remap[rows] = np.arange(len(rows))
    ok = np.flatnonzero(reach.reachable)
    columns_ok = [remap[views.cells[j]][remap[views.cells[j]] >= 0] for j in ok]
    columns_all = [remap[c][remap[c] >= 0] for c in views.cells]
    weighted = solve_cover(len(rows), columns_ok, reach.cost[ok], solver=solver, time_limit=30.0)
    unit = solve_cover(len(rows), columns_all, None, solver=solver, time_limit=30.0)
    for label, chosen, status in (("Constraint", ok[weighted.chosen], weighted.status),
                                  ("No constraint", unit.chosen, unit.status)):
        costs = np.where(reach.reachable[chosen], reach.cost[chosen], UNREACHABLE_COST)
        order = np.argsort(costs, kind="stable") if label == "Constraint" else np.arange(len(chosen))
        shown = ", ".join(f"{c:.2f}" if c < UNREACHABLE_COST else "1000.0" for c in costs[order])
        print(f"{label:13s} ({status}, {len(chosen)} viewpoints, "
              f"{int((~reach.reachable[chosen]).sum())} unreachable): z = {costs.sum():.2f}; costs: {shown}")


def rtb_reach_seconds(T_base_hand: np.ndarray, sample: int = 200) -> float:
    """rtb's ikine_a time for every pose x 8 configurations, extrapolated from ``sample`` poses."""
    import roboticstoolbox as rtb

    p560 = rtb.models.DH.Puma560()
    poses = T_base_hand.reshape(-1, 4, 4)
    pick = poses[np.linspace(0, len(poses) - 1, min(sample, len(poses))).astype(int)]
    t0 = time.perf_counter()
    for Ti in pick:
        for label in BRANCHES:
            p560.ikine_a(Ti, config=label)
    return (time.perf_counter() - t0) * len(poses) / len(pick)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="*", default=[str(ROOT / "sample_parts" / f"{n}.wrl")
                                                   for n in ("hood", "bpillar", "fender", "floorpan")])
    ap.add_argument("--poses", type=int, default=2000)
    ap.add_argument("--solver", default="cbc", choices=("cbc", "highs", "greedy"))
    args = ap.parse_args()
    r = ik_rates(args.poses)
    print(f"# IK, {r['poses']} random poses, all 8 branches each ({r['solved']} branch solutions)")
    print(f"ours (vectorised, FK-verified, limit-filtered): {r['ours_s']:.3f} s = "
          f"{r['poses'] / r['ours_s']:,.0f} poses/s = {8 * r['poses'] / r['ours_s']:,.0f} branch solves/s")
    print(f"rtb ikine_a (one config per call): {r['rtb_s']:.2f} s = {8 * r['poses'] / r['rtb_s']:,.0f} "
          f"branch solves/s; ours is {r['rtb_s'] / r['ours_s']:.0f} x faster")
    for part in args.parts:
        part_report(part, args.solver)


if __name__ == "__main__":
    main()
