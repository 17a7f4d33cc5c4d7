"""Pilot tests of the calibration screen: opened from the palette and by f7, Tsai on Willson's
data, localization and hand/eye, the residual table, bad input in place, cancel, and the
written file against ``workbench calibrate --out`` byte for byte.

Tolerances are those of tests/test_calib_tsai.py: with "Willson stop" the non-coplanar run
lands on Willson's published f to ~1e-8 relative (we ask 1e-6); converged, f is within one
standard error (0.23 mm) of his.
"""

from __future__ import annotations

import asyncio
import re
import threading
import time

import numpy as np
import pytest

pytest.importorskip("textual")

from textual.widgets import Checkbox, DataTable, Input, Select, Static  # noqa: E402

from workbench.calib import handeye, tasks  # noqa: E402
from workbench.calib import io as cio  # noqa: E402
from workbench.calib.cli import main as cli_main  # noqa: E402
from workbench.tui.app import WorkbenchApp  # noqa: E402
from workbench.tui.calibscreen import CalibScreen  # noqa: E402

WILLSON_F = 69.974574039  # ncc_cpcc.dat
WILLSON_ERRORS = (0.0797, 0.0895, 0.2517)  # README: mean / RMS / max reprojection error, px


def make_app() -> WorkbenchApp:
    return WorkbenchApp(None, freeze_times=True, cursor_blink=False, debounce=0.05)


