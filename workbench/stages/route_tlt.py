"""Stage ``route_tlt``: the two-level TSP of dissertation 4.3 (see :mod:`workbench.route`), per setup
of the cell (:func:`workbench.setup_route.per_setup`)."""

from __future__ import annotations

import time

import numpy as np

from .. import hookimpl
from ..api import Stage
from ..model import Tour
from ..route import TLT_PARAMS, clustered_problem, make_tour, two_level
from ..setup_route import per_setup
from ..tsp import path_length


def run(inputs, params, progress) -> Tour:
    return per_setup(_tlt, inputs, params, progress)


def _tlt(inputs, params, progress) -> Tour:
    prob, trivial = clustered_problem(inputs, params, progress, "tlt")
    if trivial is not None:
        return trivial
    n = len(prob.ids)
    t0 = time.perf_counter()
    order, groups, stats = two_level(prob.cost, prob.points, params["n_g"], params["n_p"], params["n_step"],
                                     params["t0"], params["dp_max"], progress)
    stats["seconds"] = time.perf_counter() - t0
    stats["initial_length"] = path_length(np.arange(n), prob.cost)
    return make_tour(prob, order, groups, "tlt", params, bound=stats["bound"], stats=stats)


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="route", name="route_tlt", run=run, requires=("viewpoints", "selection", "mesh", "reach"),
                   params=TLT_PARAMS,
                   help="Two-level TSP (dissertation 4.3): clustering, inter-group path, Hoogeveen paths."))
