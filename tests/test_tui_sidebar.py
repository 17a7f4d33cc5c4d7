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


def test_rows_follow_the_scrollbar_as_it_comes_and_goes():
    """Ten rows show twelve kinds, so the sidebar has a scrollbar, and its columns come off the
    rows (the seconds column stays on screen). The scrollbar comes and goes without a resize:
    the rows still follow it."""

    def lines(sidebar):
        return (sidebar.show_vertical_scrollbar, sidebar.scrollable_content_region.width,
                {len(option.prompt.plain) for option in sidebar.options})

    async def widths():
        app = WorkbenchApp(None)
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            seen = [lines(app.sidebar)]
            for overflow in ("hidden", "auto"):
                app.sidebar.styles.overflow_y = overflow
                await pilot.pause()
                seen.append(lines(app.sidebar))
            return seen

    (bar, width, rows), (bar_off, width_off, rows_off), again = asyncio.run(widths())
    assert bar and not bar_off and again == (bar, width, rows)
    assert width_off > width
    assert rows == {width - 1} and rows_off == {width_off - 1}
