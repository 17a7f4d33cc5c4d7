"""Pipeline order, parameter fingerprints, caching, validation, cancel."""

from pathlib import Path

import numpy as np
import pytest

from workbench import hookimpl
from workbench.api import Progress, Stage
from workbench.errors import Cancelled, InputError, ParameterError, PluginError
from workbench.model import Mesh, Surfaces
from workbench.params import Param
from workbench.pipeline import Pipeline
from workbench.plugins import load_registry



@pytest.fixture
def part(three_surfaces):
    return three_surfaces


ALL = ("read", "segment", "adjacency", "merge", "sensor", "view", "robot", "cell", "reach", "select",
       "verify", "route")


def _calls(pipe):
    return tuple(pipe.calls[k] for k in ALL)


def test_theta_change_reruns_merge_and_after_only(part):
    pipe = Pipeline(load_registry())
    pipe.open(part)
    r1 = pipe.run()
    assert _calls(pipe) == (1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1)
    assert r1.artifacts["surfaces"].count == 3
    # normals +z, 11.31 deg off +z, and -x: the first two merge at 45 deg; adding the
    # wall would put the average 26.57 deg off +z and the wall 63.43 deg off it.
    assert len(r1.artifacts["patches"]) == 2
    pipe.set("merge.theta_th", 5)
    r2 = pipe.run()
    # the default cell's setups are chosen for the candidates, so it follows the view stage
    assert _calls(pipe) == (1, 1, 1, 2, 1, 2, 1, 2, 2, 2, 2, 2)
    assert {k: r.status for k, r in r2.records.items()} == {
        "read": "cached", "segment": "cached", "adjacency": "cached", "merge": "done",
        "sensor": "cached", "view": "done", "robot": "cached", "cell": "done", "reach": "done",
        "select": "done", "verify": "done", "route": "done"}
    assert len(r2.artifacts["patches"]) == 3  # 11.31 > 2 * 5 deg: nothing is tried
    pipe.set("merge.theta_th", 45)  # back: served from the cache
    pipe.run()
    assert _calls(pipe) == (1, 1, 1, 2, 1, 2, 1, 2, 2, 2, 2, 2)
    pipe.set("adjacency.threshold", 0.001)
    pipe.run()
    assert _calls(pipe) == (1, 1, 2, 3, 1, 3, 1, 3, 3, 3, 3, 3)
    pipe.set("sensor.l", 3.0)  # a sensor change re-plans the views, not the patches
    pipe.run()
    assert _calls(pipe) == (1, 1, 2, 3, 2, 4, 1, 4, 4, 4, 4, 4)
    pipe.set("read.units", "mm")  # a new mesh: the default cell is placed anew; the arm is kept
    pipe.run()
    assert _calls(pipe) == (2, 2, 3, 4, 2, 5, 1, 5, 5, 5, 5, 5)


def test_editing_the_file_invalidates(part):
    pipe = Pipeline(load_registry())
    pipe.open(part)
    pipe.run()
    part.write_text(part.read_text().replace("0.4 0.2 0.2", "0.4 0.2 0.3"))
    pipe.open(part)
    pipe.run()
    assert pipe.calls["read"] == 2


def test_parameter_errors_name_the_key(part):
    pipe = Pipeline(load_registry())
    with pytest.raises(ParameterError, match=r"^merge\.theta_th: 120 deg is out of range"):
        pipe.set("merge.theta_th", 120)
    with pytest.raises(ParameterError, match=r"^merge\.nope: .*known: theta_th"):
        pipe.set("merge.nope", 1)
    with pytest.raises(ParameterError, match=r"^nokind\.x: expected <kind>\.<param>"):
        pipe.set("nokind.x", 1)
    with pytest.raises(InputError, match=r"no merge implementation named 'zzz' \(known: fpag"):
        pipe.choose("merge", "zzz")


# -- plugin stages exercising the boundary -----------------------------------------

def _tetra(inputs, params, progress):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return Mesh(v, f, source=inputs["part"].path)


