"""Pilot tests of the terminal workbench: every screen and flow, keyboard only."""

from __future__ import annotations

import asyncio
import functools
import json
import math
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("textual")

from textual.widgets import DataTable, Input, OptionList  # noqa: E402

from workbench import hookimpl  # noqa: E402
from workbench.api import KINDS, Stage  # noqa: E402
from workbench.errors import ParameterError  # noqa: E402
from workbench.pipeline import Pipeline  # noqa: E402
from workbench.plugins import load_registry  # noqa: E402
from workbench.script import load_script, replay  # noqa: E402
from workbench.tui.app import WorkbenchApp, default_export_folder, status_line  # noqa: E402
from workbench.tui.dialogs import ChoiceDialog, ErrorDialog, PromptDialog  # noqa: E402
from workbench.tui.helpscreen import HelpScreen  # noqa: E402
from workbench.tui.keys import binding_rows  # noqa: E402
from workbench.tui.paramspanel import ParamInput  # noqa: E402
from workbench.tui.view3d import Camera  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BPILLAR = ROOT / "sample_parts" / "bpillar.wrl"


def sync(test):
    """Run an async test with asyncio.run (no pytest async plugin needed)."""
    @functools.wraps(test)
    def run(*args, **kwargs):
        return asyncio.run(test(*args, **kwargs))
    return run


def make_app(part=BPILLAR, **kw) -> WorkbenchApp:
    kw.setdefault("freeze_times", True)
    kw.setdefault("cursor_blink", False)
    kw.setdefault("debounce", 0.05)
    return WorkbenchApp(None if part is None else str(part), **kw)


async def settle(pilot) -> None:
    assert await pilot.app.wait_idle(60), "the app stayed busy for 60 s"
    await pilot.pause()


def pipeline_result(theta_th: float | None = None):
    pipe = Pipeline(load_registry())
    if theta_th is not None:
        pipe.set("merge.theta_th", theta_th)
    pipe.open(BPILLAR)
    return pipe.run()


async def submit_param(pilot, key: str, text: str) -> None:
    app = pilot.app
    widget = next(w for w in app.query(ParamInput) if w.key == key)
    widget.focus()
    await pilot.pause()
    widget.value = ""
    await pilot.press(*text, "enter")


def statuses(app) -> dict[str, str]:
    return {kind: row[1] for kind, row in app.stage_rows().items()}


# -- main screen ---------------------------------------------------------------------------
@sync
async def test_open_part_runs_every_stage_and_fills_the_screen():
    expected = pipeline_result()
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        kinds = [k for k in KINDS if k in app.pipeline.choices]
        assert app.sidebar.kinds == kinds
        assert set(statuses(app).values()) == {"done"}
        assert dict(app.pipeline.calls) == {k: 1 for k in kinds}
        n_patches = len(expected.artifacts["patches"])
        n_views = len(expected.artifacts["selection"])
        assert app.status_text == f"ready: {status_line(expected.artifacts)}"
        assert f"{n_patches} patches" in app.status_text and f"{n_views} views" in app.status_text
        assert app.results.table("patches").row_count == n_patches
        assert app.results.table("viewpoints").row_count == len(expected.artifacts["selection"].chosen)
        assert app.results.table("summary").row_count == len(kinds)
        assert app.results.table("coverage").row_count == n_patches + 1
        scene = app.view.scene
        assert scene is not None and len(scene.faces) == 2510
        assert len(scene.markers) == n_views
        assert app.view.frames >= 1
        assert [a.do for a in app.journal.actions] == ["open"]
        assert app.params.kind == "merge"
        assert [r.input.key for r in app.params.rows()] == ["merge.theta_th"]


