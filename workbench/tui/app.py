"""The terminal workbench: ``workbench [PART]`` (DESIGN.md 5).

Everything comes from the plugin registry: the sidebar lists every stage kind of
:data:`workbench.api.KINDS` that has an implementation, the parameters panel shows what the
chosen implementation declares, and the palette offers every implementation. Stages run in
a thread worker on a snapshot of the pipeline's settings, so the screen never waits for them
and the user can keep editing; a change cancels the running re-plan and starts a new one
(at once, or debounced when changes come in a burst). Every user action goes through
:class:`workbench.script.Journal`.
"""

from __future__ import annotations

import asyncio
import copy
import math
import sys
import threading
import time
from functools import partial
from pathlib import Path

from textual.app import App
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.screen import ModalScreen
from textual.timer import Timer
from textual.widgets import Footer, Label, OptionList, ProgressBar

from ..api import KINDS, Progress
from ..errors import Cancelled, InputError, PluginError, WorkbenchError
from ..export import export
from ..pipeline import Pipeline, RunResult, StageRecord
from ..plugins import Registry, load_registry
from ..script import Journal
from .calibscreen import CalibScreen
from .commands import WorkbenchCommands
from .dialogs import ChoiceDialog, ErrorDialog, PromptDialog
from .helpscreen import HelpScreen
from .paramspanel import ParamInput, ParamsPanel, format_value
from .results import ResultsPane
from .sidebar import PipelineSidebar, format_seconds
from .view3d import View3D, scene_from

DEBOUNCE = 0.3
"""A change that follows another within this many seconds waits as long for the next one before
its re-plan starts (a burst re-plans once, after its last change); a change after a quiet spell
re-plans at once."""

BUNDLED_SAMPLE = Path(__file__).resolve().parents[2] / "sample_parts" / "bpillar.wrl"

PROGRESS_HZ = 5
"""Times a second the sidebar, status line and progress bar show a running re-plan's state."""

SIDEBAR_NARROW, SIDEBAR_WIDE, WIDE_TERMINAL = 36, 44, 110
"""Sidebar width in columns, below and from the terminal width WIDE_TERMINAL."""

SCREEN_ACTIONS = frozenset({"open", "run", "export", "save_script", "cancel", "help", "focus_pane", "calibrate"})
"""Main-screen actions, disabled while a dialog is open (their keys then reach the dialog)."""


def snapshot(pipe: Pipeline) -> Pipeline:
    """A copy of ``pipe`` with its own choices and values that shares its result cache and
    call counter, so a worker thread can run it while the user keeps editing ``pipe``."""
    snap = copy.copy(pipe)
    snap.choices = dict(pipe.choices)
    snap.values = dict(pipe.values)
    return snap


def default_export_folder(label: str) -> str:
    """``out/<part name without suffixes>``: ``large.wrl.gz`` exports to ``out/large``."""
    return str(Path("out") / Path(label).name.split(".")[0])


def status_line(artifacts: dict) -> str:
    """Counts of the headline results of a run, e.g. ``9 patches · 18 views · 100.0 % covered``."""
    parts = []
    if "patches" in artifacts:
        parts.append(f"{len(artifacts['patches'])} patches")
    views = artifacts.get("selection") or artifacts.get("viewpoints")
    if views is not None:
        parts.append(f"{len(views)} views")
    if "coverage" in artifacts:
        parts.append(f"{artifacts['coverage'].area_percent:.1f} % covered")
    return " · ".join(parts)


class RunProgress(Message):
    """A stage's warning (``fraction < 0``), posted from the worker thread."""

    def __init__(self, token: object, stage: str, fraction: float, message: str):
        super().__init__()
        self.token, self.stage, self.fraction, self.message = token, stage, fraction, message


