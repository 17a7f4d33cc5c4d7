"""Snapshot tests (pytest-textual-snapshot) of the main screen, the help screen, the error
dialog and the calibration screen. Timings are frozen and the cursor does not blink, so the
SVGs are stable.

The snapshots live in tests/__snapshots__/test_tui_snapshots/ (the plugin's default
location); regenerate them with ``pytest tests/test_tui_snapshots.py --snapshot-update``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("pytest_textual_snapshot")

from workbench.tui.app import WorkbenchApp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BPILLAR = ROOT / "sample_parts" / "bpillar.wrl"


def make_app(part) -> WorkbenchApp:
    return WorkbenchApp(str(part), freeze_times=True, cursor_blink=False, debounce=0.05)


async def finished(pilot) -> None:
    assert await pilot.app.wait_idle(60)
    await pilot.pause()
    pilot.app.clear_notifications()
    await pilot.pause(0.2)  # DataTable column widths settle on the next refresh


def test_main_screen_80x24(snap_compare):
    assert snap_compare(make_app(BPILLAR), terminal_size=(80, 24), run_before=finished)


def test_main_screen_120x40_patches(snap_compare):
    async def patches_tab(pilot) -> None:
        await finished(pilot)
        pilot.app.results.activate("patches")
        await pilot.pause(0.2)

    assert snap_compare(make_app(BPILLAR), terminal_size=(120, 40), run_before=patches_tab)


def test_help_screen_80x24(snap_compare):
    assert snap_compare(make_app(BPILLAR), press=["f1"], terminal_size=(80, 24), run_before=finished)


def test_error_dialog_80x24(snap_compare, tmp_path, monkeypatch):
    (tmp_path / "bad.wrl").write_text("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet { } }\n")
    monkeypatch.chdir(tmp_path)
    assert snap_compare(make_app("bad.wrl"), terminal_size=(80, 24), run_before=finished)


def test_calibration_screen_80x24(snap_compare, realdata, monkeypatch):
    monkeypatch.chdir(realdata / "calib_tsai")  # the data path on screen is then just the name

    async def calibrated(pilot) -> None:
        await pilot.press("f7")
        await pilot.pause()
        screen = pilot.app.screen
        screen.query_one("#calib-data").value = "ncc_cd.dat"
        screen.query_one("#calib-centre").value = "258 204"
        screen.query_one("#calib-willson").value = True
        await pilot.press("ctrl+r")
        for _ in range(1200):
            if screen.finished:
                break
            await pilot.pause(0.05)
        assert screen.outcome is not None, screen.status_text
        await pilot.pause(0.2)

    app = WorkbenchApp(None, freeze_times=True, cursor_blink=False)
    assert snap_compare(app, terminal_size=(80, 24), run_before=calibrated)
