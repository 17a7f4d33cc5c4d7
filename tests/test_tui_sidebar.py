"""Sidebar rows: implementation names without their kind prefix, cut only when they must be."""

import asyncio

from workbench.tui.app import SIDEBAR_NARROW, SIDEBAR_WIDE, WorkbenchApp
from workbench.tui.sidebar import row_text, short_name


def test_short_names_drop_only_the_kind_prefix():
    assert short_name("select", "select_min_standoff") == "min_standoff"
    assert short_name("route", "route_best") == "best"
    assert short_name("reach", "reach") == "reach"
    assert short_name("cell", "work_cell") == "work_cell"
    assert short_name("view", "view_") == "view_"  # nothing would be left


def test_rows_fit_the_width_and_cut_with_an_ellipsis():
    wide = row_text("select", "select_min_standoff", "done", "0.01", 40).plain
    assert "min_standoff" in wide and "…" not in wide and len(wide) <= 40
    narrow = row_text("select", "select_min_standoff", "done", "0.01", 32).plain
    assert "min_sta…" in narrow and len(narrow) <= 32


def test_the_sidebar_widens_on_wide_terminals():
    async def width(size):
        app = WorkbenchApp(None)
        async with app.run_test(size=size) as pilot:
            await pilot.pause()
            return app.query_one("#left").size.width

    assert asyncio.run(width((80, 24))) == SIDEBAR_NARROW
    assert asyncio.run(width((120, 40))) == SIDEBAR_WIDE
