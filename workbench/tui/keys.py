"""Every key binding of the terminal app, read from the widgets' BINDINGS.

The help screen and ``docs/keys.md`` are both made from :func:`binding_rows`, so they cannot
drift from the code. Regenerate the file with ``python -m workbench.tui.keys``
(``--check`` exits 1 when it is out of date).
"""

from __future__ import annotations

import sys
from pathlib import Path

from textual.binding import Binding
from textual.keys import format_key

DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "keys.md"


def _contexts() -> list[tuple[str, list[type]]]:
    """(where the keys work, classes whose bindings apply there), most specific class first."""
    from textual.screen import Screen
    from textual.widgets import DataTable, Input, Tabs

    from .app import WorkbenchApp
    from .calibscreen import CalibScreen
    from .dialogs import ChoiceDialog, ErrorDialog, PromptDialog
    from .helpscreen import HelpScreen
    from .sidebar import PipelineSidebar
    from .sweep import SweepScreen
    from .view3d import View3D

    return [
        ("Everywhere", [WorkbenchApp, Screen]),
        ("Pipeline sidebar", [PipelineSidebar]),
        ("3-D view", [View3D]),
        ("Parameter and path inputs", [Input]),
        ("Results tabs", [Tabs]),
        ("Results tables", [DataTable]),
        ("Error dialog", [ErrorDialog]),
        ("Path prompt", [PromptDialog]),
        ("Implementation choice", [ChoiceDialog]),
        ("Help screen", [HelpScreen]),
        ("Calibration screen (f7)", [CalibScreen]),
        ("Sweep screen (palette: Sweep parameters…)", [SweepScreen]),
    ]


def key_display(key: str) -> str:
    """``ctrl+o`` stays ``ctrl+o``; keys named after an ASCII character show it (``plus`` -> ``+``)."""
    *mods, last = key.split("+")
    shown = format_key(last)
    return "+".join([*mods, shown if len(shown) == 1 and shown.isascii() else last])


def class_bindings(classes: list[type], skip: tuple[type, ...] = ()) -> list[tuple[str, str]]:
    """(keys, description) of every described binding of ``classes`` and their bases.

    A key bound in a subclass hides the base-class binding of the same key, as in Textual;
    keys for the same action are joined (``enter, i``). Bindings without a description are
    internal (Textual's ctrl+c hint) and left out, as are the bindings of ``skip`` classes.
    """
    seen: set[str] = set()
    grouped: dict[tuple[str, str], list[str]] = {}
    for cls in classes:
        for klass in cls.__mro__:
            if klass in skip:
                continue
            for b in Binding.make_bindings(klass.__dict__.get("BINDINGS", ())):
                if b.key in seen or not b.description:
                    continue
                seen.add(b.key)
                grouped.setdefault((b.action, b.description), []).append(key_display(b.key))
    return [(", ".join(keys), description) for (_, description), keys in grouped.items()]


def plain_keys() -> list[str]:
    """Keys of the app's bindings without priority: a focused widget that uses them wins."""
    from .app import WorkbenchApp

    return [key_display(b.key) for b in Binding.make_bindings(WorkbenchApp.BINDINGS) if not b.priority]


def binding_rows() -> list[tuple[str, str, str]]:
    """(context, keys, description) for every key binding, in display order."""
    from textual.screen import Screen

    from .app import WorkbenchApp

    rows = []
    for title, classes in _contexts():
        pairs = class_bindings(classes, () if title == "Everywhere" else tuple(Screen.__mro__))
        if title == "Everywhere":
            pairs.insert(0, (WorkbenchApp.COMMAND_PALETTE_BINDING, "Command palette"))
        rows += [(title, keys, description) for keys, description in pairs]
    return rows


def markdown() -> str:
    """The text of ``docs/keys.md``."""
    lines = [
        "# Key bindings",
        "",
        "Generated from the bindings in `workbench/tui` by `python -m workbench.tui.keys`;",
        "do not edit by hand. The help screen (`f1`) shows the same table.",
        "",
        "On the main screen the keys listed under *Everywhere*, except "
        + ", ".join(f"`{k}`" for k in plain_keys()) + ", win over the same key in a",
        "widget: `ctrl+e` exports even from a parameter input (`end` moves to the end there).",
        "While a dialog is open they are off and the dialog gets the key.",
    ]
    current = None
    for context, keys, description in binding_rows():
        if context != current:
            current = context
            lines += ["", f"## {context}", "", "| Key | Action |", "| --- | --- |"]
        cell = ", ".join(f"`{k.strip()}`" for k in keys.split(", "))
        lines.append(f"| {cell} | {description} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    text = markdown()
    if "--check" in args:
        up_to_date = DOC_PATH.is_file() and DOC_PATH.read_text(encoding="utf-8") == text
        print(f"{DOC_PATH} is {'up to date' if up_to_date else 'out of date'}")
        return 0 if up_to_date else 1
    DOC_PATH.parent.mkdir(parents=True, exist_ok=True)
    DOC_PATH.write_text(text, encoding="utf-8")
    print(f"wrote {DOC_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
