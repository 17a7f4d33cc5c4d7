"""Route benchmarks (issue 7): TSPLIB ratios, the Table 4.1 reproduction, the floor-pan scale
case, collision statistics on the sample parts, and the targets, all measured in one run.

    .venv/bin/python bench/route.py            # everything (OLT up to 1002 points: ~10 min)
    .venv/bin/python bench/route.py --quick    # OLT only up to 300 points, without d1291

Targets checked at the end (printed with the measured ratios):
- the default route (route_best) within 1.03 x the optimum on every TSPLIB instance up to
  1002 cities (closed tours, TSPLIB distances);
- route_best on 500 random points in at most 1 s;
- TLT at least 5x faster than OLT at 800 points.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
for plugin in ("workbench-route-lkh", "workbench-route-pyvrp"):
    sys.path.insert(0, str(ROOT / "plugins" / plugin / "src"))

from workbench import tsp
from workbench.hoogeveen import hoogeveen_path
from workbench import route as route_tlt
from workbench.stages import route_local
from collision import collision_table  # bench/collision.py

TSPLIB = ROOT.parent / "shared" / "realdata" / "tsplib"
OPTIMA = {"ulysses22": 7013, "att48": 10628, "eil51": 426, "berlin52": 7542, "st70": 675, "pr76": 108159,
          "gr96": 55209, "kroA100": 21282, "ch150": 6528, "a280": 2579, "pr439": 107217, "pcb442": 50778,
          "rat783": 8806, "pr1002": 259045, "d1291": 50801, "fl1577": 22249}
BEST = {"cost": "euclidean"}


def timed(fn, *a, **kw):
    t = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t


def references():
    """The optional reference solvers that are importable: name -> tour(int matrix, n)."""
    refs = {}
    try:
        from workbench_route_lkh import lkh_tour
        refs["LKH"] = lambda c: lkh_tour(c.astype(np.int64), runs=10)
    except ImportError:
        pass
    try:
        from workbench_route_pyvrp import pyvrp_tour
        refs["PyVRP"] = lambda c: pyvrp_tour(c.astype(np.int64), seconds=max(2.0, len(c) / 100))
    except ImportError:
        pass
    return refs


def tsplib_table(olt_max: int, names: list[str]) -> list[tuple[str, int, float]]:
    refs = references()
    head = f"{'instance':10s} {'n':>5s} {'opt':>7s} {'TLT':>7s} {'OLT':>7s} {'best':>7s} {'t_best':>6s}" + \
        "".join(f" {r:>7s}" for r in refs)
    print("\nTSPLIB (closed tours, TSPLIB distance rules; ratio = length / optimum)\n" + head)
    rows = []
    for name in names:
        path = TSPLIB / f"{name}.tsp"
        if not path.exists():
            continue
        inst = tsp.read_tsplib(path)
        c = inst.matrix()
        pts = inst.coords if inst.edge_weight_type != "GEO" else None
        opt = OPTIMA[name]
        n = len(c)
        (tlt, _, _), _ = timed(route_tlt.two_level, c, inst.coords)
        cells = [tsp.tour_length(tlt, c) / opt]
        if n <= olt_max:
            olt = hoogeveen_path(c)
            cells.append(tsp.tour_length(olt, c) / opt)
        else:
            cells.append(float("nan"))
        (best, _, _, _), tb = timed(route_local.best_route, c, inst.coords,
                                    {"cost": "euclidean" if pts is not None else "geo"}, closed=True)
        r_best = tsp.tour_length(best, c) / opt
        cells.append(r_best)
        ref_cells = []
        for fn in refs.values():
            t = fn(c)
            ref_cells.append(tsp.tour_length(t, c) / opt)
        print(f"{name:10s} {n:5d} {opt:7d} " + " ".join(f"{v:7.4f}" for v in cells) + f" {tb:6.2f}"
              + "".join(f" {v:7.4f}" for v in ref_cells), flush=True)
        rows.append((name, n, r_best))
    return rows


def random_sets(seed: int = 0):
    rng = np.random.default_rng(seed)
    for n in (300, 400, 500, 800):
        yield f"random {n}", rng.random((n, 3)) * 3.0


def viewpoint_like(n: int, seed: int = 1) -> np.ndarray:
    """Clustered points shaped like viewpoints: grids over a few tilted patches at a standoff."""
    rng = np.random.default_rng(seed)
    pts = []
    while sum(len(p) for p in pts) < n:
        centre = rng.random(3) * [4.0, 2.0, 0.5]
        normal = rng.standard_normal(3)
        normal[2] = abs(normal[2]) + 1.0
        normal /= np.linalg.norm(normal)
        u = np.cross(normal, [1.0, 0, 0])
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        m = int(rng.integers(4, 9))
        g = (np.arange(m) - (m - 1) / 2) * 0.12
        a, b = np.meshgrid(g, g[: max(2, m // 2)])
        grid = centre + a.ravel()[:, None] * u + b.ravel()[:, None] * v + 0.9 * normal
        pts.append(grid + 0.005 * rng.standard_normal(grid.shape))
    return np.concatenate(pts)[:n]


def table_4_1(olt_max: int):
    print("\nTable 4.1 reproduction (lengths in m, times in s; OLT = Hoogeveen on all points, "
          "TLT = two-level, best = default route)")
    print(f"{'set':18s} {'n':>4s} {'initial':>9s} {'OLT':>8s} {'TLT':>8s} {'best':>8s} {'bound':>8s} "
          f"{'t_OLT':>7s} {'t_TLT':>6s} {'t_best':>6s} {'OLT/TLT t':>9s}")
    sets = list(random_sets()) + [(f"viewpoint-like {n}", viewpoint_like(n)) for n in (300, 500, 800)]
    out = {}
    for name, p in sets:
        c = tsp.euclidean_matrix(p)
        n = len(p)
        init = tsp.path_length(np.arange(n), c)
        (tlt, _, st), t_tlt = timed(route_tlt.two_level, c, p)
        if n <= olt_max:
            olt, t_olt = timed(hoogeveen_path, c)
            l_olt = tsp.path_length(olt, c)
        else:
            l_olt = t_olt = float("nan")
        (best, _, _, _), t_best = timed(route_local.best_route, c, p, BEST)
        l_tlt, l_best = tsp.path_length(tlt, c), tsp.path_length(best, c)
        assert l_tlt <= st["bound"] + 1e-9
        print(f"{name:18s} {n:4d} {init:9.1f} {l_olt:8.2f} {l_tlt:8.2f} {l_best:8.2f} {st['bound']:8.2f} "
              f"{t_olt:7.2f} {t_tlt:6.2f} {t_best:6.2f} {t_olt / t_tlt:9.1f}", flush=True)
        out[name] = {"t_olt": t_olt, "t_tlt": t_tlt, "t_best": t_best}
    return out


def floorpan_scale(olt_max: int):
    """About 510 viewpoints: the floor pan's viewpoints plus jittered copies of them."""
    from workbench.pipeline import Pipeline
    from workbench.plugins import load_registry

    print("\nFloor-pan scale case (dissertation: 510 viewpoints, initial 124.97 m, 46 groups, "
          "TLT 59.96 m in 17.35 s, OLT 45.26 m in 264.25 s)")
    pipe = Pipeline(load_registry())
    pipe.open(ROOT / "sample_parts" / "floorpan.wrl")
    res = pipe.run(upto="select")
    base = res.artifacts["viewpoints"].positions[res.artifacts["selection"].chosen]
    rng = np.random.default_rng(5)
    copies = [base] + [base + rng.normal(0.0, 0.08, base.shape) for _ in range(int(np.ceil(510 / len(base))) - 1)]
    pts = np.concatenate(copies)[:510]
    c = tsp.euclidean_matrix(pts)
    init = tsp.path_length(np.arange(len(pts)), c)
    (tlt, _, st), t_tlt = timed(route_tlt.two_level, c, pts)
    (best, _, _, _), t_best = timed(route_local.best_route, c, pts, BEST)
    line = (f"{len(pts)} points ({len(base)} floor-pan viewpoints + jittered copies, sigma 8 cm): initial "
            f"{init:.2f} m, {st['groups']} groups, TLT {tsp.path_length(tlt, c):.2f} m in {t_tlt:.2f} s "
            f"(bound {st['bound']:.2f}), best {tsp.path_length(best, c):.2f} m in {t_best:.2f} s")
    if len(pts) <= olt_max:
        olt, t_olt = timed(hoogeveen_path, c)
        line += f", OLT {tsp.path_length(olt, c):.2f} m in {t_olt:.2f} s"
    print(line, flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="OLT only up to 300 points, skip d1291")
    ap.add_argument("--fl1577", action="store_true", help="also fl1577 (LKH alone takes many minutes there)")
    ap.add_argument("--only", choices=("tsplib", "table", "collision", "floorpan"), help="run one section")
    args = ap.parse_args()
    olt_max = 300 if args.quick else 1002
    names = [n for n in OPTIMA if (n != "d1291" or not args.quick) and (n != "fl1577" or args.fl1577)]
    targets = []
    if args.only in (None, "tsplib"):
        rows = tsplib_table(olt_max, names)
        small = [r for r in rows if r[1] <= 1002]
        worst = max(small, key=lambda r: r[2]) if small else None
        if worst:
            targets.append((f"default route <= 1.03 x optimum on TSPLIB up to 1002 cities (worst {worst[0]} "
                            f"{worst[2]:.4f})", worst[2] <= 1.03))
    if args.only in (None, "table"):
        times = table_4_1(olt_max)
        t500 = times["random 500"]["t_best"]
        targets.append((f"500 points in at most 1 s (measured {t500:.2f} s)", t500 <= 1.0))
        r = times["random 800"]
        if np.isfinite(r["t_olt"]):
            targets.append((f"TLT >= 5x faster than OLT at 800 points (measured {r['t_olt'] / r['t_tlt']:.1f}x)",
                            r["t_olt"] / r["t_tlt"] >= 5))
    if args.only in (None, "floorpan"):
        floorpan_scale(olt_max)
    if args.only in (None, "collision"):
        print()
        collision_table()
    if targets:
        print("\nTargets")
        for text, ok in targets:
            print(f"  [{'met' if ok else 'MISSED'}] {text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