@sync
async def test_invalid_theta_is_shown_in_place_and_not_applied_then_valid_reruns_merge_on():
    expected = pipeline_result(30.0)
    app = make_app(debounce=1.0)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        calls = dict(app.pipeline.calls)
        row = app.params.row("merge.theta_th")
        for bad in ("abc", "120"):
            await submit_param(pilot, "merge.theta_th", bad)
            await pilot.pause()
            param = app.pipeline.stage("merge").params[0]
            with pytest.raises(ParameterError) as err:
                param.coerce(bad, "merge")
            assert str(row.error.content) == str(err.value)
            assert row.error.display
            assert "merge.theta_th" not in app.pipeline.values
            assert not app.busy
        assert "out of range [0.001, 90] deg" in str(row.error.content)

        before = app.pipeline.fingerprints()
        await submit_param(pilot, "merge.theta_th", "30")
        await pilot.pause()
        assert not row.error.display
        await settle(pilot)
        now = app.pipeline.fingerprints()
        changed = {k for k in now if now[k] != before[k]}
        assert {"merge", "view", "select", "verify"} <= changed
        assert not changed & {"read", "segment", "adjacency", "sensor"}
        for kind in calls:
            assert app.pipeline.calls[kind] == calls[kind] + (kind in changed)
        assert statuses(app)["read"] == "cached" and statuses(app)["merge"] == "done"
        patches = app.result.artifacts["patches"]
        assert math.isclose(math.degrees(patches.theta_th), 30.0)
        assert len(patches) == len(expected.artifacts["patches"])
        assert app.results.table("patches").row_count == len(expected.artifacts["patches"])
        sets = [a.args for a in app.journal.actions if a.do == "set"]
        assert sets == [{"key": "merge.theta_th", "value": 30.0}]


@sync
async def test_a_change_marks_what_it_changes_stale_before_the_re_plan():
    app = make_app(debounce=1.0)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        before = app.pipeline.fingerprints()
        assert app.set_param("merge.theta_th", "30") is None
        st = statuses(app)  # no await since: the re-plan has not started
        now = app.pipeline.fingerprints()
        changed = {k for k in now if now[k] != before[k]}
        assert {"merge", "view", "select", "verify"} <= changed
        assert not changed & {"read", "segment", "adjacency", "sensor"}
        assert {k for k, v in st.items() if v == "stale"} == changed
        assert {v for k, v in st.items() if k not in changed} == {"done"}
        await settle(pilot)
        assert {v for v in statuses(app).values()} <= {"done", "cached"}


@sync
async def test_a_change_after_a_quiet_spell_re_plans_at_once_a_burst_once_after_its_last():
    app = make_app(debounce=30.0)  # far longer than a re-plan of this part
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        merges = app.pipeline.calls["merge"]
        assert app.set_param("merge.theta_th", "30") is None  # the first change: no debounce
        assert await app.wait_idle(20)
        assert app.pipeline.calls["merge"] == merges + 1
        assert app.set_param("merge.theta_th", "31") is None  # within 30 s of the last: waits
        assert app.set_param("merge.theta_th", "32") is None
        assert not await app.wait_idle(1.0)
        assert app.pipeline.calls["merge"] == merges + 1 and app.stage_rows()["merge"][1] == "stale"
        app.action_run()  # run now instead of waiting
        await settle(pilot)
        assert app.pipeline.calls["merge"] == merges + 2
        assert math.isclose(math.degrees(app.result.artifacts["patches"].theta_th), 32.0)


@sync
async def test_switch_implementation_from_palette_reruns_that_kind_and_later():
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("ctrl+p")
        await pilot.pause()
        await pilot.press(*"use segment: feature")
        await pilot.pause(0.3)
        await pilot.press("enter")
        await settle(pilot)
        assert app.pipeline.choices["segment"] == "feature"
        assert app.pipeline.calls["read"] == 1 and app.pipeline.calls["segment"] == 2
        assert app.stage_rows()["segment"][:2] == ("feature", "done")
        assert app.result.artifacts["surfaces"].method != "file"
        assert [(a.do, a.args) for a in app.journal.actions][1:] == [("use", {"kind": "segment", "name": "feature"})]


@sync
async def test_switch_implementation_from_sidebar():
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        app.sidebar.focus()
        app.sidebar.highlighted = app.sidebar.kinds.index("segment")
        await pilot.pause()
        assert app.params.kind == "segment"
        await pilot.press("enter")
        await pilot.pause()
        assert isinstance(app.screen, ChoiceDialog)
        choices = app.screen.query_one(OptionList)
        names = [s.name for s in app.registry.stages_of("segment")]
        assert choices.option_count == len(names)
        assert choices.highlighted == names.index("auto")
        choices.highlighted = names.index("growth")
        await pilot.press("enter")
        await settle(pilot)
        assert not isinstance(app.screen, ChoiceDialog)
        assert app.pipeline.choices["segment"] == "growth"
        assert app.stage_rows()["segment"][:2] == ("growth", "done")


