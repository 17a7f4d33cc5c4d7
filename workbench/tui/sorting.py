"""Sortable result tables: the sort order of cells and the screen behaviour shared by the sweep
and calibration screens (``s`` or a header click sorts by a column; again reverses)."""

from __future__ import annotations

from textual.widgets import DataTable


def sort_key(text: str) -> tuple:
    """Numbers before text, numerically; empty cells last."""
    if text == "":
        return (2, 0.0, "")
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


class SortsTable:
    """Mixin for a screen with a ``table`` (DataTable) and a ``sort_state`` ((column, reverse)
    or None)."""

    table: DataTable
    sort_state: tuple[str, bool] | None

    def _apply_sort(self) -> None:
        column, reverse = self.sort_state
        self.table.sort(column, key=sort_key, reverse=reverse)

    def sort_by(self, column: str) -> None:
        """Sort by ``column``; again by the same column reverses the order."""
        reverse = self.sort_state is not None and self.sort_state == (column, False)
        self.sort_state = (column, reverse)
        self._apply_sort()

    def on_data_table_header_selected(self, event: DataTable.HeaderSelected) -> None:
        event.stop()
        self.sort_by(event.column_key.value)

    def action_sort(self) -> None:
        if self.table.row_count:
            column = self.table.coordinate_to_cell_key(self.table.cursor_coordinate).column_key
            self.sort_by(column.value)
