"""Plugin loading: built-ins through the same hooks, isolation, allow-list."""

import sys
import types
from importlib.metadata import EntryPoint


import workbench
from workbench import hookimpl, plugins
from workbench.api import Stage
from workbench.cli import main
from workbench.plugins import load_registry


def test_builtins_register_through_hooks():
    reg = load_registry()
    assert reg.problems == []
    names = {p.name for p in reg.plugins if p.source == "builtin"}
    assert set(plugins.BUILTIN_MODULES) == names
    for kind in ("read", "segment", "adjacency", "merge"):
        assert reg.stages_of(kind), kind
    assert {"vrml", "trimesh"} <= set(reg.readers)
    assert reg.reader_for("x.WRL.GZ").name == "vrml"
    assert reg.reader_for("a/b.stl").name == "trimesh"
    assert "plan_json" in reg.writers
    # every registration is attributed to the module that made it
    assert reg.stages[("merge", "fpag")].plugin == "workbench.stages.fpag"


class Raising:
    @hookimpl
    def workbench_register_stages(self, register):
        raise RuntimeError("boom at registration")


class Misspelt:
    @hookimpl
    def workbench_register_stagez(self, register):
        pass


class OldApi:
    WORKBENCH_API = 0

    @hookimpl
    def workbench_register_stages(self, register):
        pass


class Duplicate:
    @hookimpl
    def workbench_register_stages(self, register):
        register(Stage(kind="merge", name="fpag", run=lambda i, p, g: None))


def test_failing_plugins_are_named_and_isolated():
    reg = load_registry(extra=[("raising", Raising()), ("misspelt", Misspelt()),
                               ("oldapi", OldApi()), ("dup", Duplicate())])
    text = "\n".join(reg.problems)
    assert "plugin 'raising' failed in workbench_register_stages: RuntimeError: boom at registration" in text
    assert "plugin 'misspelt' refused: unknown hook 'workbench_register_stagez'" in text
    assert "plugin 'oldapi' refused: built for workbench plugin API 0" in text
    assert "merge stage 'fpag' is already registered by 'workbench.stages.fpag'" in text
    assert reg.stages[("merge", "fpag")].plugin == "workbench.stages.fpag"
    # the built-ins still work
    assert reg.stages_of("read")


def _fake_entry_points(monkeypatch, mods: dict[str, types.ModuleType]):
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    eps = [EntryPoint(name=n, value=n, group="workbench") for n in mods]
    monkeypatch.setattr(plugins, "entry_points", lambda group: eps)


def _module(name, stage_name, fail_import=False):
    mod = types.ModuleType(name)

    @hookimpl
    def workbench_register_stages(register):
        register(Stage(kind="segment", name=stage_name, run=lambda i, p, g: None))

    mod.workbench_register_stages = workbench_register_stages
    return mod


def test_allow_list_env(monkeypatch):
    _fake_entry_points(monkeypatch, {"wb_a": _module("wb_a", "seg_a"), "wb_b": _module("wb_b", "seg_b")})
    monkeypatch.setenv("WORKBENCH_PLUGINS", "wb_b")
    reg = load_registry()
    assert ("segment", "seg_b") in reg.stages and ("segment", "seg_a") not in reg.stages
    monkeypatch.setenv("WORKBENCH_PLUGINS", "none")
    assert ("segment", "seg_b") not in load_registry().stages
    monkeypatch.delenv("WORKBENCH_PLUGINS")
    reg = load_registry()
    assert {("segment", "seg_a"), ("segment", "seg_b")} <= set(reg.stages)


def test_import_failure_is_named(monkeypatch, capsys):
    eps = [EntryPoint(name="wb_broken", value="wb_broken_missing_module", group="workbench")]
    monkeypatch.setattr(plugins, "entry_points", lambda group: eps)
    monkeypatch.delenv("WORKBENCH_PLUGINS", raising=False)
    reg = load_registry()
    assert any("plugin 'wb_broken' failed at import: ModuleNotFoundError" in p for p in reg.problems)
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "wb_broken" in out and "workbench.stages.fpag" in out and "merge:fpag" in out


def test_trace_option(monkeypatch, capsys):
    monkeypatch.setenv("WORKBENCH_TRACE_HOOKS", "1")
    load_registry()
    err = capsys.readouterr().err
    assert "[hook] workbench_register_stages answered by workbench.stages.fpag: merge:fpag" in err


def test_version_lists_plugins(capsys):
    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"workbench {workbench.__version__}\n")
