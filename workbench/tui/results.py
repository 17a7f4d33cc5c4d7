"""The results area: a summary of every artifact, tables of patches, viewpoints and coverage
(and of any artifact a table builder is added for), and the log.

Row keys are ``"patch:<id>"`` or ``"view:<id>"``; highlighting such a row highlights that
patch or viewpoint in the 3-D view.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, Callable

import numpy as np
from textual.containers import Container
from textual.events import DescendantFocus
from textual.widgets import DataTable, RichLog, TabbedContent, Tabs, TabPane

from ..api import KINDS, PROVIDES

Rows = tuple[tuple[str, ...], list[tuple[str, tuple[Any, ...]]]]
"""(column labels, [(row key, cells)])."""


def views_per_patch(artifacts: dict) -> np.ndarray | None:
    """(p,) int chosen viewpoints of each patch, None without viewpoints and patches."""
    views, patches = artifacts.get("viewpoints"), artifacts.get("patches")
    if views is None or patches is None:
        return None
    sel = artifacts.get("selection")
    ids = np.arange(len(views)) if sel is None else np.asarray(sel.chosen, np.int64)
    return np.bincount(views.patch[ids], minlength=len(patches))


def patches_rows(artifacts: dict) -> Rows:
    patches, cov = artifacts["patches"], artifacts.get("coverage")
    n_views = views_per_patch(artifacts)
    cols = ("patch", "faces", "area m²", "mda °")
    cols += ("views",) if n_views is not None else ()
    cols += ("covered %",) if cov is not None else ()
    rows = []
    for p in patches.patches:
        cells: tuple[Any, ...] = (p.id, len(p.faces), f"{p.area:.4f}", f"{math.degrees(p.theta_mda):.2f}")
        cells += (int(n_views[p.id]),) if n_views is not None else ()
        cells += (f"{cov.patch_percent[p.id]:.2f}",) if cov is not None else ()
        rows.append((f"patch:{p.id}", cells))
    return cols, rows


def viewpoints_rows(artifacts: dict) -> Rows:
    """The chosen viewpoints (every candidate when nothing is selected yet): a cell planner
    makes thousands of candidates, and the summary tab gives their count."""
    views, sel = artifacts["viewpoints"], artifacts.get("selection")
    ids = range(len(views)) if sel is None else (int(i) for i in sel.chosen)
    cols = ("view", "patch", "standoff m", "bound by", "faces")
    rows = [(f"view:{i}", (i, int(views.patch[i]), f"{views.standoffs[i]:.3f}", views.bound_by[i],
                           len(views.faces[i])))
            for i in ids]
    return cols, rows


def coverage_rows(artifacts: dict) -> Rows:
    cov, patches = artifacts["coverage"], artifacts.get("patches")
    cols = ("patch", "covered %", "uncovered faces")
    rows: list[tuple[str, tuple[Any, ...]]] = [("all", ("all", f"{cov.area_percent:.2f}", len(cov.uncovered_faces)))]
    if patches is not None:
        missing = np.bincount(patches.patch_of_face[np.asarray(cov.uncovered_faces, np.int64)],
                              minlength=len(patches))
        rows += [(f"patch:{p.id}", (p.id, f"{cov.patch_percent[p.id]:.2f}", int(missing[p.id])))
                 for p in patches.patches]
    return cols, rows


TABLES: dict[str, Callable[[dict], Rows]] = {
    "patches": patches_rows,
    "viewpoints": viewpoints_rows,
    "coverage": coverage_rows,
}
"""Artifact name -> table builder; each gets a tab, shown while that artifact exists.
Every artifact, with or without a builder, is listed in the summary tab."""


def summary_rows(artifacts: dict, records: dict) -> Rows:
    """One row per stage kind that ran: its implementation and its artifact's summary()."""
    rows = []
    for kind in KINDS:
        if kind not in records:
            continue
        art = artifacts.get(PROVIDES[kind])
        text = art.summary() if art is not None and hasattr(art, "summary") else records[kind].status
        rows.append((f"kind:{kind}", (kind, records[kind].name, text)))
    return ("stage", "implementation", "result"), rows


