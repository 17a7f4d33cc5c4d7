"""What a plugin registers: stages, readers, writers, sensors and robots.

A plugin implements hooks from :mod:`workbench.hookspecs` and calls the
``register`` callback with instances of the classes below.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from .errors import Cancelled
from .params import Param

KINDS: tuple[str, ...] = ("read", "segment", "adjacency", "merge", "sensor", "view", "robot", "cell",
                          "reach", "select", "verify", "route")
"""Pipeline stage kinds, in the order they run."""

PROVIDES: dict[str, str] = {
    "read": "mesh",
    "segment": "surfaces",
    "adjacency": "adjacency",
    "merge": "patches",
    "sensor": "sensor",
    "view": "viewpoints",
    "robot": "robot",
    "cell": "cell",
    "reach": "reach",
    "select": "selection",
    "verify": "coverage",
    "route": "tour",
}
"""The artifact each kind produces (see :data:`workbench.model.ARTIFACT_TYPES`)."""

DEFAULTS: dict[str, str] = {
    "read": "auto",
    "segment": "auto",
    "adjacency": "border_edges",
    "merge": "fpag",
    "sensor": "thick_lens",
    "view": "view_cells",
    "robot": "robot_puma",
    "cell": "work_cell",
    "reach": "reach",
    "select": "select_cover",
    "verify": "verify",
    "route": "route_best",
}
"""The implementation chosen for each kind unless the user picks another."""


class Progress:
    """Progress callback handed to long stages; also the cancel switch.

    Call ``progress(done, total, message)`` from inside a stage. It raises
    :class:`~workbench.errors.Cancelled` once :meth:`cancel` has been called,
    so stages stop at their next report.
    """

    def __init__(self, sink: Callable[[str, float, str], None] | None = None, stage: str = ""):
        self._sink = sink
        self._cancel = threading.Event()
        self.stage = stage
        self.fraction = 0.0
        self.message = ""
        self.warnings: list[str] = []
        self._last = 0.0

    def __call__(self, done: float, total: float = 1.0, message: str = "") -> None:
        if self._cancel.is_set():
            raise Cancelled(f"stage {self.stage!r} cancelled")
        self.fraction = float(done) / float(total) if total else 1.0
        self.message = message
        now = time.monotonic()
        if self._sink is not None and (now - self._last > 0.05 or self.fraction >= 1.0):
            self._last = now
            self._sink(self.stage, self.fraction, message)

    def warn(self, message: str) -> None:
        """Record a warning for the user (printed by the CLI, logged by the TUI)."""
        self.warnings.append(message)
        if self._sink is not None:
            self._sink(self.stage, -1.0, "warning: " + message)

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def for_stage(self, stage: str) -> "Progress":
        """The same sink and cancel switch, labelled for another stage."""
        p = Progress(self._sink, stage)
        p._cancel = self._cancel
        p.warnings = self.warnings
        return p


@dataclass(frozen=True)
class Stage:
    """A pipeline stage implementation.

    kind : str
        One of :data:`KINDS`.
    name : str
        Implementation name, unique within its kind (``fpag``).
    run : callable
        ``run(inputs: dict[str, artifact], params: dict, progress: Progress) -> artifact``.
        ``inputs`` maps artifact names (``mesh``, ``surfaces``, ...) to the
        artifacts of earlier stages; the result must be the artifact of
        ``PROVIDES[kind]``.
    requires : tuple of str
        Artifact names the stage reads; only these enter its fingerprint.
    params : tuple of Param
        Declared parameters; they appear in the CLI, TUI and scripts.
    help : str
        One line shown in listings.
    version : str
        Bump when results change for the same inputs (invalidates caches).
    """

    kind: str
    name: str
    run: Callable[..., Any]
    requires: tuple[str, ...] = ()
    params: tuple[Param, ...] = ()
    help: str = ""
    version: str = "1"
    plugin: str = field(default="", compare=False)


@dataclass(frozen=True)
class Reader:
    """A part-file reader.

    name : str
    suffixes : tuple of str
        Lower-case file endings it reads, with the dot (``.wrl``, ``.wrl.gz``).
    read : callable
        ``read(path: str, params: dict) -> Mesh``; raises ReaderError on bad input.
    params : tuple of Param
        Reader options (the read stage exposes ``units`` itself).
    """

    name: str
    suffixes: tuple[str, ...]
    read: Callable[..., Any]
    params: tuple[Param, ...] = ()
    help: str = ""
    plugin: str = field(default="", compare=False)


@dataclass(frozen=True)
class Writer:
    """An output writer.

    name : str
    filename : str
        File it writes inside the output folder (``plan.json``).
    requires : tuple of str
        Artifacts it needs; the writer is skipped when one is missing.
    write : callable
        ``write(artifacts: dict, context: dict) -> bytes`` for ``filename``, or a
        ``dict`` of relative path -> bytes for several files (``views/v003.png``).
        The caller writes them atomically once every writer has succeeded, so a
        failed run leaves no half-written output.
    on_request : bool
        Costly outputs (renders) run only when asked for (``--render``).
    """

    name: str
    filename: str
    write: Callable[..., Any]
    requires: tuple[str, ...] = ()
    help: str = ""
    on_request: bool = False
    plugin: str = field(default="", compare=False)


@dataclass(frozen=True)
class Preset:
    """A named sensor or robot model registered by a plugin.

    name : str
    make : callable
        ``make() -> object``, the model: a :class:`workbench.sensor.Sensor` for
        ``workbench_register_sensors``, a :class:`workbench.model.Arm` for
        ``workbench_register_robots``.
    """

    name: str
    make: Callable[[], Any]
    help: str = ""
    plugin: str = field(default="", compare=False)
