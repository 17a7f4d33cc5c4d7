"""Plugin loading: built-in stage modules first, then entry points.

Every plugin is loaded and called on its own, so one that raises (at import,
at registration or with a misspelt hook) is recorded by name in
:attr:`Registry.problems` and the rest keep working.

Environment
-----------
WORKBENCH_PLUGINS
    Comma-separated entry-point names to load; unset loads all, ``none``
    loads no third-party plugin. Built-ins always load.
WORKBENCH_TRACE_HOOKS
    When set to ``1``, every hook call is written to stderr with the plugin
    that answered it and what it registered.
"""

from __future__ import annotations

import importlib
import os
import sys
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import pluggy

from . import __version__, hookspecs
from .api import KINDS, Preset, Reader, Stage, Writer
from .errors import InputError

ENTRY_POINT_GROUP = "workbench"
ENV_ALLOW = "WORKBENCH_PLUGINS"
ENV_TRACE = "WORKBENCH_TRACE_HOOKS"

BUILTIN_MODULES: tuple[str, ...] = (
    "workbench.stages.read_vrml",
    "workbench.stages.read_trimesh",
    "workbench.stages.read_auto",
    "workbench.stages.segment",
    "workbench.stages.adjacency",
    "workbench.stages.fpag",
    "workbench.stages.sensor_model",
    "workbench.stages.view_recursive",
    "workbench.stages.view_cells",
    "workbench.stages.robot_puma",
    "workbench.stages.cell_model",
    "workbench.stages.reach",
    "workbench.stages.select_all",
    "workbench.stages.select_cover",
    "workbench.stages.verify",
    "workbench.stages.route_tlt",
    "workbench.stages.route_local",
    "workbench.stages.export_plan",
    "workbench.stages.export_val",
    "workbench.stages.export_scene",
)

_HOOKS = {
    "workbench_register_readers": ("readers", Reader),
    "workbench_register_stages": ("stages", Stage),
    "workbench_register_writers": ("writers", Writer),
    "workbench_register_sensors": ("sensors", Preset),
    "workbench_register_robots": ("robots", Preset),
}


@dataclass
class PluginInfo:
    """One loaded (or refused) plugin."""

    name: str
    version: str
    source: str  # "builtin" or "entry point"
    registered: list[str] = field(default_factory=list)
    error: str | None = None


@dataclass
class Registry:
    """Everything the plugins registered, keyed by name."""

    stages: dict[tuple[str, str], Stage] = field(default_factory=dict)
    readers: dict[str, Reader] = field(default_factory=dict)
    writers: dict[str, Writer] = field(default_factory=dict)
    sensors: dict[str, Preset] = field(default_factory=dict)
    robots: dict[str, Preset] = field(default_factory=dict)
    plugins: list[PluginInfo] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def stages_of(self, kind: str) -> list[Stage]:
        return [s for (k, _), s in self.stages.items() if k == kind]

    def stage(self, kind: str, name: str) -> Stage:
        if kind not in KINDS:
            raise InputError(f"unknown stage kind (kinds: {', '.join(KINDS)})", path=kind)
        try:
            return self.stages[(kind, name)]
        except KeyError:
            known = ", ".join(s.name for s in self.stages_of(kind)) or "none"
            raise InputError(
                f"no {kind} implementation named {name!r} (known: {known})", path=f"{kind}={name}"
            ) from None

    def reader_for(self, path: str) -> Reader:
        low = str(path).lower()
        best = None
        for r in self.readers.values():
            for suf in r.suffixes:
                if low.endswith(suf) and (best is None or len(suf) > best[0]):
                    best = (len(suf), r)
        if best is None:
            known = sorted({s for r in self.readers.values() for s in r.suffixes})
            raise InputError(
                f"no reader for this file type (known: {' '.join(known)})", path=str(path)
            )
        return best[1]


def _trace(msg: str) -> None:
    if os.environ.get(ENV_TRACE) == "1":
        print(f"[hook] {msg}", file=sys.stderr)


def _allowed() -> set[str] | None:
    raw = os.environ.get(ENV_ALLOW)
    if raw is None or raw.strip() == "":
        return None
    names = {n.strip() for n in raw.split(",") if n.strip()}
    return set() if names == {"none"} else names