@sync
async def test_export_and_save_script_write_files(tmp_path):
    expected = pipeline_result()
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("ctrl+e")
        await pilot.pause()
        assert isinstance(app.screen, PromptDialog)
        field = app.screen.query_one(Input)
        assert field.value == default_export_folder(str(BPILLAR)) == str(Path("out") / "bpillar")
        field.value = str(tmp_path / "A")
        await pilot.press("enter")
        await settle(pilot)
        plan = json.loads((tmp_path / "A" / "plan.json").read_text())
        assert len(plan["patches"]) == len(expected.artifacts["patches"])
        assert plan["part"]["path"] == str(BPILLAR)
        assert (tmp_path / "A" / "run.json").is_file()
        assert app.exports_done == 1
        wrote = [line for line in app.log_lines if line.startswith("wrote ")]
        assert f"wrote {tmp_path / 'A' / 'plan.json'}" in wrote
        assert app.status_text.startswith(f"exported {len(wrote)} files to {tmp_path / 'A'}: ")

        await pilot.press("ctrl+s")
        await pilot.pause()
        assert isinstance(app.screen, PromptDialog)
        app.screen.query_one(Input).value = str(tmp_path / "s.toml")
        await pilot.press("enter")
        await pilot.pause()
        actions = load_script(tmp_path / "s.toml")
        assert [(a.do, a.args) for a in actions] == [
            ("open", {"path": str(BPILLAR)}),
            ("export", {"out": str(tmp_path / "A"), "render": False}),
        ]


@sync
async def test_export_waits_for_a_pending_run(tmp_path):
    app = make_app(debounce=0.5)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        assert app.set_param("merge.theta_th", "20") is None
        app.export_to(str(tmp_path / "out"))
        assert not (tmp_path / "out").exists()  # the re-plan has not even started
        await settle(pilot)
        plan = json.loads((tmp_path / "out" / "plan.json").read_text())
        assert plan["merge"]["theta_th"] == 20.0
        assert len(plan["patches"]) == len(pipeline_result(20.0).artifacts["patches"])


@sync
async def test_replay_of_saved_script_writes_the_same_plan(tmp_path):
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await submit_param(pilot, "merge.theta_th", "30")
        await settle(pilot)
        await pilot.press("ctrl+r")
        await settle(pilot)
        app.export_to(str(tmp_path / "A"))
        await settle(pilot)
        app.save_script(str(tmp_path / "S.toml"))
    assert [a.do for a in load_script(tmp_path / "S.toml")] == ["open", "set", "run", "export"]
    written = replay(tmp_path / "S.toml", out=tmp_path / "B")
    assert tmp_path / "B" / "plan.json" in written
    a = (tmp_path / "A" / "plan.json").read_bytes()
    b = (tmp_path / "B" / "plan.json").read_bytes()
    assert a == b
    assert json.loads(a)["merge"]["theta_th"] == 30.0


# -- other screens -------------------------------------------------------------------------
@sync
async def test_help_screen_lists_every_binding():
    app = make_app(part=None)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f1")
        await pilot.pause()
        assert isinstance(app.screen, HelpScreen)
        table = app.screen.query_one(DataTable)
        rows = binding_rows()
        contexts = list(dict.fromkeys(context for context, _, _ in rows))
        assert table.row_count == len(rows) + len(contexts)
        cells = [table.get_row_at(i) for i in range(table.row_count)]
        assert [str(c[0]) for c in cells if c[1] == ""] == contexts
        keys = {str(c[0]).strip() for c in cells if c[1] != ""}
        assert len(keys) == len({k for _, k, _ in rows})
        for expected in ("f1, ?", "ctrl+o", "ctrl+r, f5", "ctrl+e", "ctrl+s", "escape", "ctrl+p",
                         "left", "+, =", "r, 0"):
            assert expected in keys
        await pilot.press("escape")
        await pilot.pause()
        assert not isinstance(app.screen, HelpScreen)


