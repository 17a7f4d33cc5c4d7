"""Routes over a cell with several setups: one route per setup, concatenated.

Between two setups the robot goes home and the operator re-fixtures the part, so no travel
segment joins the last viewpoint of one setup to the first of the next: the concatenated
:class:`~workbench.model.Tour` has a segment of length 0 there (no detour, not blocked), and
``Tour.setups`` says which setup every visit belongs to. Each viewpoint's setup is the reach
stage's choice (``Reach.setup``); chosen viewpoints no setup reaches go with the first setup
(the program leaves them out). The tour's stats merge the setups' (:func:`merged_stats`) and
keep each setup's own in ``stats["by_setup"]``.
"""

from __future__ import annotations

from numbers import Real
from typing import Callable

import numpy as np

from .model import Reach, Selection, Tour


def visit_setups(chosen: np.ndarray, reach: Reach | None) -> np.ndarray:
    """(s,) int64 setup of each chosen viewpoint id (0 when unreachable or without a reach stage)."""
    chosen = np.asarray(chosen, np.int64)
    if reach is None or not len(chosen):
        return np.zeros(len(chosen), np.int64)
    return np.maximum(reach.setup[chosen], 0).astype(np.int64)


PER_SETUP_ONLY = frozenset({"threshold"})
"""Numeric stats that mean nothing over several setups (a clustering distance): by_setup only."""


def merged_stats(stats: list[dict]) -> dict:
    """The stats of several setups' tours as one tour's, over the keys any of them has.

    ``min_*`` take the least value, ``max_*`` the largest, booleans hold when they hold in every
    setup that has them, other numbers (counts, lengths, seconds) add up. Strings, lists and
    dicts, and keys whose type differs between setups, are left out (they stay in ``by_setup``).
    """
    keys = list(dict.fromkeys(k for s in stats for k in s))
    out: dict = {}
    for key in keys:
        if key in PER_SETUP_ONLY:
            continue
        values = [s[key] for s in stats if key in s]
        if all(isinstance(v, (bool, np.bool_)) for v in values):
            out[key] = bool(all(values))
        elif all(isinstance(v, Real) and not isinstance(v, (bool, np.bool_)) for v in values):
            if key.startswith("min_"):
                out[key] = min(values)
            elif key.startswith("max_"):
                out[key] = max(values)
            else:
                out[key] = sum(values)
    return out


def concatenate(tours: list[Tour], setups: list[int]) -> Tour:
    """One tour visiting ``tours`` one after another; ``setups[i]`` is the setup of ``tours[i]``."""
    order = np.concatenate([t.order for t in tours]).astype(np.int64)
    groups, offset = [], 0
    for t in tours:
        groups.append(np.asarray(t.groups, np.int64) + offset)
        offset += int(t.groups.max()) + 1 if len(t.groups) else 0

    def joined(name: str, gap):
        parts = []
        for n, t in enumerate(tours):
            if n:
                parts.append(np.array([gap]))
            parts.append(getattr(t, name))
        return np.concatenate(parts)

    waypoints: list[np.ndarray] = []
    for n, t in enumerate(tours):
        if n:
            waypoints.append(np.zeros((0, 3)))
        waypoints.extend(t.waypoints)
    q = np.concatenate([t.q for t in tours]) if all(len(t.q) == len(t.order) for t in tours) else np.zeros((0, 6))
    stats = merged_stats([t.stats for t in tours])
    stats["by_setup"] = [dict(t.stats, setup=s) for t, s in zip(tours, setups)]
    return Tour(order=order, groups=np.concatenate(groups), length=float(sum(t.length for t in tours)),
                euclidean_length=float(sum(t.euclidean_length for t in tours)), method=tours[0].method,
                bound=float(sum(t.bound for t in tours)), blocked=joined("blocked", False).astype(bool),
                segment_lengths=joined("segment_lengths", 0.0).astype(np.float64),
                flagged=joined("flagged", False).astype(bool), waypoints=tuple(waypoints),
                joint_time=float(sum(t.joint_time for t in tours)), q=q,
                setups=np.repeat(np.asarray(setups, np.int64), [len(t.order) for t in tours]),
                cost=tours[0].cost, stats=stats)


def per_setup(route: Callable[[dict, dict, object], Tour], inputs: dict, params: dict, progress) -> Tour:
    """``route(inputs, params, progress)`` on the chosen viewpoints of each setup in turn, concatenated.

    ``inputs["selection"]`` is replaced by each setup's part of it (in the selection's order);
    with one setup the route runs once on everything.
    """
    sel: Selection = inputs["selection"]
    chosen = np.asarray(sel.chosen, np.int64)
    setup_of = visit_setups(chosen, inputs.get("reach"))
    ids = np.unique(setup_of)
    if len(ids) <= 1:
        tour = route(inputs, params, progress)
        return Tour(**{**tour.__dict__, "setups": np.full(len(tour.order), ids[0] if len(ids) else 0, np.int64)})
    tours = []
    for s in ids:
        sub = Selection(chosen=chosen[setup_of == s], method=sel.method, status=sel.status)
        tours.append(route({**inputs, "selection": sub}, params, progress))
    return concatenate(tours, [int(s) for s in ids])
