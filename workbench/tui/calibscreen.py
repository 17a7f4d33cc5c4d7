"""The calibration screen (palette: "Calibrate the cell…", or f7): robot localization from point
pairs, Tsai camera calibration (coplanar / non-coplanar) and hand/eye, on the files
``workbench calibrate`` reads. The task runs in a thread worker through
:mod:`workbench.calib.tasks`, the same functions the CLI calls; the screen shows the estimated
parameters, the summary statistics and the per-point residuals (worst first, sortable), and
writes the calibration file byte for byte as ``workbench calibrate ... --out FILE`` does."""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.validation import Function
from textual.widgets import Button, Checkbox, ContentSwitcher, DataTable, Input, Label, Select, Static

from ..calib import io as cio
from ..calib import tasks
from ..errors import InputError
from .paramspanel import WorkbenchInput, format_value
from .sorting import SortsTable

TASKS = (("Tsai camera calibration (RAC)", "tsai"), ("Robot localization (point pairs)", "localize"),
         ("Hand/eye (robot and camera poses)", "handeye"))
FUNCTIONS = {"tsai": "tsai_file", "localize": "localize_files", "handeye": "handeye_files"}
"""Task -> function of :mod:`workbench.calib.tasks` (looked up when the task runs)."""

TSAI_METHODS = ("auto", "coplanar", "non-coplanar")
LOCALIZE_METHODS = ("quaternion", "svd")
HANDEYE_METHODS = ("shah", "li", "park", "tsai", "horaud", "andreff", "daniilidis", "direct")
POSES = ("hand-in-base", "base-in-hand")
DEFAULT_OUT = "cell.toml"


@dataclass(frozen=True)
class Request:
    """A validated form: the task, the keyword arguments of its function and the equivalent
    ``workbench calibrate`` arguments (without ``--out``)."""

    task: str
    kwargs: dict
    argv: tuple[str, ...]

    def command(self, out: str | None = None) -> str:
        """The shell command that does the same, e.g. ``workbench calibrate tsai d.dat --out c.toml``."""
        return shlex.join(["workbench", "calibrate", *self.argv, *(["--out", out] if out else [])])


# -- what the screen shows (pure functions of a tasks.Outcome) --------------------------------
def _vec(values, digits: int = 4) -> str:
    return " ".join(f"{v:.{digits}f}" for v in values)


def _pose_lines(t, degrees, unit: str, indent: str = "", digits: int = 4) -> list[str]:
    """``tx ty tz`` then ``Rx Ry Rz`` (R = Rz Ry Rx, degrees), one a line."""
    return ([f"{indent}{name:<8}{v:.{digits}f} {unit}" for name, v in zip(("tx", "ty", "tz"), t)]
            + [f"{indent}{name:<8}{v:.4f} deg" for name, v in zip(("Rx", "Ry", "Rz"), degrees)])


def parameter_lines(outcome: tasks.Outcome) -> list[str]:
    """The estimated parameters, one ``name  value unit`` a line."""
    res, u = outcome.result, outcome.units
    if outcome.task == "tsai":
        kind = "coplanar" if res.coplanar else "non-coplanar"
        fx, fy = res.K[0, 0], res.K[1, 1]
        return [f"Tsai RAC, {kind}", f"{len(res.world)} points, {'converged' if res.nfev else 'Willson stop'}",
                f"f       {res.f:.6f} {u}", f"kappa1  {res.kappa1:.6e} 1/{u}²", f"sx      {res.sx:.7f}",
                f"Cx, Cy  {res.Cx:.4f}, {res.Cy:.4f} px", *_pose_lines(res.T, np.degrees(res.rpy), u),
                f"fx, fy  {fx:.3f}, {fy:.3f} px", f"refined {' '.join(res.optimized)}"]
    if outcome.task == "localize":
        axis, angle = res.axis_angle
        return [f"Localization ({res.method})", f"{len(res.errors)} points, T_world_base",
                *_pose_lines(res.t, tasks.rpy_degrees(res.R), u), f"axis    {_vec(axis)}",
                f"angle   {np.degrees(angle):.4f} deg"]
    X = res.T_hand_camera
    lines = [f"Hand/eye ({res.method})", f"{len(res.rotation_residuals)} stations", "T_hand_camera",
             *_pose_lines(X[:3, 3] * 1e3, tasks.rpy_degrees(X), "mm", "  ", 3)]
    W = outcome.calibration.T_world_base
    if W is not None:
        lines += ["T_world_base", *_pose_lines(W[:3, 3] * 1e3, tasks.rpy_degrees(W), "mm", "  ", 3)]
    return lines


