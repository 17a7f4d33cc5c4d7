"""Collision statistics of the default flow's tours on the sample parts (issue 7, 4).

    .venv/bin/python bench/collision.py              # hood, fender, bpillar, floorpan
    .venv/bin/python bench/collision.py hood.wrl     # some of sample_parts/
    .venv/bin/python bench/collision.py --use view=view_recursive --use select=select_all

Every part is planned with the default flow (or with the ``--use`` choices) (view_cells, reach, select_cover, route_best with
collision-aware costs, margin 0.05 m), then the route stage alone re-runs with
``route.check_clearance=true``, which measures every final segment's distance to the part.

Columns, per part:

- stops, setups, segments: viewpoints on the tour, the part placements they are taken in, and
  the moves between two viewpoints of one setup (k - setups: between setups the robot goes
  home while the part is re-fixtured);
- pairs blocked: straight segments among the viewpoint pairs of each setup that cross the
  safety shell (summed over setups);
- blocked: tour segments whose straight line crosses the shell;
- detoured: blocked segments that follow a roadmap detour instead;
- flagged: segments with no safe detour (or a stop inside the margin): not to be taken unchecked;
- added m: length the detours add to their straight segments (flagged ones excluded);
- straight m, tour m: sum of straight segment lengths, and the tour's length with detours;
- min clear m, flagged*: the least measured distance of any segment (detours included) to the
  part, and the flagged count once segments closer than margin / 2 are flagged too.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workbench.pipeline import Pipeline  # noqa: E402
from workbench.plugins import load_registry  # noqa: E402

PARTS = ("hood", "fender", "bpillar", "floorpan")
HEADER = (f"{'part':10s} {'stops':>5s} {'setups':>6s} {'segments':>8s} {'pairs blocked':>15s} {'blocked':>7s} "
          f"{'detoured':>8s} {'flagged':>7s} {'added m':>8s} {'straight m':>10s} {'tour m':>7s} "
          f"{'min clear m':>11s} {'flagged*':>8s} {'route s':>7s}")


def tour_figures(tour, positions: np.ndarray) -> dict:
    """Counts and lengths of a Tour; ``positions : (n, 3)`` of every viewpoint.

    Between two setups the robot goes home while the part is re-fixtured: no travel segment.
    """
    p = positions[tour.order]
    moves = tour.setups[:-1] == tour.setups[1:] if len(tour.setups) else np.ones(max(len(p) - 1, 0), bool)
    straight = np.linalg.norm(np.diff(p, axis=0), axis=1)[moves]
    blocked, flagged = tour.blocked[moves], tour.flagged[moves]
    has_path = np.array([len(w) > 0 for w in tour.waypoints], bool)[moves]
    detoured = blocked & ~flagged & has_path
    return {
        "stops": len(tour.order),
        "setups": len(np.unique(tour.setups)) if len(tour.setups) else 1,
        "segments": len(straight),
        "pairs": tour.stats.get("pairs", 0),
        "blocked_pairs": tour.stats.get("blocked_pairs", 0),
        "blocked": int(blocked.sum()),
        "detoured": int(detoured.sum()),
        "flagged": int(flagged.sum()),
        "added": float((tour.segment_lengths[moves][detoured] - straight[detoured]).sum()),
        "straight": float(straight.sum()),
        "length": float(tour.length),
    }


def part_row(path: Path, use: dict[str, str]) -> dict:
    """Figures of the flow (default but for ``use``: kind -> implementation) on one part, plus
    the clearance-checked re-run of its route."""
    pipe = Pipeline(load_registry())
    for kind, name in use.items():
        pipe.choose(kind, name)
    pipe.open(path)
    res = pipe.run()
    arts = res.artifacts
    row = tour_figures(arts["tour"], arts["viewpoints"].positions)
    row["route_s"] = res.records["route"].seconds
    pipe.set("route.check_clearance", "true")
    checked = pipe.run().artifacts["tour"]
    row["min_clearance"] = checked.stats.get("min_clearance", float("nan"))
    row["flagged_checked"] = int(checked.flagged.sum())
    return row


def line(name: str, r: dict) -> str:
    pairs = f"{r['blocked_pairs']}/{r['pairs']}"
    return (f"{name:10s} {r['stops']:5d} {r['setups']:6d} {r['segments']:8d} {pairs:>15s} {r['blocked']:7d} {r['detoured']:8d} "
            f"{r['flagged']:7d} {r['added']:8.3f} {r['straight']:10.3f} {r['length']:7.3f} "
            f"{r['min_clearance']:11.3f} {r['flagged_checked']:8d} {r['route_s']:7.2f}")


def collision_table(names=PARTS, use: dict[str, str] | None = None) -> dict[str, dict]:
    """Print the table for ``sample_parts/<name>.wrl``; returns the figures by part."""
    use = use or {}
    flow = ", ".join(f"{k}={v}" for k, v in use.items()) or "default flow"
    print(f"Collision statistics: {flow}, collision-aware route costs (margin 0.05 m)")
    print(HEADER)
    rows = {}
    for name in names:
        path = ROOT / "sample_parts" / f"{name}.wrl"
        if not path.is_file():
            print(f"{name:10s} missing: {path.relative_to(ROOT)}")
            continue
        rows[name] = part_row(path, use)
        print(line(name, rows[name]), flush=True)
    if rows:
        seg = sum(r["segments"] for r in rows.values())
        blocked = sum(r["blocked"] for r in rows.values())
        flagged = sum(r["flagged"] for r in rows.values())
        added = sum(r["added"] for r in rows.values())
        straight = sum(r["straight"] for r in rows.values())
        print(f"all parts: {blocked} of {seg} segments blocked ({100 * blocked / max(seg, 1):.1f} %), "
              f"{flagged} flagged; detours add {added:.3f} m to {straight:.3f} m of straight travel "
              f"({100 * added / max(straight, 1e-12):.1f} %)")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", help="sample part names (default: all four)")
    ap.add_argument("--use", action="append", default=[], metavar="KIND=NAME",
                    help="another implementation of a stage kind, as in workbench plan")
    args = ap.parse_args()
    bad = [u for u in args.use if "=" not in u]
    if bad:
        ap.error(f"--use {bad[0]}: expected KIND=NAME")
    t0 = time.perf_counter()
    collision_table([Path(p).name.split(".")[0] for p in args.parts] or PARTS,
                    dict(u.split("=", 1) for u in args.use))
    print(f"({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