async def wait_for(pilot, condition, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await asyncio.sleep(0.05)
    await pilot.pause()


async def open_from_palette(pilot) -> CalibScreen:
    await pilot.press("ctrl+p")
    await pilot.pause()
    await pilot.press(*"calibrate")
    await pilot.pause(0.3)
    await pilot.press("enter")
    await pilot.pause()
    assert isinstance(pilot.app.screen, CalibScreen)
    return pilot.app.screen


async def run_screen(pilot, screen: CalibScreen) -> None:
    before = screen.finished
    await pilot.press("ctrl+r")
    await wait_for(pilot, lambda: screen.finished > before, "the calibration")


async def open_localization(pilot) -> CalibScreen:
    """The calibration screen, set to localize base.txt against world.txt."""
    screen = await open_from_palette(pilot)
    screen.query_one("#calib-task", Select).value = "localize"
    fill(screen, base="base.txt", world="world.txt")
    return screen


def fill(screen: CalibScreen, **values) -> None:
    for name, value in values.items():
        widget = screen.query_one(f"#calib-{name.replace('_', '-')}")
        widget.value = value


def shown(screen: CalibScreen, name: str) -> float:
    """The number after ``name`` in the parameters panel."""
    text = str(screen.query_one("#calib-params-text", Static).content)
    return float(re.search(rf"^\s*{re.escape(name)}\s+(\S+)", text, re.M).group(1))


def cli_bytes(argv, out) -> bytes:
    assert cli_main(["calibrate", *argv, "--out", str(out)]) == 0
    return out.read_bytes()


def column(table: DataTable, key: str) -> list[float]:
    return [float(v) for v in table.get_column(key)]


def test_tsai_willson_data_from_palette(realdata, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    data = str(realdata / "calib_tsai" / "ncc_cd.dat")

    async def drive():
        app = make_app()
        async with app.run_test(size=(100, 30)) as pilot:
            screen = await open_from_palette(pilot)
            assert screen.task == "tsai"
            fill(screen, data=data, centre="258 204")
            screen.query_one("#calib-willson", Checkbox).value = True
            await run_screen(pilot, screen)
            assert screen.outcome is not None, screen.status_text
            assert shown(screen, "f") == pytest.approx(WILLSON_F, rel=1e-6)
            assert shown(screen, "kappa1") == pytest.approx(-6.0670974902e-04, rel=1e-6)
            table = screen.table
            assert table.row_count == 300
            err = column(table, "err")
            res = screen.outcome.result
            assert err[0] == pytest.approx(res.max_error, abs=1e-4) and err == sorted(err, reverse=True)
            np.testing.assert_allclose([res.mean_error, res.rms_error, res.max_error], WILLSON_ERRORS, atol=1e-3)
            summary = str(screen.query_one("#calib-summary", Static).content)
            assert "rms 0.0895" in summary and "max 0.2517 px" in summary and "object space" in summary
            argv = screen.request.argv
            assert argv == ("tsai", data, "--centre", "258", "204", "--willson")

            fill(screen, out="screen.toml")
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert screen.status_text.startswith("wrote screen.toml")
            assert (tmp_path / "screen.toml").read_bytes() == cli_bytes(argv, tmp_path / "cli.toml")

            screen.query_one("#calib-willson", Checkbox).value = False  # converged, as the CLI by default
            fill(screen, centre="")
            await run_screen(pilot, screen)
            assert abs(shown(screen, "f") - WILLSON_F) < 0.23
            assert screen.request.argv == ("tsai", data)
            fill(screen, out="converged.toml")
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert (tmp_path / "converged.toml").read_bytes() == cli_bytes(["tsai", data], tmp_path / "cli2.toml")
            assert isinstance(app.screen, CalibScreen)

    asyncio.run(drive())
    capsys.readouterr()


def _pairs(tmp_path):
    """Six points and their images under a known rigid motion (mm), as localize reads them."""
    angle = np.radians(30.0)
    R = np.array([[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    t = np.array([800.0, -300.0, 20.0])
    base = np.array([[0, 0, 0], [400, 0, 0], [0, 300, 0], [0, 0, 200], [400, 300, 200], [-100, 50, 120]], float)
    world = base @ R.T + t
    world[5] += [0.3, 0.0, -0.4]  # one point measured 0.5 mm off
    for name, pts in (("base.txt", base), ("world.txt", world)):
        (tmp_path / name).write_text("".join(" ".join(f"{v:.6f}" for v in p) + "\n" for p in pts))
    return R, t


def test_localization_typed_paths_table_and_cli_bytes(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _pairs(tmp_path)

    async def drive():
        app = make_app()
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("f7")
            await pilot.pause()
            screen = app.screen
            assert isinstance(screen, CalibScreen)
            screen.query_one("#calib-task", Select).value = "localize"
            await pilot.pause()
            for name in ("base", "world"):  # typed: the screen's own keys (s sort) do not reach the input
                screen.query_one(f"#calib-{name}", Input).focus()
                await pilot.press(*f"{name}.txt")
            await pilot.press("tab")
            assert screen.query_one("#calib-world", Input).value == "world.txt"
            await run_screen(pilot, screen)
            res = screen.outcome.result
            assert screen.table.row_count == 6
            # one point off by (0.3, 0, -0.4): the fit spreads it, the worst row is that point
            assert screen.table.get_row_at(0)[0] == "6"
            assert res.errors.max() == pytest.approx(column(screen.table, "err")[0], abs=1e-4)
            assert shown(screen, "Rz") == pytest.approx(30.0, abs=0.05)
            # sort: s on the err column gives ascending, again descending
            screen.table.focus()
            screen.table.move_cursor(row=0, column=1)
            await pilot.press("s")
            await pilot.pause()
            err = column(screen.table, "err")
            assert err == sorted(err)
            await pilot.press("s")
            await pilot.pause()
            assert column(screen.table, "err") == sorted(err, reverse=True)
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert screen.status_text.startswith("wrote cell.toml")
            argv = ["localize", "base.txt", "world.txt"]
            assert list(screen.request.argv) == argv
            assert (tmp_path / "cell.toml").read_bytes() == cli_bytes(argv, tmp_path / "cli.toml")
            await pilot.press("escape")
            await pilot.pause()
            assert not isinstance(app.screen, CalibScreen)
            assert any(line.startswith("calibrate: wrote cell.toml") for line in app.log_lines)

    asyncio.run(drive())
    capsys.readouterr()


def test_handeye_tabb_merges_into_the_file_as_the_cli(realdata, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    _pairs(tmp_path)
    d = realdata / "handeye_tabb"
    robot, camera = str(d / "robot_cali.txt"), str(d / "details.txt")

    async def drive():
        app = make_app()
        async with app.run_test(size=(100, 30)) as pilot:
            screen = await open_localization(pilot)
            await run_screen(pilot, screen)
            await pilot.press("ctrl+s")  # T_world_base from localization first
            await pilot.pause()
            screen.query_one("#calib-task", Select).value = "handeye"
            fill(screen, robot=robot, camera=camera)
            screen.query_one("#calib-poses", Select).value = "base-in-hand"
            screen.query_one("#calib-handeye-method", Select).value = "park"
            await run_screen(pilot, screen)
            assert screen.table.row_count == 88
            res = screen.outcome.result
            _, Z = cio.read_tabb_solution(d / "transformations.txt")
            rot, trans = handeye.pose_error(res.T_hand_camera, cio.scale_poses(handeye.invert(Z), 1e-3))
            assert rot < 0.1 and trans < 1e-4  # the README's tolerance, ~0.1 deg / 0.1 mm
            assert shown(screen, "tx") == pytest.approx(res.T_hand_camera[0, 3] * 1e3, abs=1e-3)
            await pilot.press("ctrl+s")
            await pilot.pause()
            argv = list(screen.request.argv)
            assert argv == ["handeye", robot, camera, "--method", "park", "--robot-poses", "base-in-hand"]
            cli = tmp_path / "cli.toml"
            cli_bytes(["localize", "base.txt", "world.txt"], cli)
            assert (tmp_path / "cell.toml").read_bytes() == cli_bytes(argv, cli)
            assert set(cio.read_calibration("cell.toml").report) == {"localize", "handeye"}

    asyncio.run(drive())
    capsys.readouterr()


def test_bad_input_in_place_and_the_app_keeps_running(realdata, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two.txt").write_text("0 0 0\n1 0 0\n")
    (tmp_path / "three.txt").write_text("0 0 0\n1 0 0\n0 1 0\n")
    (tmp_path / "four.txt").write_text("0 0 0\n1 0 0\n0 1 0\n0 0 1\n")
    coplanar = str(realdata / "calib_tsai" / "cc_cd.dat")

    async def drive():
        app = make_app()
        async with app.run_test(size=(100, 30)) as pilot:
            screen = await open_from_palette(pilot)
            data = screen.query_one("#calib-data", Input)
            data.focus()
            await pilot.press(*"nothere.dat", "tab")  # validated when the field is left
            assert data.has_class("-invalid")
            assert screen.status_text == "data: no such file: nothere.dat"
            await pilot.press("ctrl+r")
            await pilot.pause()
            assert screen.status_text == "error: data: no such file: nothere.dat" and not screen.running

            fill(screen, data=coplanar, centre="258")
            await pilot.press("ctrl+r")
            await pilot.pause()
            assert screen.status_text == "error: centre: expected 2 positive numbers, got '258'"

            fill(screen, centre="")
            screen.query_one("#calib-tsai-method", Select).value = "non-coplanar"
            await run_screen(pilot, screen)
            assert screen.status_text.startswith(f"error: {coplanar}: the world points are coplanar")

            screen.query_one("#calib-task", Select).value = "localize"
            for base, world, message in (("two.txt", "two.txt", "two.txt, two.txt: too few points: 2"),
                                         ("three.txt", "four.txt",
                                          "three.txt, four.txt: mismatched point sets: 3 points against 4")):
                fill(screen, base=base, world=world)
                await run_screen(pilot, screen)
                assert screen.status_text.startswith(f"error: {message}")
                assert "\n" not in screen.status_text
                assert screen.outcome is None and screen.table.row_count == 0
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert screen.status_text == "error: nothing to write: run the calibration first (ctrl+r)"
            assert not (tmp_path / "cell.toml").exists()

            fill(screen, base="four.txt", world="four.txt", out="missing/dir/cell.toml")
            await run_screen(pilot, screen)
            assert screen.outcome is not None
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert screen.status_text.startswith("error: missing/dir/cell.toml:")
            assert not (tmp_path / "missing").exists()
            assert isinstance(app.screen, CalibScreen) and app.is_running
            assert any("too few points" in line for line in app.log_lines)

    asyncio.run(drive())


def test_cancel_drops_the_running_result(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _pairs(tmp_path)
    started, release, returned = threading.Event(), threading.Event(), threading.Event()
    real = tasks.localize_files

    def slow(**kwargs):
        started.set()
        release.wait(30)
        try:
            return real(**kwargs)
        finally:
            returned.set()

    monkeypatch.setattr(tasks, "localize_files", slow)

    async def drive():
        app = make_app()
        async with app.run_test(size=(100, 30)) as pilot:
            screen = await open_localization(pilot)
            await pilot.press("ctrl+r")
            await wait_for(pilot, started.is_set, "the worker")
            assert screen.running
            await pilot.press("ctrl+r")  # refused while running
            await pilot.press("escape")  # cancels, does not close
            await pilot.pause()
            assert isinstance(app.screen, CalibScreen) and not screen.running
            assert screen.status_text.startswith("cancelled")
            release.set()
            await wait_for(pilot, returned.is_set, "the thread")
            await pilot.pause(0.2)  # its call_from_thread has been handled
            assert screen.outcome is None and screen.table.row_count == 0 and screen.finished == 0
            await run_screen(pilot, screen)  # the screen still works
            assert screen.table.row_count == 6
            await pilot.press("escape")
            await pilot.pause()
            assert not isinstance(app.screen, CalibScreen)

    asyncio.run(drive())