def _stats(label: str, e: np.ndarray, unit: str, digits: int = 4) -> str:
    return (f"{label}: mean {e.mean():.{digits}f}  rms {np.sqrt(np.mean(e ** 2)):.{digits}f}  "
            f"max {e.max():.{digits}f} {unit}")


def summary_text(outcome: tasks.Outcome) -> str:
    """Residual statistics: reprojection (px) and object space (world units) for Tsai; point
    distance for localization; station spread (deg, mm) for hand/eye."""
    res, u = outcome.result, outcome.units
    if outcome.task == "tsai":
        return "\n".join([_stats("reprojection", res.reprojection_errors, "px"),
                          _stats("object space", res.object_errors, u)])
    if outcome.task == "localize":
        return _stats("point residual", res.errors, u)
    return "\n".join([_stats("rotation spread", res.rotation_residuals, "deg"),
                      _stats("translation spread", res.translation_residuals * 1e3, "mm")])


def residual_table(outcome: tasks.Outcome) -> tuple[list[tuple[str, str]], np.ndarray, str]:
    """Columns ``(key, heading)``, a (n, columns) float array of rows (the first column is the
    1-based point or station number) and the key of the column that ranks them (worst first)."""
    res, u = outcome.result, outcome.units
    if outcome.task == "tsai":
        cols = [("n", "#"), ("err", "err px"), ("obj", f"obj {u}"), ("dXf", "dXf px"), ("dYf", "dYf px"),
                ("Xf", "Xf"), ("Yf", "Yf"), ("xw", "xw"), ("yw", "yw"), ("zw", "zw")]
        data = np.column_stack([res.reprojection_errors, res.object_errors, res.image_residuals, res.image,
                                res.world])
    elif outcome.task == "localize":
        cols = [("n", "#"), ("err", f"err {u}"), ("dx", f"dx {u}"), ("dy", f"dy {u}"), ("dz", f"dz {u}")]
        data = np.column_stack([res.errors, res.residuals])
    else:
        cols = [("n", "station"), ("trans", "trans mm"), ("rot", "rot deg")]
        data = np.column_stack([res.translation_residuals * 1e3, res.rotation_residuals])
    rows = np.column_stack([np.arange(1, len(data) + 1), data])
    return cols, rows, "err" if outcome.task != "handeye" else "trans"


def cell(key: str, value: float) -> str:
    """Table text of one number: integers for the index, more digits for residuals."""
    if key == "n":
        return str(int(value))
    if key in ("err", "obj", "dXf", "dYf", "dx", "dy", "dz", "trans", "rot"):
        return f"{value:.4f}"
    return f"{value:.3f}"


# -- the screen --------------------------------------------------------------------------------
def _is_file(text: str) -> bool:
    return Path(text.strip()).is_file()


