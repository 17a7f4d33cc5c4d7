"""The installed template driven through the terminal app, keyboard first, as a user would.

The B-pillar sample is written as a ``.tri`` file (every CAD surface a ``s`` record), opened with
ctrl+o, so the plugin's reader reads it; the view kind is switched to the recursive planner in
the sidebar (the cell planner's candidates share positions, which the route refuses), the
select kind to the plugin's stage in the command palette, and its ``min_standoff`` is typed
into the parameters panel, which shows it with the unit and range the plugin declares.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("textual")

from textual.widgets import Input, OptionList  # noqa: E402

from workbench.api import Progress  # noqa: E402
from workbench.pipeline import Pipeline  # noqa: E402
from workbench.plugins import load_registry  # noqa: E402
from workbench.tui.app import WorkbenchApp  # noqa: E402
from workbench.tui.dialogs import ChoiceDialog, ErrorDialog, PromptDialog  # noqa: E402
from workbench.tui.paramspanel import ParamInput  # noqa: E402
from workbench.tui.sidebar import row_text  # noqa: E402

import workbench_plugin_template as template  # noqa: E402

BPILLAR = Path(__file__).resolve().parents[3] / "sample_parts" / "bpillar.wrl"
STANDOFF = 1.05  # m; the B-pillar's recursive viewpoints stand 0.95 to 1.13 m off


def write_tri(mesh, path: Path) -> None:
    """``mesh`` as a .tri file: every vertex, then each surface's faces after its ``s`` record."""
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    for s, name in enumerate(mesh.surface_names):
        lines.append(f"s {name}")
        lines += [f"f {a} {b} {c}" for a, b, c in mesh.faces[mesh.surface_of_face == s].tolist()]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def part(tmp_path, monkeypatch, installed):
    """bpillar.tri in the working folder; only the template plugin is allowed."""
    monkeypatch.setenv("WORKBENCH_PLUGINS", "template")
    monkeypatch.chdir(tmp_path)
    pipe = Pipeline(load_registry())
    pipe.open(BPILLAR)
    write_tri(pipe.run(upto="read").artifacts["mesh"], tmp_path / "bpillar.tri")
    return "bpillar.tri"


def expected_selection(part: str) -> tuple[np.ndarray, int]:
    """(viewpoints the filter keeps, candidates) from a headless run of the same flow."""
    pipe = Pipeline(load_registry())
    pipe.choose("view", "view_recursive")
    pipe.open(part)
    views = pipe.run(upto="view").artifacts["viewpoints"]
    keep = np.flatnonzero(views.standoffs >= STANDOFF)
    by_plugin = template.select_min_standoff({"viewpoints": views}, {"min_standoff": STANDOFF}, Progress())
    assert by_plugin.chosen.tolist() == keep.tolist()
    return keep, len(views)


async def settle(pilot) -> None:
    assert await pilot.app.wait_idle(60), "the app stayed busy for 60 s"
    await pilot.pause()


def test_template_stage_through_the_tui(part):
    keep, candidates = expected_selection(part)
    assert 0 < len(keep) < candidates  # the filter has something to do
    asyncio.run(drive(part, keep, candidates))