class Faulty:
    @hookimpl
    def workbench_register_stages(self, register):
        register(Stage(kind="read", name="tetra", run=_tetra, requires=("part",)))
        register(Stage(kind="segment", name="crash", run=lambda i, p, g: 1 / 0, requires=("mesh",)))
        register(Stage(kind="segment", name="malformed", requires=("mesh",),
                       run=lambda i, p, g: Surfaces(np.zeros((4, 2), np.int64), 1, "bad")))
        register(Stage(kind="segment", name="wrongtype", requires=("mesh",), run=lambda i, p, g: "x"))
        register(Stage(kind="segment", name="slow", requires=("mesh",), run=_slow,
                       params=(Param("steps", "int", 1000, min=1),)))


def _slow(inputs, params, progress):
    for i in range(params["steps"]):
        progress(i, params["steps"])
        if i == 10:
            progress.cancel()
    raise AssertionError("not cancelled")


def _pipe(part, seg):
    pipe = Pipeline(load_registry(extra=[("faulty", Faulty())]), {"read": "tetra", "segment": seg})
    pipe.open(part)
    return pipe


def test_stage_exception_names_plugin(part):
    with pytest.raises(PluginError, match=r"stage 'crash' of plugin 'faulty' failed: ZeroDivisionError"):
        _pipe(part, "crash").run()


def test_malformed_artifact_caught_at_boundary(part):
    pipe = _pipe(part, "malformed")
    with pytest.raises(PluginError, match=r"plugin 'faulty' failed: returned a malformed Surfaces: .*shape"):
        pipe.run()
    assert pipe.records["segment"].status == "failed"
    assert pipe.records["read"].status == "done"
    with pytest.raises(PluginError, match="returned str, expected Surfaces"):
        _pipe(part, "wrongtype").run()


def test_cancel_through_progress(part):
    pipe = _pipe(part, "slow")
    with pytest.raises(Cancelled):
        pipe.run(progress=Progress())
    assert pipe.calls["segment"] == 1 and pipe.records["segment"].status == "pending"


def test_upto_runs_a_prefix(part):
    pipe = Pipeline(load_registry())
    pipe.open(part)
    res = pipe.run("segment")
    assert set(res.records) == {"read", "segment"} and "patches" not in res.artifacts


def test_missing_part():
    pipe = Pipeline(load_registry())
    with pytest.raises(InputError, match=r"nowhere\.wrl: no such file"):
        pipe.open("nowhere.wrl")


class ReaderWithOption:
    seen: list = []

    @hookimpl
    def workbench_register_readers(self, register):
        from workbench.api import Reader

        def read(path, params):
            ReaderWithOption.seen.append(dict(params))
            return _tetra({"part": type("P", (), {"path": str(path)})()}, {}, None)

        register(Reader(name="tet", suffixes=(".tet",), read=read,
                        params=(Param("density", "int", 3, min=1, max=9),)))


def test_reader_parameters_are_read_parameters(tmp_path):
    part = tmp_path / "x.tet"
    part.write_text("tetra")
    pipe = Pipeline(load_registry(extra=[("tet", ReaderWithOption())]))
    pipe.open(part)
    assert pipe.params_of("read") == {"units": "auto", "density": 3}
    pipe.run("read")
    pipe.set("read.density", 7)
    pipe.run("read")
    assert ReaderWithOption.seen[-2:] == [{"density": 3}, {"density": 7}]
    assert pipe.calls["read"] == 2
    with pytest.raises(ParameterError, match=r"read\.density: 10 is out of range"):
        pipe.set("read.density", 10)


def test_a_warm_process_plans_what_a_fresh_one_does():
    """The per-part memos (view outcomes, IK per pose, ray scenes) never change a result: the
    floor pan at theta_th 30 after a run at 45 equals a run with every memo emptied."""
    import workbench.robot as robot_module
    from workbench.plugins import load_registry
    from workbench.stages import view_cells

    part = Path(__file__).resolve().parents[1] / "sample_parts" / "floorpan.wrl"

    def plan(warm_first: bool):
        pipe = Pipeline(load_registry())
        pipe.open(part)
        if warm_first:
            pipe.run("select")
        pipe.set("merge.theta_th", 30)
        art = pipe.run("select").artifacts
        return art["selection"].chosen.tolist(), art["reach"].reachable.tolist(), art["cell"].stats["gains"]

    warm = plan(True)
    view_cells._MEMO.clear()
    robot_module._IK_MEMO.clear()
    assert plan(False) == warm