class WorkbenchApp(App):
    """The interactive workbench.

    Parameters
    ----------
    part : str, optional
        Part file opened (and planned) at start, as the user wrote it.
    registry : Registry, optional
        Defaults to :func:`workbench.plugins.load_registry`; tests inject plugins here.
    freeze_times : bool
        Show ``-`` instead of stage seconds and keep timings out of the log (snapshots).
    cursor_blink : bool
        Blink the cursor of text inputs (snapshots turn it off).
    debounce : float
        :data:`DEBOUNCE`, for tests.
    """

    CSS_PATH = "app.tcss"
    TITLE = "Inspection Workbench"
    COMMANDS = App.COMMANDS | {WorkbenchCommands}
    BINDINGS = [
        Binding("f1", "help", "Help", priority=True),
        Binding("question_mark", "help", "Help"),
        Binding("ctrl+o", "open", "Open", priority=True),
        Binding("ctrl+r,f5", "run", "Run", priority=True),
        Binding("ctrl+e", "export", "Export", priority=True),
        Binding("ctrl+s", "save_script", "Save script", priority=True),
        Binding("escape", "cancel", "Cancel"),
        Binding("f2", "focus_pane('sidebar')", "Go to the pipeline", show=False, priority=True),
        Binding("f3", "focus_pane('params')", "Go to the parameters", show=False, priority=True),
        Binding("f4", "focus_pane('view')", "Go to the 3-D view", show=False, priority=True),
        Binding("f6", "focus_pane('results')", "Go to the results", show=False, priority=True),
        Binding("f7", "calibrate", "Calibrate the cell", show=False, priority=True),
    ]

    def __init__(self, part: str | None = None, *, registry: Registry | None = None,
                 freeze_times: bool = False, cursor_blink: bool = True, debounce: float = DEBOUNCE):
        super().__init__()
        self.registry = registry if registry is not None else load_registry()
        self.pipeline = Pipeline(self.registry)
        self.journal = Journal()
        self.kinds = [k for k in KINDS if k in self.pipeline.choices]
        self.initial_part = part
        self.freeze_times = freeze_times
        self.cursor_blink = cursor_blink
        self.debounce = debounce
        self.result: RunResult | None = None
        """The artifacts on screen: the last finished run, or what a failed run got to."""
        self.result_pipe: Pipeline | None = None
        self.result_complete = False
        self.records: dict[str, StageRecord] = {}
        self.log_lines: list[str] = []
        self.runs_finished = 0
        self.exports_done = 0
        self._run_lock = threading.Lock()
        self._token: object | None = None
        self._progress: Progress | None = None
        self._last_change = -math.inf  # when a change last asked for a re-plan (monotonic s)
        self._latest: tuple | None = None  # the worker's latest progress report
        self._shown: tuple | None = None  # the report on screen
        self._run_pipe: Pipeline | None = None
        self._debounce_timer: Timer | None = None
        self._poll_timer: Timer | None = None
        self._pending_export: tuple[str, bool] | None = None
        self._exporting = 0
        self._journal_run = False

    # -- layout ----------------------------------------------------------------------------
    def compose(self):
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield PipelineSidebar(self.kinds, id="sidebar")
                yield ParamsPanel(self.set_param, id="params")
            with Vertical(id="right"):
                yield View3D(id="view")
                yield ResultsPane(self.highlight_key, id="results")
        with Horizontal(id="statusbar"):
            yield Label("no part open: ctrl+o", id="status")
            yield ProgressBar(total=100, show_eta=False, id="progress")
        yield Footer()

    @property
    def sidebar(self) -> PipelineSidebar:
        return self.query_one("#sidebar", PipelineSidebar)

    @property
    def params(self) -> ParamsPanel:
        return self.query_one("#params", ParamsPanel)

    @property
    def view(self) -> View3D:
        return self.query_one("#view", View3D)

    @property
    def results(self) -> ResultsPane:
        return self.query_one("#results", ResultsPane)

    @property
    def status_text(self) -> str:
        return str(self.query_one("#status", Label).content)

    def set_status(self, text: str) -> None:
        """Show ``text`` in the status line; its size is fixed by the stylesheet, so no layout
        pass (which re-arranges the whole screen) follows, however often a run reports."""
        self.query_one("#status", Label).update(text, layout=False)

    @property
    def busy(self) -> bool:
        """A run is queued or running, or an export is due or being written."""
        return self._progress is not None or self._debounce_timer is not None \
            or self._pending_export is not None or self._exporting > 0

    async def wait_idle(self, timeout: float = 60.0) -> bool:
        """Wait until the app is not :attr:`busy` (for tests and headless scripts that drive
        it in its own event loop); False if still busy after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while self.busy and time.monotonic() < deadline:
            await asyncio.sleep(0.005)
        return not self.busy

    def on_resize(self, event) -> None:
        # wide terminals give the sidebar room for longer implementation names
        self.query_one("#left").styles.width = SIDEBAR_WIDE if event.size.width >= WIDE_TERMINAL else SIDEBAR_NARROW

    def on_mount(self) -> None:
        self.sidebar.border_title = "Pipeline"
        self.sidebar.border_subtitle = "enter: implementation"
        self.view.border_title = "3-D view"
        self.view.border_subtitle = "arrows orbit · +/- zoom · wasd pan · r reset"
        self.results.border_title = "Results"
        for problem in self.registry.problems:
            self.log_message(f"plugin problem: {problem}")
        if self.registry.problems:
            self.notify(f"{len(self.registry.problems)} plugin problem(s): see the log tab",
                        severity="warning")
        self.refresh_sidebar()
        start = "merge" if "merge" in self.kinds else self.kinds[0]
        self.sidebar.highlighted = self.kinds.index(start)
        self.sidebar.focus()
        if self.initial_part:
            self.open_part(self.initial_part)

    def on_unmount(self) -> None:
        if self._progress is not None:
            self._progress.cancel()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in SCREEN_ACTIONS and isinstance(self.screen, ModalScreen):
            return False
        return True

    # -- log and errors --------------------------------------------------------------------
    def log_message(self, text: str) -> None:
        self.log_lines.append(text)
        self.results.log_widget.write(text)

    def show_error(self, message: str) -> None:
        self.log_message(f"error: {message}")
        self.push_screen(ErrorDialog(message))

    # -- sidebar and parameters ------------------------------------------------------------
    def _fingerprints(self) -> dict[str, str]:
        try:
            return self.pipeline.fingerprints()
        except WorkbenchError:
            return {}

    def stage_rows(self) -> dict[str, tuple[str, str, str]]:
        """kind -> (implementation, status, seconds) as the sidebar shows them.

        A stage whose last result no longer matches the current settings (its fingerprint
        changed) is ``stale``; while a run is on, its live records show what it is doing.
        """
        now = self._fingerprints()
        live = self._run_pipe.records if self._run_pipe is not None else {}
        rows = {}
        for kind in self.kinds:
            rec = live.get(kind)
            if rec is None or rec.status == "pending":
                rec = self.records.get(kind)
            if rec is None:
                status, seconds = "pending", None
            else:
                status = rec.status
                seconds = rec.seconds if status in ("done", "cached") else None
                if status in ("done", "cached", "failed") and rec.fingerprint != now.get(kind):
                    status, seconds = "stale", None
            rows[kind] = (self.pipeline.choices[kind], status, format_seconds(seconds, self.freeze_times))
        return rows

    def refresh_sidebar(self) -> None:
        self.sidebar.show(self.stage_rows())

    async def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        if event.option_list is self.sidebar and event.option.id:
            await self.show_params(event.option.id)

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        if event.option_list is self.sidebar and event.option.id:
            self.choose_implementation(event.option.id)

    async def show_params(self, kind: str) -> None:
        stage = self.pipeline.stage(kind)
        await self.params.show(kind, stage.name, self.pipeline.declared(kind), self.pipeline.params_of(kind))

    def choose_implementation(self, kind: str) -> None:
        options = [(s.name, s.help) for s in self.registry.stages_of(kind)]

        def chosen(name: str | None) -> None:
            if name is not None:
                self.use(kind, name)

        self.push_screen(ChoiceDialog(f"{kind} implementation", options, self.pipeline.choices[kind]), chosen)

    def use(self, kind: str, name: str) -> None:
        """Switch ``kind`` to implementation ``name``; journaled, then re-plans."""
        if self.pipeline.choices.get(kind) == name:
            return
        try:
            self.pipeline.choose(kind, name)
        except InputError as exc:
            self.show_error(str(exc))
            return
        self.journal.record_use(kind, name)
        self.log_message(f"use {kind} = {name}")
        self.refresh_sidebar()
        if self.params.kind == kind:
            self.call_later(self.show_params, kind)
        self.request_run()

    def set_param(self, key: str, text: str) -> str | None:
        """Validate and apply ``key = text``; returns the error message, or None when applied.

        A valid new value is journaled, marks the stages whose fingerprint it changes stale,
        and (debounced) re-plans them.
        """
        old = self.pipeline.all_parameters().get(key)
        try:
            value = self.pipeline.set(key, text)
        except InputError as exc:  # a ParameterError, or an unknown stage kind
            return str(exc)
        if type(value) is type(old) and value == old:
            return None
        self.journal.record_set(key, value)
        self.log_message(f"set {key} = {format_value(value)}")
        self.refresh_sidebar()
        self.request_run()
        return None

    # -- running ---------------------------------------------------------------------------
    def request_run(self, delay: float | None = None) -> None:
        """Cancel the running re-plan and start a new one after ``delay``; by default at once
        after a quiet spell, else after the debounce (see :data:`DEBOUNCE`)."""
        if self.pipeline.part is None:
            return
        if delay is None:
            now = time.monotonic()
            delay = self.debounce if now - self._last_change < self.debounce else 0.0
            self._last_change = now
        if self._progress is not None:
            self._progress.cancel()
            self._token = None  # the cancelled run's outcome no longer matters
        if self._debounce_timer is not None:
            self._debounce_timer.stop()
            self._debounce_timer = None
        if delay > 0:
            self._debounce_timer = self.set_timer(delay, self._start_run)
        else:
            self._start_run()

    def _start_run(self) -> None:
        self._debounce_timer = None
        if self._progress is not None:
            self._progress.cancel()
        token = object()
        snap = snapshot(self.pipeline)
        progress = Progress(partial(self._sink, token))
        self._token, self._progress, self._run_pipe = token, progress, snap
        self._latest = self._shown = None
        self.set_status("running…")
        self.query_one("#progress", ProgressBar).update(progress=0)
        if self._poll_timer is None:
            self._poll_timer = self.sidebar.set_interval(1.0 / PROGRESS_HZ, self._show_running)
        self.run_worker(partial(self._work, token, snap, progress), thread=True, group="run",
                        exit_on_error=False)

    def _sink(self, token: object, stage: str, fraction: float, message: str) -> None:
        """Progress sink, called in the worker thread. A warning is queued for the log at once
        (``post_message`` is thread-safe); a progress report is only kept, for
        :meth:`_show_running`: every redraw takes the screen's time, and with it the GIL the
        worker needs."""
        if fraction < 0:
            self.post_message(RunProgress(token, stage, fraction, message))
        else:
            self._latest = (token, stage, fraction, message)

    def _show_running(self) -> None:
        """PROGRESS_HZ times a second while a run is on: the sidebar and the latest report."""
        self.refresh_sidebar()
        latest = self._latest
        if latest is not None and latest is not self._shown:
            self._shown = latest
            self._on_progress(*latest)

    def on_run_progress(self, event: "RunProgress") -> None:
        self._on_progress(event.token, event.stage, event.fraction, event.message)

    def _on_progress(self, token: object, stage: str, fraction: float, message: str) -> None:
        if fraction < 0:
            self.log_message(f"{stage}: {message}")
            return
        if token is self._token and self._progress is not None:  # a report may arrive after the end
            self.set_status(f"{stage} {fraction * 100:3.0f}% {message}")
            self.query_one("#progress", ProgressBar).update(progress=100 * fraction)

    def _work(self, token: object, snap: Pipeline, progress: Progress) -> None:
        """The worker thread: one run at a time, on the snapshot of the settings."""
        with self._run_lock:
            if progress.cancelled:
                self.call_from_thread(self._run_failed, token, {}, None, Cancelled("superseded"))
                return
            try:
                result = snap.run(progress=progress)
            except Exception as exc:  # every failure is shown; none ends the app
                records = dict(snap.records)
                self.call_from_thread(self._run_failed, token, records, self._partial(snap, records), exc)
            else:
                self.call_from_thread(self._run_done, token, snap, result)

    @staticmethod
    def _partial(snap: Pipeline, records: dict[str, StageRecord]) -> tuple[Pipeline, RunResult] | None:
        """The cached results of the stages that finished before a run stopped."""
        finished = []
        for kind, rec in records.items():
            if rec.status not in ("done", "cached"):
                break
            finished.append(kind)
        if not finished:
            return None
        try:
            return snap, snap.run(upto=finished[-1])
        except WorkbenchError:
            return None

    def _end_run(self, records: dict[str, StageRecord]) -> None:
        self._progress = self._run_pipe = None
        if self._poll_timer is not None:
            self._poll_timer.stop()
            self._poll_timer = None
        merged = dict(self.records)
        merged.update({k: r for k, r in records.items() if r.status != "pending" or k not in merged})
        self.records = merged
        self.refresh_sidebar()

    def _run_done(self, token: object, snap: Pipeline, result: RunResult) -> None:
        if token is not self._token:
            return
        self._end_run(result.records)
        self._show(snap, result, complete=True)
        self.runs_finished += 1
        line = status_line(result.artifacts)
        self.set_status(f"ready: {line}")
        self.query_one("#progress", ProgressBar).update(progress=100)
        took = "" if self.freeze_times else f" in {sum(result.timings.values()):.2f} s"
        self.log_message(f"run finished{took}: {line}")
        for warning in result.warnings:
            self.log_message(f"warning: {warning}")
        if self._journal_run:
            self._journal_run = False
            self.journal.record_run()
        if self._pending_export is not None and self._debounce_timer is None:
            folder, render = self._pending_export
            self._pending_export = None
            self._start_export(folder, render)

    def _run_failed(self, token: object, records: dict[str, StageRecord],
                    partial_result: tuple[Pipeline, RunResult] | None, exc: BaseException) -> None:
        if token is not self._token:
            return
        self._end_run(records)
        if partial_result is not None:
            self._show(*partial_result, complete=False)
        self.query_one("#progress", ProgressBar).update(progress=0)
        self._drop_pending_export()
        if isinstance(exc, Cancelled):
            self.set_status("cancelled")
            self.log_message(f"cancelled: {exc}")
        elif isinstance(exc, PluginError):
            self.set_status(f"failed: {exc.stage or 'a stage'} ({exc.plugin})")
            self.log_message(f"error: {exc}")
            self.notify(str(exc), title="Plugin failed", severity="error")
        elif isinstance(exc, InputError):
            self.set_status("failed: bad input")
            self.show_error(str(exc))
        else:
            self.set_status("failed")
            self.show_error(f"{type(exc).__name__}: {exc}")

    def _show(self, snap: Pipeline, result: RunResult, complete: bool) -> None:
        self.result, self.result_pipe, self.result_complete = result, snap, complete
        self.highlight_key(None)
        self.view.set_scene(scene_from(result.artifacts))
        self.results.show(result.artifacts, result.records)

    def highlight_key(self, key: str | None) -> None:
        """Highlight the patch or viewpoint of a results row key (``patch:3``, ``view:7``)."""
        what, _, ident = (key or "").partition(":")
        highlight = (what, int(ident)) if what in ("patch", "view") and ident.isdigit() else None
        self.view.set_highlight(highlight)
        name = Path(self.pipeline.part.label).name if self.pipeline.part else "3-D view"
        self.view.border_title = name if highlight is None else f"{name} · {what} {ident}"

    # -- user actions ----------------------------------------------------------------------
    def open_part(self, path: str) -> None:
        """Open the part file ``path`` (as typed: relative to the working folder) and plan it."""
        try:
            self.pipeline.open(path, label=path)
        except InputError as exc:
            self.show_error(str(exc))
            return
        self.journal.record_open(path)
        self.log_message(f"open {path}")
        self.result, self.result_pipe, self.result_complete = None, None, False
        self.view.border_title = Path(path).name
        self.view.set_scene(None)
        self.refresh_sidebar()
        self.request_run(0)

    def action_open(self) -> None:
        current = self.pipeline.part.label if self.pipeline.part else ""

        def opened(path: str | None) -> None:
            if path:
                self.open_part(path)

        self.push_screen(PromptDialog("Open part file", current, "a .wrl, .wrl.gz, .stl, .obj, .ply, "
                                      ".off or .glb file; enter: open"), opened)

    def action_run(self) -> None:
        if self.pipeline.part is None:
            self.show_error("no part open: press ctrl+o to open one")
            return
        self._journal_run = True
        self.request_run(0)

    def action_cancel(self) -> None:
        """Cancel the running stage, or the re-plan waiting for its debounce."""
        pending = self._debounce_timer is not None
        if pending:
            self._debounce_timer.stop()
            self._debounce_timer = None
        if self._progress is None and not pending:
            self.notify("nothing is running")
            return
        if self._progress is not None:
            self._progress.cancel()
        if self._token is not None and self._progress is not None:
            self.log_message("cancel requested")
            return  # the worker stops at the stage's next progress report; _run_failed follows
        self._end_run({})  # nothing will report back: the run was already superseded or not started
        self._drop_pending_export()
        self.set_status("cancelled")
        self.log_message("cancelled")

    def _drop_pending_export(self) -> None:
        if self._pending_export is not None:
            self.log_message(f"export to {self._pending_export[0]} not done: the run did not finish")
            self._pending_export = None

    def action_export(self, render: bool = False) -> None:
        if self.pipeline.part is None:
            self.show_error("no part open: press ctrl+o to open one")
            return

        def chosen(folder: str | None) -> None:
            if folder:
                self.export_to(folder, render)

        title = "Export with renders to folder" if render else "Export to folder"
        self.push_screen(PromptDialog(title, default_export_folder(self.pipeline.part.label)), chosen)

    def export_to(self, folder: str, render: bool = False) -> None:
        """Export through :func:`workbench.export.export`, after the run when one is due."""
        current = (self.result_complete and self._progress is None and self._debounce_timer is None
                   and {k: r.fingerprint for k, r in self.result.records.items()} == self._fingerprints())
        if current:
            self._start_export(folder, render)
            return
        self._pending_export = (folder, render)
        self.log_message(f"export to {folder} waits for the run to finish")
        if self._progress is None and self._debounce_timer is None:
            self.request_run(0)

    def _start_export(self, folder: str, render: bool) -> None:
        snap, result = self.result_pipe, self.result
        self.set_status(f"exporting to {folder}…")
        self._exporting += 1

        def work() -> None:
            try:
                paths = export(snap, result, folder, render=render)
            except (WorkbenchError, OSError) as exc:
                self.call_from_thread(self._export_failed, f"{folder}: export failed: {exc}")
            else:
                self.call_from_thread(self._exported, folder, render, paths)

        self.run_worker(work, thread=True, group="export", exit_on_error=False)

    def _export_failed(self, message: str) -> None:
        self._exporting -= 1
        self.show_error(message)

    def _exported(self, folder: str, render: bool, paths: list[Path]) -> None:
        self._exporting -= 1
        self.journal.record_export(folder, render)
        self.exports_done += 1
        for p in paths:
            self.log_message(f"wrote {p}")
        line = status_line(self.result.artifacts) if self.result else ""
        self.set_status(f"exported {len(paths)} files to {folder}: {line}")

    def action_save_script(self) -> None:
        stem = Path(self.pipeline.part.label).name.split(".")[0] if self.pipeline.part else "session"
        self.push_screen(PromptDialog("Save session script", f"{stem}.toml",
                                      "TOML; replay with: workbench --script FILE"),
                         lambda path: path and self.save_script(path))

    def save_script(self, path: str) -> None:
        """Write the journal to ``path`` (atomically)."""
        try:
            self.journal.save(path)
        except OSError as exc:
            self.show_error(f"{path}: {exc.strerror or exc}")
            return
        self.log_message(f"saved script {path} ({len(self.journal.actions)} actions)")
        relative = [a.args["path"] for a in self.journal.actions
                    if a.do == "open" and not Path(a.args["path"]).is_absolute()]
        if relative and Path(path).resolve().parent != Path.cwd():
            self.log_message(f"note: replay reads {relative[-1]} relative to the script's folder")
        self.notify(f"saved {path}")

    def action_help(self) -> None:
        self.push_screen(HelpScreen())

    def action_calibrate(self) -> None:
        self.push_screen(CalibScreen())

    def action_focus_pane(self, pane: str) -> None:
        if pane == "params":
            inputs = list(self.params.query(ParamInput))
            (inputs[0] if inputs else self.sidebar).focus()
        elif pane == "results":
            self.results.focus_table()
        else:
            self.query_one(f"#{pane}").focus()


def run(part: str | None = None) -> int:
    """Run the app on ``part`` (the bundled sample when None and present); returns the exit code."""
    if part is None and BUNDLED_SAMPLE.is_file():
        part = str(BUNDLED_SAMPLE)
    app = WorkbenchApp(part)
    app.run()
    return app.return_code or 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1] if len(sys.argv) > 1 else None))
