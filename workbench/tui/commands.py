"""Command palette entries (ctrl+p): open, run, export, save script, sweep, calibrate, cancel,
help, and one "use" command for every implementation of every stage kind in the registry."""

from __future__ import annotations

from functools import partial
from typing import Callable, Iterator

from textual.command import DiscoveryHit, Hit, Hits, Provider

from ..api import KINDS
from .sweep import open_sweep


class WorkbenchCommands(Provider):
    """The workbench's own commands, built from the app's registry when the palette opens."""

    def commands(self) -> Iterator[tuple[str, str, Callable[[], object]]]:
        """(title, help, callback) of every command."""
        app = self.app
        yield "Open part…", "Read a part file (ctrl+o)", app.action_open
        yield "Run", "Run the pipeline; unchanged stages come from the cache (ctrl+r)", app.action_run
        yield "Export…", "Write plan.json and run.json to a folder (ctrl+e)", app.action_export
        yield "Export with renders…", "Also write the camera views, overview PNG and scene.glb", \
            partial(app.action_export, True)
        yield "Save script…", "Write the session journal as a TOML script (ctrl+s)", app.action_save_script
        yield "Sweep parameters…", "Plan a grid of parameter values around the current ones on Dask", \
            partial(open_sweep, app)
        yield "Calibrate the cell…", ("Robot localization, Tsai camera calibration, hand/eye: residuals "
                                      "and the calibration file (f7)"), app.action_calibrate
        yield "Cancel", "Cancel the running stage (escape)", app.action_cancel
        yield "Keys", "List every key binding (f1)", app.action_help
        for kind in KINDS:
            for stage in app.pipeline.registry.stages_of(kind):
                yield (f"Use {kind}: {stage.name}", stage.help or f"{kind} implementation {stage.name}",
                       partial(app.use, kind, stage.name))

    async def discover(self) -> Hits:
        for title, help_, callback in self.commands():
            yield DiscoveryHit(title, callback, help=help_)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for title, help_, callback in self.commands():
            score = matcher.match(title)
            if score > 0:
                yield Hit(score, matcher.highlight(title), callback, help=help_)
