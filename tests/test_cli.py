"""The headless CLI: table, plan.json, exit codes, nothing half-written."""

import json
import subprocess
import sys

import pytest

from workbench.cli import main


@pytest.fixture
def part(three_surfaces):
    return three_surfaces


def test_plan_writes_json_and_table(part, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(part), "--out", str(out), "--theta-th", "45"]) == 0
    text = capsys.readouterr().out
    assert "merge      fpag" in text and "2 flat patches (theta_th 45 deg)" in text
    assert "segment    auto" in text and "3 surfaces (file)" in text
    plan = json.loads((out / "plan.json").read_text())
    assert plan["schema"] == "workbench.plan/1"
    assert plan["part"]["triangles"] == 6 and plan["part"]["surfaces"] == 3
    assert plan["parameters"]["merge.theta_th"] == 45.0
    assert len(plan["patches"]) == 2
    assert sorted(f for p in plan["patches"] for f in p["faces"]) == list(range(6))
    run = json.loads((out / "run.json").read_text())
    assert set(run["timings"]) == {"read", "segment", "adjacency", "merge", "sensor", "view", "robot", "cell",
                                   "reach", "select", "verify", "route"}
    assert "timings" not in plan and "seconds" not in json.dumps(plan)
    # default flow: cell candidates, reach, kinematically weighted cover (dissertation 3.1-3.2)
    assert plan["stages"]["view"] == "view_cells" and plan["stages"]["select"] == "select_cover"
    reach = {r["viewpoint"]: r for r in plan["reach"]}
    assert all(reach[v]["reachable"] for v in plan["selection"]["viewpoints"])
    assert plan["selection"]["status"] == "optimal"
    assert 0 < plan["coverage"]["area_percent"] <= 100.0
    assert all(u["reason"] for u in plan["coverage"]["uncovered"])
    assert round(plan["sensor"]["D1"], 2) == 1.76
    assert (out / "program.v2").read_text().startswith(".PROGRAM inspect()")


def test_recursive_flow_covers_everything(part, tmp_path):
    out = tmp_path / "rec"
    assert main(["plan", str(part), "--out", str(out), "--quiet", "--use", "view=view_recursive",
                 "--use", "select=select_all"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["coverage"]["area_percent"] == 100.0
    assert plan["selection"]["viewpoints"] == list(range(len(plan["viewpoints"])))
    assert all(p["theta_mda"] <= 45 for p in plan["patches"])
    assert not list(out.glob(".*tmp"))


def test_plan_json_is_reproducible(part, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["plan", str(part), "--out", str(a), "--quiet"]) == 0
    assert main(["plan", str(part), "--out", str(b), "--quiet"]) == 0
    assert (a / "plan.json").read_bytes() == (b / "plan.json").read_bytes()


def test_render_writes_views_overview_and_glb(part, tmp_path):
    out = tmp_path / "r"
    assert main(["plan", str(part), "--out", str(out), "--render", "--quiet"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    views = sorted(p.name for p in (out / "views").glob("*.png"))
    assert views == [f"v{i:04d}.png" for i in plan["selection"]["viewpoints"]]
    assert (out / "overview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "scene.glb").read_bytes()[:4] == b"glTF"


def test_set_and_use(part, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["plan", str(part), "--out", str(out), "--set", "merge.theta_th=5",
                 "--use", "segment=growth", "--use", "view=view_recursive", "--use", "select=select_all"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert len(plan["patches"]) == 3 and plan["stages"]["segment"] == "growth"


@pytest.mark.parametrize("args, msg", [
    (["--theta-th", "100"], "merge.theta_th: 100 deg is out of range"),
    (["--set", "merge.theta_th"], "merge.theta_th: expected KIND.PARAM=VALUE"),
    (["--use", "merge=nothing"], "no merge implementation named 'nothing'"),
    (["--units", "furlong"], "read.units: 'furlong' is not one of"),
])
def test_bad_options_exit_2(part, tmp_path, capsys, args, msg):
    out = tmp_path / "o"
    assert main(["plan", str(part), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0]
    assert not out.exists()


def test_bad_part_exit_2_no_output(tmp_path, capsys):
    bad = tmp_path / "bad.wrl"
    bad.write_text("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet { coord Coordinate { point [0 0 0, 1 0 0, 0 1 0] }\n coordIndex [0 1 7 -1] } }\n")
    out = tmp_path / "o"
    assert main(["plan", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "line" in err[0]
    assert not out.exists()


def test_unknown_suffix_and_missing_file(tmp_path, capsys):
    p = tmp_path / "x.dwg"
    p.write_text("x")
    assert main(["plan", str(p)]) == 2
    assert "no reader for this file type" in capsys.readouterr().err
    assert main(["plan", str(tmp_path / "none.wrl")]) == 2


def test_console_script_no_traceback(tmp_path):
    bad = tmp_path / "e.stl"
    bad.write_bytes(b"")
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "plan", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and str(bad) in r.stderr