def _check_api(plugin: object, name: str) -> str | None:
    declared = getattr(plugin, "WORKBENCH_API", hookspecs.API_VERSION)
    if declared != hookspecs.API_VERSION:
        return (
            f"built for workbench plugin API {declared}, this workbench has API "
            f"{hookspecs.API_VERSION}; install a version of {name} made for it"
        )
    return None


def _misspelt_hooks(plugin: object) -> list[str]:
    known = set(_HOOKS)
    bad = []
    for attr in dir(plugin):
        if attr.startswith("workbench_") and attr not in known:
            fn = getattr(plugin, attr, None)
            if callable(fn) and hasattr(fn, "workbench_impl"):
                bad.append(attr)
    return bad


def load_registry(extra: list[tuple[str, object]] | None = None) -> Registry:
    """Load built-ins, allowed entry points and ``extra`` (name, plugin) pairs.

    Returns the filled :class:`Registry`; failures are in ``problems``.
    """
    pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    reg = Registry()
    infos: dict[str, PluginInfo] = {}

    def add(name: str, plugin: object, version: str, source: str) -> None:
        info = PluginInfo(name, version, source)
        infos[name] = info
        reg.plugins.append(info)
        err = _check_api(plugin, name)
        bad = _misspelt_hooks(plugin)
        if bad:
            err = f"unknown hook {bad[0]!r} (misspelt? known: {', '.join(sorted(_HOOKS))})"
        if err:
            info.error = err
            reg.problems.append(f"plugin {name!r} refused: {err}")
            return
        try:
            pm.register(plugin, name=name)
        except Exception as exc:  # pluggy validation of a plugin we do not control
            info.error = f"{type(exc).__name__}: {exc}"
            reg.problems.append(f"plugin {name!r} refused: {info.error}")

    for mod_name in BUILTIN_MODULES:
        add(mod_name, importlib.import_module(mod_name), __version__, "builtin")

    allow = _allowed()
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        if allow is not None and ep.name not in allow:
            continue
        version = ep.dist.version if ep.dist is not None else "?"
        try:
            plugin = ep.load()
        except Exception as exc:  # a broken third-party import must not stop the app
            reg.plugins.append(PluginInfo(ep.name, version, "entry point", error=f"{exc!r}"))
            reg.problems.append(f"plugin {ep.name!r} failed at import: {type(exc).__name__}: {exc}")
            continue
        add(ep.name, plugin, version, "entry point")

    for name, plugin in extra or ():
        add(name, plugin, getattr(plugin, "__version__", "0"), "extra")

    pm.check_pending()

    for hook_name, (attr, cls) in _HOOKS.items():
        table: dict = getattr(reg, attr)
        for impl in getattr(pm.hook, hook_name).get_hookimpls():
            pname = impl.plugin_name
            info = infos[pname]

            def register(obj, _pname=pname, _info=info, _table=table, _attr=attr, _cls=cls):
                if not isinstance(obj, _cls):
                    raise TypeError(f"{_attr} hook must register {_cls.__name__}, got {type(obj).__name__}")
                if _attr == "stages" and obj.kind not in KINDS:
                    raise ValueError(f"stage {obj.name!r} has unknown kind {obj.kind!r}")
                key = (obj.kind, obj.name) if _attr == "stages" else obj.name
                if key in _table:
                    other = _table[key].plugin
                    label = f"{obj.kind} stage {obj.name!r}" if _attr == "stages" else f"{_attr[:-1]} {obj.name!r}"
                    reg.problems.append(
                        f"plugin {_pname!r}: {label} is already registered by {other!r}; "
                        f"the first registration is kept"
                    )
                    return
                obj = type(obj)(**{**obj.__dict__, "plugin": _pname})
                _table[key] = obj
                _info.registered.append(
                    f"{obj.kind}:{obj.name}" if _attr == "stages" else f"{_attr[:-1]}:{obj.name}"
                )
                _trace(f"{hook_name} answered by {_pname}: {_info.registered[-1]}")

            try:
                impl.function(register=register)
            except Exception as exc:  # isolate: name the plugin, keep the rest
                info.error = f"{hook_name}: {type(exc).__name__}: {exc}"
                reg.problems.append(f"plugin {pname!r} failed in {hook_name}: {type(exc).__name__}: {exc}")
    return reg
