"""The pipeline sidebar: one line per stage kind with its implementation, status and time."""

from __future__ import annotations

from rich.text import Text
from textual.binding import Binding
from textual.widgets import OptionList
from textual.widgets.option_list import Option

STATUS_STYLES = {
    "pending": "dim",
    "running": "bold yellow",
    "done": "green",
    "cached": "cyan",
    "failed": "bold red",
    "stale": "magenta",
    "skipped": "dim",
}
KIND_WIDTH, STATUS_WIDTH, SECONDS_WIDTH = 9, 7, 5


def format_seconds(seconds: float | None, frozen: bool) -> str:
    """Seconds for the sidebar; ``-`` when unknown or when timings are frozen (snapshots)."""
    if frozen or seconds is None:
        return "-"
    return f"{seconds:.2f}" if seconds < 100 else f"{seconds:.0f}"


def short_name(kind: str, name: str) -> str:
    """The implementation name without its kind prefix (``select_min_standoff`` ->
    ``min_standoff``): the kind stands beside it, and the full name heads the parameters."""
    prefix = kind + "_"
    return name[len(prefix):] if name.startswith(prefix) and len(name) > len(prefix) else name


def row_text(kind: str, name: str, status: str, seconds: str, width: int) -> Text:
    """One sidebar line, the implementation name cut to what ``width`` leaves."""
    impl_width = max(4, width - KIND_WIDTH - STATUS_WIDTH - SECONDS_WIDTH - 3)
    name = short_name(kind, name)
    impl = name if len(name) <= impl_width else name[: impl_width - 1] + "…"
    text = Text(no_wrap=True, overflow="crop")
    text.append(f"{kind:<{KIND_WIDTH}.{KIND_WIDTH}}", style="bold")
    text.append(f" {impl:<{impl_width}} ")
    text.append(f"{status:<{STATUS_WIDTH}}", style=STATUS_STYLES.get(status, ""))
    text.append(f" {seconds:>{SECONDS_WIDTH - 1}}")
    return text


class PipelineSidebar(OptionList):
    """Stage kinds in run order. Highlighting one shows its parameters; enter switches its
    implementation."""

    BINDINGS = [
        Binding("enter,i", "select", "Switch implementation", show=False),
    ]

    def __init__(self, kinds: list[str], *, id: str | None = None):
        super().__init__(*[Option(kind, id=kind) for kind in kinds], id=id)
        self.kinds = list(kinds)
        self._rows: dict[str, tuple[str, str, str]] = {}

    def show(self, rows: dict[str, tuple[str, str, str]]) -> None:
        """rows : kind -> (implementation, status, seconds text); only changed lines are redrawn
        (the app polls this while a run is on, and a redraw takes the screen's time)."""
        changed = {k for k in self.kinds if rows.get(k) != self._rows.get(k)}
        self._rows = dict(rows)
        self._redraw(changed)

    def on_resize(self) -> None:
        self._redraw(set(self.kinds))

    def watch_show_vertical_scrollbar(self) -> None:
        # The scrollbar takes its columns without a resize, and lines cut for the old width crop.
        self._redraw(set(self.kinds))

    def _redraw(self, kinds: set[str]) -> None:
        width = max(self.scrollable_content_region.width, 30)
        for index, kind in enumerate(self.kinds):
            if kind in kinds:
                name, status, seconds = self._rows.get(kind, ("", "pending", "-"))
                self.replace_option_prompt_at_index(index, row_text(kind, name, status, seconds, width))

    def status_of(self, kind: str) -> str:
        return self._rows.get(kind, ("", "pending", "-"))[1]