@sync
async def test_bad_part_shows_dialog_and_the_app_keeps_working(tmp_path):
    bad = tmp_path / "bad.wrl"
    bad.write_text("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet { coordIndex [0 1 2 -1] } }\n")
    app = make_app(part=bad)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        assert isinstance(app.screen, ErrorDialog)
        message = app.screen.message
        assert message.startswith(str(bad)) and "\n" not in message
        assert statuses(app)["read"] == "failed"
        await pilot.press("enter")
        await pilot.pause()
        assert not isinstance(app.screen, ErrorDialog)
        await pilot.press("ctrl+o")
        await pilot.pause()
        app.screen.query_one(Input).value = str(tmp_path / "missing.wrl")
        await pilot.press("enter")
        await pilot.pause()
        assert isinstance(app.screen, ErrorDialog)
        assert app.screen.message == f"{tmp_path / 'missing.wrl'}: no such file"
        await pilot.press("escape")
        await pilot.press("ctrl+o")
        await pilot.pause()
        app.screen.query_one(Input).value = str(BPILLAR)
        await pilot.press("enter")
        await settle(pilot)
        assert set(statuses(app).values()) == {"done"}
        assert app.result_complete


class BrokenMerge:
    """A plugin whose merge stage raises."""

    @hookimpl
    def workbench_register_stages(self, register):
        def run(inputs, params, progress):
            raise RuntimeError("boom")

        register(Stage(kind="merge", name="broken", run=run, requires=("surfaces", "adjacency"),
                       help="always fails"))


@sync
async def test_failing_plugin_stage_is_named_and_marked_failed():
    registry = load_registry(extra=[("broken_plugin", BrokenMerge())])
    app = make_app(registry=registry)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        app.use("merge", "broken")
        await settle(pilot)
        st = statuses(app)
        assert st["merge"] == "failed"
        assert {st[k] for k in ("read", "segment", "adjacency")} == {"cached"}
        assert {st[k] for k in ("view", "select", "verify")} == {"stale"}
        assert any("broken_plugin" in line and "boom" in line for line in app.log_lines)
        assert "broken_plugin" in app.status_text
        assert not app.result_complete and "patches" not in app.result.artifacts
        assert app.view.scene is not None  # the part is still drawn
        app.use("merge", "fpag")
        await settle(pilot)
        assert set(statuses(app).values()) == {"cached"}  # fpag's results are still cached
        assert app.result_complete


class SlowVerify:
    """A verify stage that reports progress until it is cancelled (at most 30 s)."""

    def __init__(self):
        self.started = threading.Event()
        self.cancelled = 0

    @hookimpl
    def workbench_register_stages(self, register):
        def run(inputs, params, progress):
            self.started.set()
            t0 = time.monotonic()
            try:
                while time.monotonic() - t0 < 30:
                    progress(min(time.monotonic() - t0, 29), 30, "slow")
                    time.sleep(0.01)
            except BaseException:
                self.cancelled += 1
                raise
            raise RuntimeError("not cancelled within 30 s")

        register(Stage(kind="verify", name="slow", run=run, requires=("viewpoints",)))


@sync
async def test_cancel_and_a_new_change_cancel_the_running_stage():
    slow = SlowVerify()
    registry = load_registry(extra=[("slow_plugin", slow)])
    app = make_app(registry=registry)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        app.use("verify", "slow")
        await pilot.pause(0.2)
        assert slow.started.wait(10)
        await pilot.pause(0.2)
        assert app.busy and statuses(app)["verify"] == "running"
        assert app.status_text.startswith("verify")
        calls = dict(app.pipeline.calls)

        assert app.set_param("merge.theta_th", "30") is None  # cancels, then re-plans
        t0 = time.monotonic()
        while app.pipeline.calls["verify"] == calls["verify"] and time.monotonic() - t0 < 10:
            await pilot.pause(0.05)
        assert slow.cancelled == 1
        assert app.pipeline.calls["merge"] == calls["merge"] + 1
        assert app.pipeline.calls["verify"] == calls["verify"] + 1

        await pilot.press("escape")
        await settle(pilot)
        assert slow.cancelled == 2
        assert app.status_text == "cancelled"
        assert statuses(app)["verify"] != "running"
        assert statuses(app)["select"] == "done"
        assert "patches" in app.result.artifacts and not app.result_complete

        # a burst of changes while verify runs, then escape before the burst's re-plan starts
        # (the first change's re-plan, started at once, is superseded): nothing is left
        assert app.set_param("merge.theta_th", "35") is None
        t0 = time.monotonic()
        while statuses(app)["verify"] != "running" and time.monotonic() - t0 < 10:
            await pilot.pause(0.05)
        assert app.set_param("merge.theta_th", "40") is None
        assert app.set_param("merge.theta_th", "41") is None  # within the debounce: waits
        app.action_cancel()
        assert not app.busy and app.status_text == "cancelled"
        await settle(pilot)
        t0 = time.monotonic()
        while slow.cancelled < 3 and time.monotonic() - t0 < 10:
            await pilot.pause(0.05)
        assert slow.cancelled == 3
        assert statuses(app)["merge"] == "stale"  # theta_th 41 has not been planned