async def drive(part: str, keep: np.ndarray, candidates: int) -> None:
    app = WorkbenchApp(None, freeze_times=True, cursor_blink=False, debounce=0.05)
    plugin = next(p for p in app.registry.plugins if p.name == "template")
    assert (plugin.version, plugin.source, plugin.error) == ("0.1.0", "entry point", None)
    async with app.run_test(size=(120, 40)) as pilot:
        # open the .tri file: the plugin's reader reads it
        await pilot.press("ctrl+o")
        await pilot.pause()
        assert isinstance(app.screen, PromptDialog)
        app.screen.query_one(Input).value = part
        await pilot.press("enter")
        await settle(pilot)
        mesh = app.result.artifacts["mesh"]
        assert app.registry.reader_for(part).name == "tri"
        assert mesh.source.endswith("bpillar.tri") and len(mesh.faces) == 2510
        assert len(mesh.surface_names) == len(set(mesh.surface_names)) == 255

        # view: the recursive planner, from the sidebar
        app.sidebar.focus()
        app.sidebar.highlighted = app.sidebar.kinds.index("view")
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        assert isinstance(app.screen, ChoiceDialog)
        choices = app.screen.query_one(OptionList)
        names = [s.name for s in app.registry.stages_of("view")]
        choices.highlighted = names.index("view_recursive")
        await pilot.press("enter")
        await settle(pilot)
        assert app.pipeline.choices["view"] == "view_recursive"
        # the default select stage needs the cell planner's candidates: it says so, in a dialog
        assert isinstance(app.screen, ErrorDialog)
        assert app.screen.message.startswith("select_cover") and "view_recursive" in app.screen.message
        assert app.stage_rows()["select"][:2] == ("select_cover", "failed")
        await pilot.press("enter")
        await pilot.pause()
        assert not isinstance(app.screen, ErrorDialog)

        # select: the plugin's stage, from the command palette
        await pilot.press("ctrl+p")
        await pilot.pause()
        await pilot.press(*"use select: select_min")
        await pilot.pause(0.3)
        await pilot.press("enter")
        await settle(pilot)
        assert app.pipeline.choices["select"] == "select_min_standoff"
        views = app.result.artifacts["viewpoints"]
        assert len(app.result.artifacts["selection"]) == int((views.standoffs >= 0.8).sum()) == candidates

        # its parameter, in the panel with the plugin's unit and range
        app.sidebar.focus()
        app.sidebar.highlighted = app.sidebar.kinds.index("select")
        await pilot.pause()
        assert app.params.kind == "select"
        assert app.params.border_title == "select: select_min_standoff"
        assert [r.input.key for r in app.params.rows()] == ["select.min_standoff"]
        row = app.params.row("select.min_standoff")
        assert row.input.value == "0.8"  # the declared default
        texts = [str(s.content) for s in row.query("Static")]
        assert "[0, 10] m" in texts and template.MIN_STANDOFF.help in texts
        widget = next(w for w in app.query(ParamInput) if w.key == "select.min_standoff")
        widget.focus()
        calls = app.pipeline.calls["select"]
        await pilot.pause()
        widget.value = ""
        await pilot.press(*f"{STANDOFF:g}", "enter")
        await settle(pilot)  # the change re-plans select and what follows

        assert app.result_complete
        assert app.pipeline.calls["select"] == calls + 1
        rows = app.stage_rows()
        assert rows["select"][:2] == ("select_min_standoff", "done")
        assert {status for _, status, _ in rows.values()} <= {"done", "cached"}
        sel = app.result.artifacts["selection"]
        assert sel.method == "min_standoff" and sel.chosen.tolist() == keep.tolist()
        assert app.results.table("viewpoints").row_count == len(keep)
        assert sorted(app.result.artifacts["tour"].order.tolist()) == keep.tolist()
        assert f"{len(keep)} views" in app.status_text
        # the sidebar line of select names the plugin's stage without the kind prefix (in full
        # on a wide terminal); the panel under it names the stage in full
        index = app.sidebar.kinds.index("select")
        width = max(app.sidebar.scrollable_content_region.width, 30)
        line = app.sidebar.get_option_at_index(index).prompt
        assert line == row_text("select", "select_min_standoff", "done", "-", width)
        assert str(line).split()[1] == "min_standoff"
        assert app.params.border_title == "select: select_min_standoff"
        assert [(a.do, a.args) for a in app.journal.actions] == [
            ("open", {"path": part}),
            ("use", {"kind": "view", "name": "view_recursive"}),
            ("use", {"kind": "select", "name": "select_min_standoff"}),
            ("set", {"key": "select.min_standoff", "value": STANDOFF}),
        ]
