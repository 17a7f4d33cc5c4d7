"""Terminal workbench benchmarks (issue 5), printed with their targets.

1. 3-D view redraw (render + half-block cells) of a ~5k-triangle part at the view size of an
   80x24 and a 120x40 terminal. Target: at most 50 ms.
2. Re-plan after a theta_th change on the B-pillar, measured through the app with its default
   debounce: from the change, made on a settled screen, to the end of the first screen refresh
   after the run (the results painted; upstream stages cached). Target: at most 1 s for every
   change.
3. Key-to-screen latency while a long stage runs: on large.wrl.gz (158k triangles), during
   the verify of a re-plan, press an orbit key in the 3-D view and time from the press until
   the view has finished the new picture (``View3D.drawn_at``; the compositor writes it to
   the terminal in the same refresh). Pilot's ``press`` itself only returns once the app is
   idle, which a busy worker delays, so its return time is not the latency.

Run: ``.venv/bin/python bench/tui.py`` (``--quick`` skips the large part).
"""

from __future__ import annotations

import asyncio
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("WORKBENCH_PLUGINS", "none")

from workbench.tui.app import WorkbenchApp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PARTS = ROOT / "sample_parts"
REDRAW_TARGET_MS = 50.0
REPLAN_TARGET_S = 1.0


async def _ready(app: WorkbenchApp, pilot) -> None:
    assert await app.wait_idle(600), "the first run did not finish"
    await pilot.pause()


async def bench_redraw(part: Path, size: tuple[int, int], repeats: int = 15) -> tuple[tuple[int, int], int, float, float]:
    """((cols, rows) of the view, triangles, median ms, max ms) of fresh redraws."""
    app = WorkbenchApp(str(part), freeze_times=True, debounce=0.0)
    async with app.run_test(size=size) as pilot:
        await _ready(app, pilot)
        view = app.view
        cols, rows = view.size.width, view.size.height
        times = []
        for i in range(repeats):
            view.camera = view.camera.orbit(15.0, 0.0)
            t0 = time.perf_counter()
            view.redraw(cols, rows)
            times.append((time.perf_counter() - t0) * 1e3)
        return (cols, rows), len(view.scene.faces), statistics.median(times), max(times)


REPLAN_VALUES = (30.0, 35.0, 40.0, 25.0, 50.0)
"""theta_th values set in turn, from the default 45 deg."""


def _paint_log(app: WorkbenchApp) -> list[tuple[int, float]]:
    """(runs finished when it began, end time) of each screen refresh from now on."""
    log: list[tuple[int, float]] = []
    screen = app.screen
    refresh = screen._compositor_refresh

    def logged() -> None:
        runs = app.runs_finished
        refresh()
        log.append((runs, time.perf_counter()))

    screen._compositor_refresh = logged
    return log


async def bench_replan(values=REPLAN_VALUES) -> tuple[list[float], list[float], dict]:
    """Seconds from a theta_th change to the end of the first screen refresh after the run (the
    results painted), and the stage seconds."""
    app = WorkbenchApp(str(PARTS / "bpillar.wrl"))
    async with app.run_test(size=(120, 40)) as pilot:
        await _ready(app, pilot)
        before = dict(app.pipeline.calls)
        painted = _paint_log(app)
        wall, stages = [], []
        for value in values:
            await pilot.pause()
            runs = app.runs_finished
            t0 = time.perf_counter()
            assert app.set_param("merge.theta_th", str(value)) is None
            assert await app.wait_idle(60)
            while not any(r > runs for r, _ in painted):
                await asyncio.sleep(0.001)
            wall.append(next(t for r, t in painted if r > runs) - t0)
            stages.append(sum(r.seconds for r in app.result.records.values() if r.status == "done"))
        reran = {k: app.pipeline.calls[k] - before[k] for k in before}
        return wall, stages, reran


async def _press_latency(app: WorkbenchApp, pilot) -> float:
    frames = app.view.frames
    t0 = time.perf_counter()
    await pilot.press("left")  # returns once the app is idle, later than the picture when busy
    while app.view.frames == frames:
        await asyncio.sleep(0.001)
    return app.view.drawn_at - t0


async def bench_key_latency(samples: int = 10) -> tuple[list[float], list[float], str, int]:
    """Seconds from an orbit key press to the new picture: idle, then while a long stage runs.

    After the first run the part is on screen; a theta_th change then re-plans merge, view
    and verify (about 20 s on this part), and the keys are pressed during verify.
    """
    app = WorkbenchApp(str(PARTS / "large.wrl.gz"), debounce=0.0)
    async with app.run_test(size=(120, 40)) as pilot:
        await _ready(app, pilot)
        app.view.focus()
        await pilot.pause()
        idle = [await _press_latency(app, pilot) for _ in range(5)]
        assert app.set_param("merge.theta_th", "30") is None
        deadline = time.monotonic() + 300
        while app.stage_rows()["verify"][1] != "running" and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        busy = []
        for _ in range(samples):
            if app.stage_rows()["verify"][1] != "running":
                break
            busy.append(await _press_latency(app, pilot))
            await asyncio.sleep(0.2)
        still = app.stage_rows()["verify"][1]
        faces = len(app.view.scene.faces)
        app.action_cancel()
        await app.wait_idle(60)
        return idle, busy, still, faces


def main() -> int:
    quick = "--quick" in sys.argv
    print("3-D view redraw (render + half-block cells)")
    for part in ("hood.wrl", "floorpan.wrl"):
        for size in ((80, 24), (120, 40)):
            (cols, rows), tris, med, worst = asyncio.run(bench_redraw(PARTS / part, size))
            ok = "ok" if med <= REDRAW_TARGET_MS else "OVER"
            print(f"  {part:<13} {tris:>6} triangles, terminal {size[0]}x{size[1]}, view {cols}x{rows} cells "
                  f"({cols}x{2 * rows} px): median {med:5.1f} ms, max {worst:5.1f} ms "
                  f"(target <= {REDRAW_TARGET_MS:.0f} ms: {ok})")

    wall, stages, reran = asyncio.run(bench_replan())
    med = statistics.median(wall)
    ok = "ok" if max(wall) <= REPLAN_TARGET_S else "OVER"  # the target holds for every change
    print("re-plan after a theta_th change, bpillar.wrl, through the app")
    print(f"  change -> results on screen: median {med:.3f} s, max {max(wall):.3f} s over {len(wall)} changes "
          f"(target <= {REPLAN_TARGET_S:.0f} s: {ok})")
    print("  per change: " + ", ".join(f"{v:g} deg {w:.3f} s" for v, w in zip(REPLAN_VALUES, wall)))
    print(f"  of which stage time: median {statistics.median(stages):.3f} s; "
          f"stage executions per kind: {reran}")

    if not quick:
        idle, busy, still, faces = asyncio.run(bench_key_latency())
        print(f"key-to-screen latency, large.wrl.gz (157652 triangles, drawn from {faces})")
        ms = [x * 1e3 for x in idle]
        print(f"  idle:          orbit key -> new picture: median {statistics.median(ms):4.0f} ms, "
              f"max {max(ms):4.0f} ms over {len(ms)} presses")
        if busy:
            ms = [x * 1e3 for x in busy]
            print(f"  during verify: orbit key -> new picture: median {statistics.median(ms):4.0f} ms, "
                  f"max {max(ms):4.0f} ms over {len(ms)} presses (verify {still} after the last)")
        else:
            print("  verify finished before a key could be pressed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
