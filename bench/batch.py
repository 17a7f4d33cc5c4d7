"""Batch benchmarks (issue 10): speed-up of a 2-worker LocalCluster over serial in-process runs,
and the per-task overhead of the Dask batch on tiny tasks.

    .venv/bin/python bench/batch.py            # 4 sample parts x theta_th 30,45 (8 full plans)
    .venv/bin/python bench/batch.py --quick    # 2 sample parts x theta_th 30,45

Speed-up: the same runs, (a) one after another in this process through
:func:`workbench.batch.execute` with the plugins already loaded, (b) through
:func:`workbench.batch.run_batch` on a LocalCluster of 2 single-threaded worker processes,
timed without the cluster's start-up and with warm workers (the start-up and the first task of
a worker, which imports the stages, are reported on their own).

Overhead: N tiny runs (a 3-quad part, read only): t_serial per task in-process, and the
2-worker wall time T; per-task overhead = 2 T / N - t_serial (scheduling, transfer, the
client's fingerprint check and the row bookkeeping, per worker slot); the client-side share is
the time of a re-run in which every run is reused.

The machine may be shared: the load average and each run's own wall time (serial vs on the
cluster) are printed, since two workers on two cores only help while the cores are free.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workbench import batch

PARTS = ("hood.wrl", "fender.wrl", "bpillar.wrl", "floorpan.wrl")
TINY = """#VRML V2.0 utf8
Shape { geometry IndexedFaceSet { coord Coordinate { point [0 0 0, 0.2 0 0, 0.2 0.2 0, 0 0.2 0] }
  coordIndex [0 1 2 3 -1] } }
Shape { geometry IndexedFaceSet { coord Coordinate { point [0.2 0 0, 0.4 0 0.04, 0.4 0.2 0.04, 0.2 0.2 0] }
  coordIndex [0 1 2 3 -1] } }
"""


def _spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i % 7
    return total


def machine_ceiling(tasks: int = 4, n: int = 3_000_000) -> float:
    """Speed-up of 2 processes over 1 on a pure-Python CPU loop: what this machine gives two
    independent single-threaded jobs right now (1.0 if the second core is busy elsewhere)."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_spin, [1000, 1000]))  # start both processes first
        t0 = time.perf_counter()
        for _ in range(tasks):
            _spin(n)
        t_one = time.perf_counter() - t0
        t0 = time.perf_counter()
        list(pool.map(_spin, [n] * tasks))
        t_two = time.perf_counter() - t0
    return t_one / t_two


def serial(runs: list[batch.Run], out: Path) -> tuple[float, list[dict]]:
    t0 = time.perf_counter()
    rows = [batch.execute(run, str(out)) for run in runs]
    return time.perf_counter() - t0, rows


def on_cluster(client, runs: list[batch.Run], out: Path) -> tuple[float, list[dict]]:
    t0 = time.perf_counter()
    result = batch.run_batch(runs, out, client=client)
    return time.perf_counter() - t0, result.rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two parts instead of four")
    ap.add_argument("--tiny", type=int, default=60, metavar="N", help="tiny tasks for the overhead (default 60)")
    args = ap.parse_args()
    os.environ.setdefault("WORKBENCH_PLUGINS", "none")
    parts = [str(ROOT / "sample_parts" / p) for p in PARTS[: 2 if args.quick else 4]]
    grid = {"merge.theta_th": [30.0, 45.0]}
    runs = batch.plan_runs(parts, grid)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    ceiling = machine_ceiling()
    print(f"machine ceiling: 2 processes of a pure-Python loop run {ceiling:.2f}x faster than 1")

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "tiny.wrl").write_text(TINY)
        tiny_runs = batch.plan_runs([str(tmp / "tiny.wrl")],  # distinct settings: distinct runs
                                    {"adjacency.threshold": [1e-6 * (i + 1) for i in range(args.tiny)]},
                                    upto="read")
        warm = batch.plan_runs([str(tmp / "tiny.wrl")], {"verify.density": [1000.0, 1001.0]})  # full plans
        serial(warm[:1], tmp / "warm-serial")  # this process imports every stage, as a warm worker has
        t_serial, rows_serial = serial(runs, tmp / "serial")
        t_tiny_serial, _ = serial(tiny_runs, tmp / "tiny-serial")

        t0 = time.perf_counter()
        with batch.connect(workers=2) as client:
            t_start = time.perf_counter() - t0
            t_warm, _ = on_cluster(client, warm, tmp / "warm")  # each worker imports every stage
            t_batch, rows_batch = on_cluster(client, runs, tmp / "batch")
            t_tiny, _ = on_cluster(client, tiny_runs, tmp / "tiny-batch")
            t_reuse, rows_reuse = on_cluster(client, tiny_runs, tmp / "tiny-batch")  # all reused: client side only

    same = [(r["patches"], r["viewpoints"], r["coverage_percent"]) for r in rows_serial] == \
           [(r["patches"], r["viewpoints"], r["coverage_percent"]) for r in rows_batch]
    ok = sum(r["status"] == "ok" for r in rows_batch)
    print(f"\nspeed-up: {len(runs)} full plans ({len(parts)} parts x theta_th 30, 45), {ok} ok, "
          f"results identical to serial: {'yes' if same else 'NO'}")
    print(f"  serial in-process          {t_serial:8.2f} s")
    print(f"  LocalCluster, 2 workers    {t_batch:8.2f} s   speed-up {t_serial / t_batch:.2f}x "
          f"({t_serial / t_batch / ceiling:.0%} of the machine ceiling {ceiling:.2f}x)")
    print(f"  cluster start              {t_start:8.2f} s   (+ first tasks, worker imports: {t_warm:.2f} s)")
    print(f"  with start and warm-up     {t_start + t_warm + t_batch:8.2f} s   speed-up "
          f"{t_serial / (t_start + t_warm + t_batch):.2f}x")
    per_task = t_tiny_serial / len(tiny_runs)
    overhead = 2 * t_tiny / len(tiny_runs) - per_task
    print(f"\noverhead: {len(tiny_runs)} tiny tasks (3-quad part, read only)")
    print(f"  serial in-process          {t_tiny_serial:8.2f} s   {per_task * 1e3:.1f} ms per task")
    print(f"  LocalCluster, 2 workers    {t_tiny:8.2f} s   {t_tiny / len(tiny_runs) * 1e3:.1f} ms per task")
    print(f"  per-task overhead          {overhead * 1e3:8.1f} ms   (2 T / N - t_serial)")
    print(f"  of which client-side       {t_reuse / len(tiny_runs) * 1e3:8.1f} ms   (configure, digest, "
          f"fingerprint, manifest check: the re-run, {sum(r['reused'] for r in rows_reuse)} reused)")
    print(f"load average {os.getloadavg()[0]:.2f} at the end; CPU work per run: serial "
          f"{sum(r['seconds'] for r in rows_serial) / len(runs):.2f} s, on the cluster "
          f"{sum(r['seconds'] for r in rows_batch) / len(runs):.2f} s (more = cores shared with other load)")
    return 0 if same and ok == len(runs) else 1


if __name__ == "__main__":
    sys.exit(main())