class ResultsPane(Container):
    """Tabs: summary, one per table builder whose artifact exists, and the log.

    ``on_highlight(row key or None)`` is called when the cursor of a focused table moves
    and when a table gets the focus.
    """

    def __init__(self, on_highlight: Callable[[str | None], None], *, id: str | None = None):
        super().__init__(id=id)
        self.on_highlight = on_highlight
        self._unfilled: dict[str, Callable[[], Rows]] = {}  # table -> rows of the latest results

    def compose(self):
        with TabbedContent(id="results-tabs", initial="tab-summary"):
            with TabPane("summary", id="tab-summary"):
                yield DataTable(id="table-summary", cursor_type="row", zebra_stripes=True)
            for name in TABLES:
                with TabPane(name, id=f"tab-{name}"):
                    yield DataTable(id=f"table-{name}", cursor_type="row", zebra_stripes=True)
            with TabPane("log", id="tab-log"):
                yield RichLog(id="log", wrap=True, markup=False, max_lines=2000)

    def on_mount(self) -> None:
        tabs = self.query_one(TabbedContent)
        for name in TABLES:
            tabs.hide_tab(f"tab-{name}")

    @property
    def log_widget(self) -> RichLog:
        return self.query_one("#log", RichLog)

    def table(self, name: str) -> DataTable:
        """The table ``name``, holding the latest results."""
        table = self.query_one(f"#table-{name}", DataTable)
        rows = self._unfilled.pop(name, None)
        if rows is not None:
            _fill(table, rows())
        return table

    def show(self, artifacts: dict, records: dict) -> None:
        """Take a run's artifacts; hide tabs whose artifact is missing. Only the active tab's
        table is filled now, the others when they are shown or asked for: a re-plan while one
        tab is open then costs neither the others' rows nor the layout their new sizes need."""
        self._unfilled = {"summary": lambda: summary_rows(artifacts, records)}
        tabs = self.query_one(TabbedContent)
        for name, build in TABLES.items():
            if name in artifacts:
                self._unfilled[name] = partial(build, artifacts)
                tabs.show_tab(f"tab-{name}")
            else:
                self.query_one(f"#table-{name}", DataTable).clear(columns=True)
                tabs.hide_tab(f"tab-{name}")
        self.active_table()

    def on_tabbed_content_tab_activated(self, event: TabbedContent.TabActivated) -> None:
        self.active_table()

    def activate(self, tab: str) -> None:
        self.query_one(TabbedContent).active = f"tab-{tab}"

    def active_table(self) -> DataTable | None:
        """The active tab's table (filled), None on the log tab."""
        pane = self.query_one(TabbedContent).active_pane
        name = (pane.id or "").removeprefix("tab-") if pane is not None else ""
        return self.table(name) if pane is not None and pane.query(DataTable) else None

    def focus_table(self) -> None:
        """Focus the table of the active tab (the tab bar on the log tab)."""
        table = self.active_table()
        (table if table is not None else self.query_one(Tabs)).focus()

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        if event.data_table.has_focus:
            self.on_highlight(event.row_key.value)

    def on_descendant_focus(self, event: DescendantFocus) -> None:
        if isinstance(event.widget, DataTable):
            self.on_highlight(row_key(event.widget))


def row_key(table: DataTable) -> str | None:
    """Key of the row under the cursor, None for an empty table."""
    if not table.row_count:
        return None
    return table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value


def _fill(table: DataTable, rows: Rows) -> None:
    cols, body = rows
    row = table.cursor_row
    table.clear(columns=True)
    table.add_columns(*cols)
    for key, cells in body:
        table.add_row(*cells, key=key)
    if body:
        table.move_cursor(row=min(max(row, 0), len(body) - 1), animate=False)
