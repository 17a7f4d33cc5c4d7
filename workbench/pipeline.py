"""Runs the stage kinds in order and caches each result by fingerprint.

A stage's fingerprint is a hash of its kind, implementation, version, its
resolved parameters and the fingerprints of exactly the artifacts it
requires. Changing ``merge.theta_th`` therefore changes the fingerprint of
``merge`` and of everything that requires ``patches``, but not of ``read``,
``segment`` or ``adjacency``, whose cached results are reused.

Parameters are keyed ``"<kind>.<param>"`` (``merge.theta_th``), so a setting
survives switching to another implementation that declares the same name.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter, OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .api import DEFAULTS, KINDS, PROVIDES, Progress, Stage
from .errors import Cancelled, InputError, ParameterError, PluginError, WorkbenchError
from .model import ARTIFACT_TYPES, PartRef
from .params import resolve
from .plugins import Registry

CACHE_PER_KIND = 6


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes; InputError if it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except OSError as exc:
        raise InputError(exc.strerror or "cannot read file", path=str(path)) from None
    return h.hexdigest()


def _hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:32]


@dataclass
class StageRecord:
    """What happened to one stage in the last run."""

    kind: str
    name: str
    status: str = "pending"  # pending, running, done, cached, failed, stale, skipped
    seconds: float = 0.0
    fingerprint: str = ""
    error: str = ""


@dataclass
class RunResult:
    artifacts: dict[str, Any]
    records: dict[str, StageRecord]
    parameters: dict[str, Any]
    warnings: list[str] = field(default_factory=list)

    @property
    def timings(self) -> dict[str, float]:
        return {k: r.seconds for k, r in self.records.items() if r.status in ("done", "cached")}


class Pipeline:
    """A part, a chosen implementation per kind, parameters, and a result cache.

    Parameters
    ----------
    registry : Registry
        From :func:`workbench.plugins.load_registry`.
    choices : dict, optional
        ``kind -> implementation name``; defaults from :data:`workbench.api.DEFAULTS`.
    """

    def __init__(self, registry: Registry, choices: dict[str, str] | None = None):
        self.registry = registry
        self.choices: dict[str, str] = {}
        for kind in KINDS:
            names = [s.name for s in registry.stages_of(kind)]
            default = DEFAULTS.get(kind)
            if default in names:
                self.choices[kind] = default
            elif names:
                self.choices[kind] = names[0]
        for kind, name in (choices or {}).items():
            self.choose(kind, name)
        self.values: dict[str, Any] = {}
        self.part: PartRef | None = None
        self.calls: Counter[str] = Counter()
        self._cache: dict[str, OrderedDict[str, tuple[Any, float, list[str]]]] = {
            k: OrderedDict() for k in KINDS}  # fingerprint -> (artifact, seconds, warnings it gave)
        self.records: dict[str, StageRecord] = {}

    # -- configuration -----------------------------------------------------
    def choose(self, kind: str, name: str) -> None:
        """Select implementation ``name`` for ``kind`` (InputError if unknown)."""
        self.registry.stage(kind, name)
        self.choices[kind] = name

    def stage(self, kind: str) -> Stage:
        return self.registry.stage(kind, self.choices[kind])

    def set(self, key: str, value: Any) -> Any:
        """Set ``"<kind>.<param>"`` after checking it against the declaration."""
        kind, _, pname = key.partition(".")
        if kind not in KINDS or not pname:
            raise ParameterError(
                f"expected <kind>.<param> with kind one of {', '.join(KINDS)}", path=key
            )
        stage = self.stage(kind)
        decl = {p.name: p for p in self.declared(kind)}
        if pname not in decl:
            known = ", ".join(sorted(decl)) or "none"
            raise ParameterError(f"{kind} stage {stage.name!r} has no such parameter (known: {known})", path=key)
        v = decl[pname].coerce(value, kind)
        self.values[key] = v
        return v

    def declared(self, kind: str) -> tuple:
        """Parameters of ``kind``'s chosen stage; a stage that requires ``readers`` also takes
        every registered reader's parameters (the first declaration of a name wins)."""
        stage = self.stage(kind)
        params = list(stage.params)
        if "readers" in stage.requires:
            names = {p.name for p in params}
            for reader in self.registry.readers.values():
                for p in reader.params:
                    if p.name not in names:
                        names.add(p.name)
                        params.append(p)
        return tuple(params)

    def params_of(self, kind: str) -> dict[str, Any]:
        declared = self.declared(kind)
        names = {p.name for p in declared}
        given = {k.partition(".")[2]: v for k, v in self.values.items()
                 if k.partition(".")[0] == kind and k.partition(".")[2] in names}
        return resolve(declared, given, kind)

    def all_parameters(self) -> dict[str, Any]:
        """Every value in use, defaults included, keyed ``<kind>.<param>``."""
        out = {}
        for kind in self.active_kinds():
            for k, v in self.params_of(kind).items():
                out[f"{kind}.{k}"] = v
        return out

    def open(self, path: str | Path, label: str | None = None) -> PartRef:
        """Set the part file; its content digest enters every fingerprint.

        ``label`` is the path as the user wrote it, when ``path`` was resolved from it.
        """
        p = Path(path)
        if not p.is_file():
            raise InputError("no such file", path=str(label or path))
        self.part = PartRef(str(path), file_digest(p), label=str(label or path))
        return self.part

    def active_kinds(self, upto: str | None = None) -> list[str]:
        kinds = [k for k in KINDS if k in self.choices]
        if upto is not None:
            if upto not in KINDS:
                raise InputError(f"unknown stage kind (kinds: {', '.join(KINDS)})", path=upto)
            kinds = kinds[: kinds.index(upto) + 1] if upto in kinds else kinds
        return kinds

    # -- fingerprints --------------------------------------------------------
    def fingerprints(self, upto: str | None = None) -> dict[str, str]:
        """Fingerprint of each active kind's result under the current settings."""
        if self.part is None:
            raise InputError("no part opened")
        fps: dict[str, str] = {
            "part": _hash(["part", self.part.digest]),
            "readers": _hash(sorted((r.name, r.plugin, r.suffixes) for r in self.registry.readers.values())),
            "sensors": _hash(sorted((s.name, s.plugin) for s in self.registry.sensors.values())),
            "robots": _hash(sorted((s.name, s.plugin) for s in self.registry.robots.values())),
        }
        out = {}
        for kind in self.active_kinds(upto):
            stage = self.stage(kind)
            missing = [r for r in stage.requires if r not in fps]
            if missing:
                raise PluginError(stage.plugin, f"requires {missing[0]!r}, which no earlier stage provides", stage.name)
            fp = _hash([kind, stage.name, stage.plugin, stage.version,
                        self.params_of(kind), [fps[r] for r in stage.requires]])
            fps[PROVIDES[kind]] = fp
            out[kind] = fp
        return out

    # -- running -------------------------------------------------------------
    def run(self, upto: str | None = None, progress: Progress | None = None) -> RunResult:
        """Run (or reuse) every active stage up to ``upto``.

        Raises InputError for bad input, PluginError naming the plugin whose
        stage failed or returned a malformed artifact, Cancelled on cancel.
        """
        progress = progress or Progress()
        fps = self.fingerprints(upto)
        artifacts: dict[str, Any] = {"part": self.part, "readers": dict(self.registry.readers),
                                     "sensors": dict(self.registry.sensors),
                                     "robots": dict(self.registry.robots)}
        self.records = {k: StageRecord(k, self.choices[k], fingerprint=fps[k]) for k in fps}
        warnings: list[str] = []  # each stage's own, replayed from the cache when reused
        for kind, fp in fps.items():
            stage = self.stage(kind)
            rec = self.records[kind]
            cache = self._cache[kind]
            if fp in cache:
                art, secs, warned = cache[fp]
                cache.move_to_end(fp)
                rec.status, rec.seconds = "cached", secs
                warnings += warned
                artifacts[PROVIDES[kind]] = art
                continue
            rec.status = "running"
            inputs = {r: artifacts[r] for r in stage.requires}
            params = self.params_of(kind)
            t0 = time.perf_counter()
            before = len(progress.warnings)
            try:
                self.calls[kind] += 1
                art = stage.run(inputs, params, progress.for_stage(kind))
                self._validate(stage, art)
            except (WorkbenchError, KeyboardInterrupt) as exc:
                rec.status, rec.error = "failed", str(exc)
                if isinstance(exc, Cancelled):
                    rec.status = "pending"
                raise
            except Exception as exc:  # any bug in a stage is reported with its plugin
                rec.status, rec.error = "failed", f"{type(exc).__name__}: {exc}"
                raise PluginError(stage.plugin, rec.error, stage.name) from exc
            rec.seconds = time.perf_counter() - t0
            rec.status = "done"
            warned = progress.warnings[before:]
            warnings += warned
            cache[fp] = (art, rec.seconds, warned)
            while len(cache) > CACHE_PER_KIND:
                cache.popitem(last=False)
            artifacts[PROVIDES[kind]] = art
        return RunResult(artifacts, dict(self.records), self.all_parameters(), warnings)

    @staticmethod
    def _validate(stage: Stage, art: Any) -> None:
        want = ARTIFACT_TYPES[PROVIDES[stage.kind]]
        if not isinstance(art, want):
            raise PluginError(
                stage.plugin, f"returned {type(art).__name__}, expected {want.__name__}", stage.name
            )
        try:
            art.validate()
        except (ValueError, TypeError, AttributeError, IndexError) as exc:
            raise PluginError(stage.plugin, f"returned a malformed {want.__name__}: {exc}", stage.name) from None
