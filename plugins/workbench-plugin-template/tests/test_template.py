"""The template plugin: its reader, its stage, and discovery as a third party installs it."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from workbench.api import Progress
from workbench.errors import ReaderError
from workbench.sensor import KP_D50
from workbench.model import Viewpoints

import workbench_plugin_template as template

TRI = """# two triangles on two surfaces
s left
v 0 0 0
v 0.1 0 0
v 0 0.1 0
f 0 1 2
s right
v 0.1 0.1 0
f 1 3 2
"""


def test_reader_surfaces_and_area(tmp_path):
    p = tmp_path / "two.tri"
    p.write_text(TRI)
    mesh = template.read_tri(p)
    assert mesh.faces.tolist() == [[0, 1, 2], [1, 3, 2]]
    assert mesh.surface_of_face.tolist() == [0, 1]
    assert mesh.surface_names == ("left", "right")
    assert mesh.face_areas.sum() == pytest.approx(0.01)
    assert np.allclose(mesh.face_normals, [0, 0, 1])


def test_reader_names_the_line(tmp_path):
    p = tmp_path / "bad.tri"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 one 0\n")
    with pytest.raises(ReaderError, match=r"bad\.tri:line 3: cannot parse 'v 0 one 0'"):
        template.read_tri(p)


def test_filter_keeps_far_viewpoints():
    k = 4
    views = Viewpoints(positions=np.zeros((k, 3)), directions=np.tile([0.0, 0.0, -1.0], (k, 1)),
                       ups=np.tile([0.0, 1.0, 0.0], (k, 1)), standoffs=np.array([0.7, 0.8, 1.2, 0.79]),
                       patch=np.zeros(k, np.int64), faces=tuple(np.zeros(1, np.int64) for _ in range(k)),
                       bound_by=("focus",) * k, sensor=KP_D50)
    sel = template.select_min_standoff({"viewpoints": views}, {"min_standoff": 0.8}, Progress())
    assert sel.chosen.tolist() == [1, 2]


def _workbench(*args, cwd=None):
    env = {k: v for k, v in os.environ.items() if k != "WORKBENCH_PLUGINS"}
    return subprocess.run([sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True,
                          env=env, cwd=cwd)


def test_discovery_lists_name_version_and_registrations(installed):
    r = _workbench("plugins")
    assert r.returncode == 0, r.stderr
    line = next(l for l in r.stdout.splitlines() if l.startswith("template "))
    assert line.split()[1:4] == ["0.1.0", "entry", "point"]
    assert "reader:tri" in line and "select:select_min_standoff" in line


def test_script_replay_uses_the_plugin(installed, tmp_path):
    part = tmp_path / "plate.tri"
    # a 0.3 x 0.2 m plate of 2 x 2 quads
    xs, ys = np.meshgrid(np.linspace(0, 0.3, 3), np.linspace(0, 0.2, 3), indexing="xy")
    lines = [f"v {x} {y} 0" for x, y in zip(xs.ravel(), ys.ravel())]
    for j in range(2):
        for i in range(2):
            a = j * 3 + i
            lines += [f"f {a} {a + 1} {a + 4}", f"f {a} {a + 4} {a + 3}"]
    part.write_text("\n".join(lines) + "\n")
    script = tmp_path / "session.toml"
    script.write_text(
        'version = 1\n\n[[action]]\ndo = "open"\npath = "plate.tri"\n\n'
        '[[action]]\ndo = "use"\nkind = "view"\nname = "view_recursive"\n\n'
        '[[action]]\ndo = "use"\nkind = "select"\nname = "select_min_standoff"\n\n'
        '[[action]]\ndo = "set"\nkey = "select.min_standoff"\nvalue = 0.5\n\n'
        '[[action]]\ndo = "export"\nout = "out"\n')
    r = _workbench("--script", str(script))
    assert r.returncode == 0, r.stderr
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["part"]["triangles"] == 8
    assert plan["selection"]["method"] == "min_standoff"
    assert plan["parameters"]["select.min_standoff"] == 0.5
    assert plan["coverage"]["area_percent"] == pytest.approx(100.0)