class CalibScreen(SortsTable, ModalScreen[None]):
    """Pick a task, give its files, run (ctrl+r), read the results, write the file (ctrl+s)."""

    BINDINGS = [
        Binding("escape", "close", "Close / cancel"),
        Binding("ctrl+r", "run_calibration", "Run calibration", priority=True),
        Binding("ctrl+s", "write", "Write the calibration file", priority=True),
        Binding("s", "sort", "Sort residuals by column"),
    ]
    DEFAULT_CSS = """
    CalibScreen > Vertical { width: 100%; height: 100%; border: round $accent; padding: 0 1; }
    CalibScreen .calib-line { height: 1; }
    CalibScreen .calib-line Label { padding: 0 1 0 0; }
    CalibScreen .calib-line Label.calib-gap { padding: 0 1 0 2; }
    CalibScreen .calib-line Input { width: 1fr; background: $boost; }
    CalibScreen .calib-line Input:focus { background: $accent 30%; }
    CalibScreen .calib-line Checkbox { margin: 0 2 0 0; }
    CalibScreen .calib-line Button { margin: 0 0 0 2; min-width: 8; }
    CalibScreen .calib-label { width: 7; }
    CalibScreen .calib-wide { width: 11; }
    CalibScreen #calib-task { width: 38; }
    CalibScreen #calib-units, CalibScreen #calib-objective { width: 11; }
    CalibScreen .calib-method { width: 17; }
    CalibScreen #calib-poses { width: 18; }
    CalibScreen Input.calib-short { width: 13; }
    CalibScreen Input#calib-sensor { width: 21; }
    CalibScreen #calib-forms { height: 4; }
    CalibScreen #calib-outline { margin: 1 0 0 0; }
    CalibScreen #calib-status { height: 1; width: 1fr; text-wrap: nowrap; text-overflow: ellipsis; }
    CalibScreen #calib-status.-error { color: $error; text-style: bold; }
    CalibScreen #calib-results { height: 1fr; }
    CalibScreen #calib-params { width: 36; border: round $panel-lighten-2; padding: 0 1; }
    CalibScreen #calib-right { width: 1fr; }
    CalibScreen #calib-summary { height: auto; padding: 0 1; }
    CalibScreen #calib-table { height: 1fr; }
    """

    def __init__(self):
        super().__init__()
        self.outcome: tasks.Outcome | None = None
        self.request: Request | None = None
        """The form the shown outcome was computed from."""
        self.token: object | None = None
        self.sort_state: tuple[str, bool] | None = None
        self.finished = 0

    def compose(self):
        def path(name: str, optional: bool = False) -> WorkbenchInput:
            check = Function(lambda t: optional and not t.strip() or _is_file(t), "no such file")
            return WorkbenchInput(placeholder="optional: a calibration file with T_world_base" if optional else "",
                                  id=f"calib-{name}", validators=[check], validate_on=["blur", "submitted"],
                                  compact=True)

        def line(*widgets, id: str | None = None) -> Horizontal:
            return Horizontal(*widgets, classes="calib-line", id=id)

        def label(text: str, gap: bool = False) -> Label:
            return Label(text, classes="calib-gap" if gap else "calib-label")

        def method(name: str, options: tuple[str, ...]) -> Select:
            return Select([(m, m) for m in options], value=options[0], allow_blank=False, compact=True,
                          id=f"calib-{name}-method", classes="calib-method")

        with Vertical() as box:
            box.border_title = "Cell calibration"
            box.border_subtitle = "ctrl+r run · ctrl+s write · s sort · escape close"
            yield line(label("task"),
                       Select(TASKS, value="tsai", allow_blank=False, compact=True, id="calib-task"),
                       label("units", gap=True),
                       Select([(u, u) for u in sorted(cio.UNITS)], value="mm", allow_blank=False, compact=True,
                              id="calib-units"))
            with ContentSwitcher(initial="form-tsai", id="calib-forms"):
                with Vertical(id="form-tsai"):
                    yield line(label("data"), path("data"))
                    yield line(label("method"), method("tsai", TSAI_METHODS), label("objective", gap=True),
                               Select([(o, o) for o in ("sensor", "image")], value="sensor", allow_blank=False,
                                      compact=True, id="calib-objective"),
                               label("centre", gap=True),
                               WorkbenchInput(placeholder="middle", id="calib-centre", classes="calib-short",
                                              compact=True))
                    yield line(label("sensor"),
                               WorkbenchInput(" ".join(format_value(v) for v in tasks.TSAI_SENSOR),
                                              id="calib-sensor", compact=True),
                               label("size", gap=True),
                               WorkbenchInput(" ".join(map(str, tasks.TSAI_SIZE)), id="calib-size",
                                              classes="calib-short", compact=True))
                    yield line(label(""), Checkbox("Willson stop", id="calib-willson", compact=True),
                               Checkbox("fix centre", id="calib-fix-centre", compact=True),
                               Checkbox("refine sx", id="calib-sx", compact=True))
                with Vertical(id="form-localize"):
                    yield line(label("base"), path("base"))
                    yield line(label("world"), path("world"))
                    yield line(label("method"), method("localize", LOCALIZE_METHODS))
                with Vertical(id="form-handeye"):
                    yield line(label("robot"), path("robot"))
                    yield line(label("camera"), path("camera"))
                    yield line(label("method"), method("handeye", HANDEYE_METHODS), label("robot poses", gap=True),
                               Select([(p, p) for p in POSES], value=POSES[0], allow_blank=False, compact=True,
                                      id="calib-poses"))
                    yield line(Label("world base", classes="calib-wide"), path("world-base", optional=True))
            yield line(label("out"), WorkbenchInput(DEFAULT_OUT, id="calib-out", compact=True),
                       Button("Run", id="calib-run", variant="primary", compact=True),
                       Button("Write", id="calib-write", compact=True), id="calib-outline")
            yield Label("choose the task and its files, then ctrl+r", id="calib-status")
            with Horizontal(id="calib-results"):
                with VerticalScroll(id="calib-params") as params:
                    params.border_title = "parameters"
                    yield Static("", id="calib-params-text")
                with Vertical(id="calib-right"):
                    yield Static("", id="calib-summary")
                    yield DataTable(id="calib-table", cursor_type="cell", zebra_stripes=True)

    def on_mount(self) -> None:
        self.query_one("#calib-task", Select).focus()

    # -- helpers -------------------------------------------------------------------------------
    @property
    def task(self) -> str:
        return self.query_one("#calib-task", Select).value

    @property
    def table(self) -> DataTable:
        return self.query_one("#calib-table", DataTable)

    @property
    def running(self) -> bool:
        return self.token is not None

    @property
    def status_text(self) -> str:
        return str(self.query_one("#calib-status", Label).content)

    def status(self, text: str, error: bool = False) -> None:
        label = self.query_one("#calib-status", Label)
        label.update(text)
        label.set_class(error, "-error")

    def _text(self, name: str) -> str:
        return self.query_one(f"#calib-{name}", Input).value.strip()

    def _value(self, name: str):
        return self.query_one(f"#calib-{name}", Select).value

    def _checked(self, name: str) -> bool:
        return self.query_one(f"#calib-{name}", Checkbox).value

    def _path(self, name: str, optional: bool = False) -> str | None:
        text = self._text(name)
        if not text:
            if optional:
                return None
            raise InputError("give the file", path=name)
        if not _is_file(text):
            raise InputError(f"no such file: {text}", path=name)
        return text

    def _numbers(self, name: str, count: int, integer: bool = False) -> tuple | None:
        """``count`` positive numbers (``None`` for an empty field); InputError naming the field."""
        text = self._text(name)
        if not text:
            return None
        kind = "integers" if integer else "numbers"
        try:
            values = tuple((int if integer else float)(v) for v in text.replace(",", " ").split())
        except ValueError:
            raise InputError(f"expected {count} {kind}, got {text!r}", path=name) from None
        if len(values) != count or not all(np.isfinite(v) and v > 0 for v in values):
            raise InputError(f"expected {count} positive {kind}, got {text!r}", path=name)
        return values

    # -- the form --------------------------------------------------------------------------------
    def form(self) -> Request:
        """The validated form; InputError naming the field at fault."""
        task, units = self.task, self._value("units")
        unit_args = [] if units == "mm" else ["--units", units]
        if task == "tsai":
            data = self._path("data")
            method = self._value("tsai-method")
            centre = self._numbers("centre", 2)
            size = self._numbers("size", 2, integer=True)
            sensor = self._numbers("sensor", 4)
            if size is None or sensor is None:
                raise InputError("give the value", path="size" if size is None else "sensor")
            willson, fix_centre, refine_sx = (self._checked(n) for n in ("willson", "fix-centre", "sx"))
            objective = self._value("objective")
            kwargs = dict(data=data, sensor=sensor, size=size, centre=centre,
                          coplanar={"auto": None, "coplanar": True, "non-coplanar": False}[method],
                          fix_centre=fix_centre, optimize_sx=True if refine_sx else None, objective=objective,
                          willson=willson, units=units)
            flag = {"auto": [], "coplanar": ["--coplanar"], "non-coplanar": ["--noncoplanar"]}[method]
            argv = ["tsai", data, *flag]
            if sensor != tasks.TSAI_SENSOR:
                argv += ["--sensor", *map(format_value, sensor)]
            if size != tasks.TSAI_SIZE:
                argv += ["--size", *map(str, size)]
            if centre is not None:
                argv += ["--centre", *map(format_value, centre)]
            argv += ["--fix-centre"] * fix_centre + ["--sx"] * refine_sx + ["--willson"] * willson
            if objective != "sensor":
                argv += ["--objective", objective]
        elif task == "localize":
            base, world = self._path("base"), self._path("world")
            method = self._value("localize-method")
            kwargs = dict(base=base, world=world, method=method, units=units)
            argv = ["localize", base, world] + ([] if method == "quaternion" else ["--method", method])
        else:
            robot, camera = self._path("robot"), self._path("camera")
            world_base = self._path("world-base", optional=True)
            method, poses = self._value("handeye-method"), self._value("poses")
            kwargs = dict(robot=robot, camera=camera, method=method, robot_poses=poses, world_base=world_base,
                          units=units)
            argv = ["handeye", robot, camera] + ([] if method == "shah" else ["--method", method])
            argv += ([] if poses == "hand-in-base" else ["--robot-poses", poses])
            argv += [] if world_base is None else ["--world-base", world_base]
        return Request(task, kwargs, tuple(argv + unit_args))

    def on_select_changed(self, event: Select.Changed) -> None:
        if event.select.id == "calib-task":
            self.query_one(ContentSwitcher).current = f"form-{event.value}"

    def on_input_blurred(self, event: Input.Blurred) -> None:
        self._report_validation(event.input, event.validation_result)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self._report_validation(event.input, event.validation_result)

    def _report_validation(self, widget: Input, result) -> None:
        """A path field that fails its check says so in the status line, in place."""
        if result is not None and not result.is_valid:
            name = widget.id.removeprefix("calib-")
            self.status(f"{name}: {result.failure_descriptions[0]}: {widget.value.strip()}", error=True)

    # -- run -------------------------------------------------------------------------------------
    def action_run_calibration(self) -> None:
        if self.running:
            self.app.notify("the calibration is running")
            return
        try:
            request = self.form()
        except InputError as exc:
            self.status(f"error: {exc}", error=True)
            return
        token = self.token = object()
        self.status(f"running {request.task}…")
        self.app.log_message(f"calibrate: {request.command()}")
        function = getattr(tasks, FUNCTIONS[request.task])
        self.run_worker(partial(self._work, token, request, function), thread=True, group="calibrate",
                        exit_on_error=False)

    def _work(self, token: object, request: Request, function) -> None:
        """The worker thread: the task function of :mod:`workbench.calib.tasks`."""
        try:
            outcome = function(**request.kwargs)
        except InputError as exc:
            self.app.call_from_thread(self.failed, token, str(exc))
        except Exception as exc:  # a solver failure is shown; it does not end the app
            self.app.call_from_thread(self.failed, token, f"{type(exc).__name__}: {exc}")
        else:
            self.app.call_from_thread(self.done, token, request, outcome)

    def failed(self, token: object, message: str) -> None:
        if token is not self.token:
            return
        self.token = None
        self.finished += 1
        self.show(None, None)
        self.status(f"error: {message}", error=True)
        self.app.log_message(f"calibrate: error: {message}")

    def done(self, token: object, request: Request, outcome: tasks.Outcome) -> None:
        if token is not self.token:
            return  # cancelled: the result is dropped
        self.token = None
        self.finished += 1
        self.show(request, outcome)
        head = parameter_lines(outcome)
        self.status(f"done: {head[0]}, {head[1]} · ctrl+s writes {self._text('out') or DEFAULT_OUT}")
        self.app.log_message(f"calibrate {request.task}: {summary_text(outcome).splitlines()[0]}")
        self.table.focus()

    def show(self, request: Request | None, outcome: tasks.Outcome | None) -> None:
        """Show ``outcome`` (None clears the results)."""
        self.request, self.outcome = request, outcome
        self.query_one("#calib-params-text", Static).update("\n".join(parameter_lines(outcome)) if outcome else "")
        self.query_one("#calib-summary", Static).update(summary_text(outcome) if outcome else "")
        table = self.table
        table.clear(columns=True)
        if outcome is None:
            self.sort_state = None
            return
        cols, rows, worst = residual_table(outcome)
        for key, heading in cols:
            table.add_column(heading, key=key)
        keys = [k for k, _ in cols]
        for row in rows:
            table.add_row(*(cell(k, v) for k, v in zip(keys, row)), key=str(int(row[0])))
        self.sort_state = (worst, True)
        self._apply_sort()

    # -- cancel, close, write --------------------------------------------------------------------
    def action_close(self) -> None:
        if self.running:
            self.token = None
            self.workers.cancel_group(self, "calibrate")
            self.status("cancelled: the result of the running calibration will be dropped")
            self.app.log_message("calibrate: cancelled")
            return
        self.dismiss(None)

    def action_write(self) -> None:
        """Write the shown calibration into the out file, as ``workbench calibrate --out`` does."""
        if self.outcome is None:
            self.status("error: nothing to write: run the calibration first (ctrl+r)", error=True)
            return
        out = self._text("out")
        if not out:
            self.status("error: out: give the calibration file to write", error=True)
            return
        try:
            tasks.write(out, self.outcome.calibration)
        except InputError as exc:
            self.status(f"error: {exc}", error=True)
            return
        self.status(f"wrote {out} (same as: {self.request.command(out)})")
        self.app.log_message(f"calibrate: wrote {out}")
        self.app.notify(f"wrote {out}")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        if event.button.id == "calib-run":
            self.action_run_calibration()
        else:
            self.action_write()
