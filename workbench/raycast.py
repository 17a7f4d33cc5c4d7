"""One trimesh per part mesh, shared by every stage that casts rays or queries distances.

Building embree's scene and the rtree of a mesh takes tens of milliseconds. The occlusion test
of the view stage, the verifier and the route's collision checks of one part, and every re-plan
after a parameter change, reuse the same ones: the read stage's Mesh is cached by the pipeline,
so it is the same object from run to run. The cache holds the Mesh weakly and drops its trimesh
with it.
"""

from __future__ import annotations

import threading
import weakref

import trimesh

from .model import Mesh

_meshes: "weakref.WeakKeyDictionary[Mesh, trimesh.Trimesh]" = weakref.WeakKeyDictionary()
_lock = threading.Lock()


def part_trimesh(mesh: Mesh) -> trimesh.Trimesh:
    """The shared, unprocessed trimesh of ``mesh`` (same vertices, faces and face order)."""
    with _lock:
        tm = _meshes.get(mesh)
        if tm is None:
            tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
            _meshes[mesh] = tm
        return tm


def part_rays(mesh: Mesh):
    """The shared ray intersector of ``mesh`` (embree when embreex is installed)."""
    tm = part_trimesh(mesh)
    with _lock:
        return tm.ray


def part_tree(mesh: Mesh):
    """The shared rtree of ``mesh``'s triangle bounding boxes."""
    tm = part_trimesh(mesh)
    with _lock:
        return tm.triangles_tree
