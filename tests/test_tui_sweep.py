"""Pilot test of the sweep screen: palette, a 2-point grid on a LocalCluster, sorting, loading a row."""

from __future__ import annotations

import asyncio
import csv
import time

import pytest

pytest.importorskip("textual")
pytest.importorskip("distributed")

from textual.widgets import DataTable, Select  # noqa: E402

from workbench.params import Param  # noqa: E402
from workbench.tui.app import WorkbenchApp  # noqa: E402
from workbench.tui.paramspanel import WorkbenchInput  # noqa: E402
from workbench.tui.sorting import sort_key  # noqa: E402
from workbench.tui.sweep import SweepScreen, grid_values  # noqa: E402

from partdata import THREE_SURFACES  # noqa: E402


def test_grid_values_centre_step_count_and_range():
    theta = Param("theta_th", "float", 45.0, min=0.001, max=90.0)
    assert grid_values(theta, 45.0, 5.0, 3) == [40.0, 45.0, 50.0]
    assert grid_values(theta, 45.0, 5.0, 2) == [45.0, 50.0]
    assert grid_values(theta, 80.0, 15.0, 3) == [65.0, 80.0, 90.0]  # clipped to the max
    assert grid_values(theta, 0.001, 1.0, 3) == [0.001, 1.001]  # clipped low end merges with the centre
    n = Param("n", "int", 10, min=1, max=100)
    assert grid_values(n, 10, 2.6, 3) == [7, 10, 13]
    assert sorted(["10", "", "9.5", "failed: x", "ok"], key=sort_key) == ["9.5", "10", "failed: x", "ok", ""]


async def _wait(pilot, condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.1)
    await pilot.pause()


def test_sweep_from_palette_sort_and_load(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "three.wrl").write_text(THREE_SURFACES)
    asyncio.run(_drive())


async def _drive():
    app = WorkbenchApp("three.wrl", freeze_times=True, cursor_blink=False, debounce=0.05)
    async with app.run_test(size=(100, 30)) as pilot:
        assert await app.wait_idle(60)
        assert app.set_param("merge.theta_th", "5") is None  # the centre of the grid
        assert await app.wait_idle(60)
        await pilot.press("ctrl+p")
        await pilot.pause()
        await pilot.press(*"sweep param")
        await pilot.pause(0.3)
        await pilot.press("enter")
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, SweepScreen)
        assert screen.query_one("#sweep-param1", Select).value == "merge.theta_th"
        screen.query_one("#sweep-step1", WorkbenchInput).value = "25"
        screen.query_one("#sweep-count1", WorkbenchInput).value = "2"
        screen.query_one("#sweep-workers", WorkbenchInput).value = "2"
        assert screen.grid() == {"merge.theta_th": [5.0, 30.0]}
        await pilot.press("ctrl+r")
        await pilot.pause()
        assert screen.running
        await _wait(pilot, lambda: screen.finished, 90, "the sweep")
        table = screen.query_one("#sweep-table", DataTable)
        assert table.row_count == 2
        assert {r["parameters"]["merge.theta_th"]: r["patches"] for r in screen.rows.values()} == {5.0: 3, 30.0: 2}
        assert all(r["status"] == "ok" for r in screen.rows.values())
        with open("out/sweep/three/results.csv", newline="") as fh:
            assert [t["patches"] for t in csv.DictReader(fh)] == ["3", "2"]

        table.focus()
        table.move_cursor(row=0, column=screen.columns.index("patches"))
        await pilot.press("s")  # ascending by patches: the 30 deg run first
        await pilot.pause()
        assert [table.get_row_at(i)[screen.columns.index("patches")] for i in range(2)] == ["2", "3"]
        await pilot.press("s")  # again: descending
        await pilot.pause()
        assert [table.get_row_at(i)[screen.columns.index("patches")] for i in range(2)] == ["3", "2"]
        table.move_cursor(row=1)
        await pilot.press("enter")  # load the 30 deg run
        await pilot.pause()
        assert not isinstance(app.screen, SweepScreen)
        assert app.pipeline.values["merge.theta_th"] == 30.0
        sets = [a.args for a in app.journal.actions if a.do == "set"]
        assert sets == [{"key": "merge.theta_th", "value": 5.0}, {"key": "merge.theta_th", "value": 30.0}]
        assert await app.wait_idle(60)
        assert len(app.result.artifacts["patches"]) == 2