@sync
async def test_results_row_highlights_patch_and_viewpoint_in_view():
    app = make_app()
    async with app.run_test(size=(120, 40)) as pilot:
        await settle(pilot)
        app.results.activate("patches")
        await pilot.pause()
        await pilot.press("f6")
        await pilot.pause()
        assert app.focused is app.results.table("patches")
        assert app.view.highlight == ("patch", 0)
        await pilot.press("down", "down")
        await pilot.pause()
        assert app.view.highlight == ("patch", 2)
        frames = app.view.frames
        app.results.activate("viewpoints")
        await pilot.pause()
        await pilot.press("f6", "down")
        await pilot.pause()
        second = int(app.result.artifacts["selection"].chosen[1])  # the table lists the chosen views
        assert app.view.highlight == ("view", second)
        assert app.view.frames > frames
        assert app.view.border_title == f"bpillar.wrl · view {second}"


@sync
async def test_view_keys_orbit_zoom_pan_and_reset():
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        await pilot.press("f4")
        assert app.focused is app.view
        await pilot.press("left", "up", "plus", "plus", "d")
        await pilot.pause()
        cam = app.view.camera
        assert cam.azimuth == pytest.approx(Camera().azimuth - 15 + 360)
        assert cam.elevation == pytest.approx(Camera().elevation + 10)
        assert cam.zoom == pytest.approx(1.25 ** 2)
        assert cam.pan == pytest.approx((0.1 / 1.5625, 0.0))
        frames = app.view.frames
        await pilot.press("r")
        await pilot.pause()
        assert app.view.camera == Camera()
        assert app.view.frames == frames + 1


@sync
async def test_every_pane_is_reachable_with_tab_at_80x24():
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        seen = []
        for _ in range(6):
            await pilot.press("tab")
            seen.append(app.focused)
        kinds = {type(w).__name__ for w in seen}
        assert {"PipelineSidebar", "ParamInput", "View3D", "ContentTabs", "DataTable"} <= kinds


class MisspeltHook:
    """A plugin with a typo in its hook name: refused at load, named in the log."""

    @hookimpl
    def workbench_register_stagez(self, register):
        raise AssertionError("never called")


@sync
async def test_plugin_problems_are_logged_at_start():
    registry = load_registry(extra=[("typo_plugin", MisspeltHook())])
    app = make_app(part=None, registry=registry)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        problems = [line for line in app.log_lines if line.startswith("plugin problem:")]
        assert problems == [f"plugin problem: {p}" for p in registry.problems]
        assert any("typo_plugin" in p and "workbench_register_stagez" in p for p in problems)
        assert app.status_text == "no part open: ctrl+o" and not app.busy


@sync
async def test_tables_out_of_sight_are_filled_when_shown():
    app = make_app()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(pilot)
        raw = app.query_one("#table-patches", DataTable)
        assert app.results.active_table().id == "table-summary"
        n30 = len(pipeline_result(30.0).artifacts["patches"])
        assert app.set_param("merge.theta_th", "30") is None
        await settle(pilot)
        assert raw.row_count != n30  # still the first run's patches: not on screen
        app.results.activate("patches")
        await pilot.pause()
        assert raw.row_count == n30
        assert raw.get_row("patch:0")[0] == 0
