"""The sweep screen (palette: "Sweep parameters…"): a grid of up to two numeric parameters
around the current values, run through :mod:`workbench.batch` on a LocalCluster in a thread
worker, the results in a table sortable by any column; enter on a row loads that run's
parameters into the main pipeline (each through the app's journaled ``set_param``)."""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, DataTable, Label, ProgressBar, Select

from .. import batch
from ..errors import InputError, WorkbenchError
from ..params import Param
from .paramspanel import WorkbenchInput, format_value
from .sorting import SortsTable

RESULT_COLUMNS = ("patches", "viewpoints", "coverage_percent", "reach_fraction", "route_length",
                  "seconds", "status")
HEADINGS = {"coverage_percent": "covered %", "reach_fraction": "reach", "route_length": "route m",
            "seconds": "s"}


def numeric_params(app) -> dict[str, tuple[Param, Any]]:
    """``kind.param -> (declaration, current value)`` of every int and float parameter of the
    active stages."""
    pipe = app.pipeline
    out = {}
    for kind in pipe.active_kinds():
        values = pipe.params_of(kind)
        for p in pipe.stage(kind).params:
            if p.type in ("int", "float"):
                out[f"{kind}.{p.name}"] = (p, values[p.name])
    return out


def grid_values(param: Param, centre: float, step: float, count: int) -> list[float | int]:
    """``count`` values ``step`` apart with ``centre`` among them (the middle one for an odd
    count, the lower middle for an even one), kept within the declared range, duplicates
    dropped. InputError for a step or count that gives no grid."""
    if count < 1 or count > 50:
        raise InputError("count must be 1 to 50", path=param.name)
    if count > 1 and not step > 0:
        raise InputError("step must be positive", path=param.name)
    values = []
    for i in range(count):
        v = centre + step * (i - (count - 1) // 2)
        if param.min is not None:
            v = max(v, param.min)
        if param.max is not None:
            v = min(v, param.max)
        values.append(round(v) if param.type == "int" else round(v, 12))
    return list(dict.fromkeys(values))


def cell_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return format_value(value)


class SweepScreen(SortsTable, ModalScreen[None]):
    """Choose up to two parameters, a step and a count each; run; sort; load a row."""

    BINDINGS = [
        Binding("escape", "close", "Close / cancel"),
        Binding("ctrl+r", "run_sweep", "Run sweep", priority=True),
        Binding("s", "sort", "Sort by column"),
    ]
    DEFAULT_CSS = """
    SweepScreen > Vertical { width: 100%; height: 100%; border: round $accent; padding: 0 1; }
    SweepScreen .sweep-line { height: 3; }
    SweepScreen Select { width: 30; }
    SweepScreen Label { padding: 1 1 0 1; }
    SweepScreen WorkbenchInput { width: 10; }
    SweepScreen #sweep-out { width: 1fr; }
    SweepScreen #sweep-table { height: 1fr; }
    SweepScreen #sweep-status-line { height: 1; }
    SweepScreen #sweep-status { padding: 0 1; height: 1; width: 1fr; text-wrap: nowrap; text-overflow: ellipsis; }
    SweepScreen #sweep-progress { width: auto; }
    SweepScreen #sweep-progress Bar { width: 14; }
    """

    def __init__(self, workers: int | None = None):
        super().__init__()
        self.default_workers = workers or os.cpu_count() or 1
        self.rows: dict[str, dict] = {}
        self.stop: threading.Event | None = None
        self.sort_state: tuple[str, bool] | None = None
        self.columns: list[str] = []
        self.finished = 0
        self.out = ""

    def compose(self):
        params = numeric_params(self.app)
        names = list(params)
        first = "merge.theta_th" if "merge.theta_th" in params else (names[0] if names else Select.NULL)
        options = [(f"{k} = {format_value(v)}", k) for k, (_, v) in params.items()]
        part = Path(self.app.pipeline.part.label)
        with Vertical() as box:
            box.border_title = f"Sweep parameters · {part.name}"
            box.border_subtitle = "ctrl+r run · s sort by column · enter load row · escape close"
            for i, value in ((1, first), (2, Select.NULL)):
                with Horizontal(classes="sweep-line"):
                    yield Select(options, value=value, prompt="(none)", id=f"sweep-param{i}")
                    yield Label("step")
                    yield WorkbenchInput(self._default_step(params, value), id=f"sweep-step{i}")
                    yield Label("count")
                    yield WorkbenchInput("3" if i == 1 else "1", id=f"sweep-count{i}")
            with Horizontal(classes="sweep-line"):
                yield Label("workers")
                yield WorkbenchInput(str(self.default_workers), id="sweep-workers")
                yield Label("out")
                yield WorkbenchInput(str(Path("out") / "sweep" / part.name.split(".")[0]), id="sweep-out")
                yield Button("Run", id="sweep-run", variant="primary")
            with Horizontal(id="sweep-status-line"):
                yield Label("choose the parameters, then ctrl+r", id="sweep-status")
                yield ProgressBar(total=1, show_eta=False, id="sweep-progress")
            yield DataTable(id="sweep-table", cursor_type="cell", zebra_stripes=True)

    @staticmethod
    def _default_step(params: dict, key) -> str:
        if key not in params:
            return ""
        param, value = params[key]
        step = abs(value) * 0.2 if value else 1.0
        return format_value(max(1, round(step)) if param.type == "int" else float(f"{step:.2g}"))

    def on_mount(self) -> None:
        self.query_one("#sweep-param1", Select).focus()

    def on_select_changed(self, event: Select.Changed) -> None:
        i = event.select.id[-1]
        step = self.query_one(f"#sweep-step{i}", WorkbenchInput)
        step.value = self._default_step(numeric_params(self.app), event.value)

    @property
    def table(self) -> DataTable:
        return self.query_one("#sweep-table", DataTable)

    def status(self, text: str) -> None:
        self.query_one("#sweep-status", Label).update(text)

    @property
    def running(self) -> bool:
        return self.stop is not None

    # -- the grid and the run --------------------------------------------------------------
    def grid(self) -> dict[str, list]:
        """The chosen axes as ``key -> values``; InputError for a bad step or count."""
        params = numeric_params(self.app)
        grid: dict[str, list] = {}
        for i in (1, 2):
            key = self.query_one(f"#sweep-param{i}", Select).value
            if key is Select.NULL or key not in params:
                continue
            if key in grid:
                raise InputError("the same parameter is chosen twice", path=key)
            param, centre = params[key]
            try:
                step = float(self.query_one(f"#sweep-step{i}", WorkbenchInput).value or 0)
                count = int(self.query_one(f"#sweep-count{i}", WorkbenchInput).value)
            except ValueError:
                raise InputError("step must be a number and count an integer", path=key) from None
            grid[key] = grid_values(param, centre, step, count)
        if not grid:
            raise InputError("choose a parameter to sweep")
        return grid

    def action_run_sweep(self) -> None:
        if self.running:
            self.app.notify("the sweep is running")
            return
        try:
            grid = self.grid()
            workers = int(self.query_one("#sweep-workers", WorkbenchInput).value)
            if workers < 1:
                raise ValueError
        except InputError as exc:
            self.status(f"error: {exc}")
            return
        except ValueError:
            self.status("error: workers must be a positive integer")
            return
        pipe = self.app.pipeline
        current = pipe.all_parameters()
        base = [(k, v) for k, v in pipe.values.items() if k in current and k not in grid]
        runs = batch.plan_runs([pipe.part.label], grid, sets=base, uses=list(pipe.choices.items()))
        out = self.out = self.query_one("#sweep-out", WorkbenchInput).value.strip() or "out/sweep"
        self.rows, self.finished, self.sort_state = {}, 0, None
        self.columns = ["run", *grid, *RESULT_COLUMNS]
        self.table.clear(columns=True)
        for col in self.columns:
            self.table.add_column(HEADINGS.get(col, col.partition(".")[2] or col), key=col)
        self.query_one("#sweep-progress", ProgressBar).update(total=len(runs), progress=0)
        self.status(f"starting {workers} workers for {len(runs)} runs…")
        stop = self.stop = threading.Event()
        self.app.log_message(f"sweep: {len(runs)} runs of {', '.join(grid)} -> {out}")
        self.run_worker(lambda: self._work(runs, out, workers, stop), thread=True, group="sweep",
                        exit_on_error=False)

    def _work(self, runs: list[batch.Run], out: str, workers: int, stop: threading.Event) -> None:
        """The worker thread: the batch on its own LocalCluster."""
        def on_row(row: dict, done: int, total: int) -> None:
            self.app.call_from_thread(self.add_row, row, done, total)

        try:
            result = batch.run_batch(runs, out, workers=workers, on_row=on_row, stop=stop)
        except (WorkbenchError, OSError) as exc:
            self.app.call_from_thread(self.done, None, f"sweep failed: {exc}")
        except Exception as exc:  # a cluster that cannot start: shown, the app goes on
            self.app.call_from_thread(self.done, None, f"sweep failed: {type(exc).__name__}: {exc}")
        else:
            self.app.call_from_thread(self.done, result, "")

    def add_row(self, row: dict, done: int, total: int) -> None:
        self.rows[row["run"]] = row
        cells = [row["run"]] + [cell_text(row["parameters"].get(k) if k in row["parameters"] else row.get(k))
                                for k in self.columns[1:]]
        self.table.add_row(*cells, key=row["run"])
        if self.sort_state is not None:
            self._apply_sort()
        self.query_one("#sweep-progress", ProgressBar).update(progress=done)
        self.status(f"{done}/{total} runs")

    def done(self, result: batch.BatchResult | None, error: str) -> None:
        self.stop = None
        self.finished += 1
        if result is None:
            self.status(error)
            self.app.log_message(error)
            return
        ok = len(result.rows) - result.failed
        text = f"{ok} ok, {result.failed} failed in {result.seconds:.1f} s: {self.out}/results.csv"
        self.status(text)
        self.app.log_message(f"sweep: {text}")
        self.table.focus()


    def on_data_table_cell_selected(self, event: DataTable.CellSelected) -> None:
        event.stop()
        self.load(event.cell_key.row_key.value)

    def load(self, run: str) -> None:
        """Set the run's parameters in the main pipeline (journaled, then re-planned)."""
        row = self.rows[run]
        errors = [e for e in (self.app.set_param(k, format_value(v)) for k, v in row["parameters"].items()) if e]
        if errors:
            self.status(f"error: {errors[0]}")
            return
        self.app.notify(f"loaded the parameters of {run}")
        if self.app.params.kind is not None:
            self.app.call_later(self.app.show_params, self.app.params.kind)
        self.dismiss(None)

    def action_close(self) -> None:
        if self.running:
            self.stop.set()
            self.status("cancelling…")
            return
        self.dismiss(None)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.action_run_sweep()


def open_sweep(app) -> None:
    """The palette command: the sweep screen on the open part."""
    if app.pipeline.part is None:
        app.show_error("no part open: press ctrl+o to open one")
        return
    app.push_screen(SweepScreen())
