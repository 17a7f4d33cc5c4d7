"""Cell partition, generating subpatches and candidate viewpoints (seed 3.1.3).

For each flat patch:

1. **Grid.** The minimum-area rectangle (:func:`workbench.bbox.min_area_rectangle`) of the
   patch's vertices projected on the plane perpendicular to its average normal, W_b across and
   L_b along (``W_b <= L_b``), is divided into square cells of side ``D_in``:
   ``N = ceil(W_b / D_in)`` rows across, ``M = ceil(L_b / D_in)`` columns along (a ratio within
   1e-9 of an integer counts as that integer). Cell (i, j), 0-based, has index ``i * M + j``
   within the patch; the outermost rows and columns extend to infinity, so no area can fall
   outside the grid through rounding.
2. **Exact assignment.** Every triangle is clipped against the grid in the patch plane
   (Sutherland-Hodgman, first against every row band, then every column band, each band
   vectorised over all the polygons that reach it). Clipped vertices carry barycentric
   coordinates, interpolated along with the plane coordinates, and are lifted back to 3-D from
   them, so they lie on their triangle. A cell's geometry is its pieces: convex polygons of at
   most 7 corners, each with the normal of its parent face. The pieces of a face sum to its
   area; pieces of at most ``1e-13`` of their face's area (a vertex on a grid line) are dropped
   as rounding slivers. A cell without pieces is **empty** and not part of the cover universe;
   the non-empty cells of all patches get global ids ``0 .. c-1`` in patch order, then index
   order.
3. **Patterns.** From the field of view ``W_f x L_f`` (``fov``: ``at_D2`` the field at the near
   focus limit, 0.302 x 0.403 m for the KP-D50; ``max`` :meth:`Sensor.max_fov`),
   ``N_f = floor(W_f / D_in)``, ``M_f = floor(L_f / D_in)``: Pat(N_f, M_f) is the largest block of
   whole cells that fits the field. The dissertation writes ceil, with W_f / D_in = 0.3 / 0.1 = 3
   exactly, where both agree; with ceil, 0.302 m would give 4 rows, a pattern larger than the
   field, and a ``D_in`` wider than the field would still give N_f = 1. Pat(i, j),
   ``i <= N_f, j <= M_f`` (i rows across, j columns along) is mapped at every location, and
   those with ``j > N_f`` also transposed (j rows, i columns), as in the N_gs formula of 3.1.3
   (:func:`count_generating_subpatches`, :func:`generating_subpatches`).
4. **Candidates.** Generating subpatches whose cells are all empty are skipped. Two
   subpatches with the same non-empty cells are the same candidate: the set is that of the
   tightest block around its non-empty cells, so duplicates are found from that block before
   anything is planned, and the first in enumeration order is kept (their viewpoints would be
   identical). Each distinct subpatch gets the bounding-box viewpoint of
   :func:`workbench.viewpoint.plan_view` on **the corners of all pieces of its cells** with their
   face normals, seen along minus their area-weighted normal, with no split: so it sees exactly
   the area of those cells. Its ``faces`` are every face with a piece in those cells, and its
   ``cells`` their global ids. Infeasible subpatches are dropped.
5. **Occlusion** (``occlusion``): rays from the viewpoint to the samples of every piece of its
   cells (centroid and corners pulled 1e-6 m inwards, :func:`workbench.viewpoint.polygon_samples`,
   tested by :class:`workbench.viewpoint.RayTest` like the recursive planner), batched over
   candidates. A candidate with any hidden sample tries the tilted lines of sight of
   :func:`workbench.viewpoint.tilted_fronts` (15 and 30 deg, towards the hidden samples first,
   within the eq. 2.20 cone), each with its own box and standoff, and takes the first that
   sees every sample; if none does it is dropped (reason ``occluded``). A cell is never split:
   a cell that no single view sees whole stays uncovered.

A cell that no candidate covers is reported in ``stats["uncovered_cells"]`` with the reason its
single-cell subpatch Pat(1, 1) failed (the smallest view of it, so the most telling), and every
face with a piece in it is listed in ``uncovered_faces`` with that reason: such a face cannot
be fully covered. It stays in the universe, so a cover stage must report it too.

Limits, checked before anything is built, each raising ParameterError naming the parameter:
``D_in`` wider than the field (N_f = 0); more grid cells (empty ones included, counted from the
rectangles alone) than ``max_cells``; more generating subpatches (the N_gs formula summed over
the patches) than ``max_candidates``.
"""

from __future__ import annotations

import hashlib
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .. import hookimpl
from ..api import Stage
from ..bbox import min_area_rectangle
from ..errors import ParameterError
from ..geometry import tangent_basis
from ..model import Mesh, Patch, Viewpoints
from ..params import Param
from ..sensor import Sensor
from ..viewpoint import (RAY_CHUNK, Failure, RayTest, View, plan_view, plan_views, polygon_samples,
                         tilted_fronts, view_inputs, viewpoints_of)

PARAMS = (
    Param("D_in", "float", 0.1, unit="m", min=0.005, max=2.0,
          help="Side of the square surface cells; smaller cells give more candidates and a "
               "larger set-cover model."),
    Param("fov", "choice", "at_D2", choices=("at_D2", "max"),
          help="Field of view that bounds the generating patterns: at the near focus limit D2 "
               "(seed 3.1.5), or the largest one focus and resolution allow."),
    Param("max_cells", "int", 20_000, min=1, max=10_000_000,
          help="Most grid cells (over all patches, empty ones included) before D_in is refused."),
    Param("max_candidates", "int", 200_000, min=1, max=100_000_000,
          help="Most generating subpatches (the N_gs formula over all patches) before D_in is "
               "refused."),
    Param("occlusion", "bool", True,
          help="Cast rays to every piece of a candidate's cells; drop candidates that do not see "
               "all of them."),
)

SNAP = 1e-9
"""Relative tolerance for a ratio of lengths to count as an integer (grid and pattern sizes)."""
SLIVER = 1e-13
"""Pieces of at most this fraction of their face's area are dropped as rounding slivers."""
MAX_CORNERS = 7
"""A triangle clipped by two bands' four half-planes has at most 7 corners."""


# -- generating patterns (pure) ----------------------------------------------------------
def count_generating_subpatches(N: int, M: int, N_f: int, M_f: int) -> int:
    """N_gs of seed 3.1.3 for an N x M grid and N_f x M_f field patterns (``N_f <= M_f``).

    ``sum_{i<=N_f, j<=M_f} (N-i+1)(M-j+1) + sum_{i<=N_f, N_f<j<=M_f} (N-j+1)(M-i+1)``, where a
    term with a non-positive factor contributes 0 (the pattern does not fit).
    """
    def fits(n, size):
        return max(0, n - size + 1)

    direct = sum(fits(N, i) * fits(M, j) for i in range(1, N_f + 1) for j in range(1, M_f + 1))
    turned = sum(fits(N, j) * fits(M, i) for i in range(1, N_f + 1) for j in range(N_f + 1, M_f + 1))
    return direct + turned


def pattern_shapes(N_f: int, M_f: int) -> list[tuple[int, int]]:
    """(rows, columns) of every generating pattern placement, in the order of the N_gs formula:
    Pat(i, j) for ``i <= N_f, j <= M_f``, then Pat(i, j) with ``j > N_f`` transposed."""
    direct = [(i, j) for i in range(1, N_f + 1) for j in range(1, M_f + 1)]
    return direct + [(j, i) for i in range(1, N_f + 1) for j in range(N_f + 1, M_f + 1)]


def generating_subpatches(N: int, M: int, N_f: int, M_f: int) -> np.ndarray:
    """Every generating subpatch of an N x M grid, as (S, 4) int64 rows
    ``(first row, first column, rows, columns)``: patterns in :func:`pattern_shapes` order, each
    at every location (row-major). ``S == count_generating_subpatches(N, M, N_f, M_f)``."""
    blocks = [np.zeros((0, 4), dtype=np.int64)]
    for h, w in pattern_shapes(N_f, M_f):
        if h > N or w > M:
            continue
        r0, c0 = np.meshgrid(np.arange(N - h + 1), np.arange(M - w + 1), indexing="ij")
        blocks.append(np.stack([r0.ravel(), c0.ravel(), np.full(r0.size, h), np.full(r0.size, w)],
                               axis=1).astype(np.int64))
    return np.concatenate(blocks)


def tight_blocks(occupied: np.ndarray, subs: np.ndarray) -> np.ndarray:
    """The smallest block holding the non-empty cells of each subpatch.

    occupied : (N, M) bool, non-empty cells
    subs : (S, 4) int, ``(row, column, rows, columns)``

    Returns (S, 4) int64 ``(first row, last row, first column, last column)``, all -1 for a
    subpatch whose cells are all empty. Two subpatches hold the same non-empty cells exactly
    when their tight blocks are equal (those cells all lie in the tight block, which lies in
    the subpatch).
    """
    N, M = occupied.shape
    along_rows = np.zeros((N, M + 1), dtype=np.int64)
    along_rows[:, 1:] = np.cumsum(occupied, axis=1)
    along_cols = np.zeros((M, N + 1), dtype=np.int64)
    along_cols[:, 1:] = np.cumsum(occupied.T, axis=1)
    out = np.full((len(subs), 4), -1, dtype=np.int64)
    shapes, group = np.unique(subs[:, 2:], axis=0, return_inverse=True)
    for g, (h, w) in enumerate(shapes):
        sel = np.flatnonzero(group.ravel() == g)
        r0, c0 = subs[sel, 0], subs[sel, 1]
        rows = r0[:, None] + np.arange(h)
        cols = c0[:, None] + np.arange(w)
        row_has = (along_rows[rows, (c0 + w)[:, None]] - along_rows[rows, c0[:, None]]) > 0
        col_has = (along_cols[cols, (r0 + h)[:, None]] - along_cols[cols, r0[:, None]]) > 0
        some = row_has.any(axis=1)
        first_r, last_r = row_has.argmax(axis=1), h - 1 - row_has[:, ::-1].argmax(axis=1)
        first_c, last_c = col_has.argmax(axis=1), w - 1 - col_has[:, ::-1].argmax(axis=1)
        block = np.stack([r0 + first_r, r0 + last_r, c0 + first_c, c0 + last_c], axis=1)
        out[sel[some]] = block[some]
    return out


def field_cells(W_f: float, L_f: float, D_in: float) -> tuple[int, int]:
    """(N_f, M_f): whole cells of side ``D_in`` across and along a ``W_f x L_f`` field."""
    return (int(math.floor(W_f / D_in * (1 + SNAP))), int(math.floor(L_f / D_in * (1 + SNAP))))


# -- the grid and exact clipping -----------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """Square cells over one patch's minimum-area rectangle (seed 3.1.3, Fig. 3.1).

    origin : (3,) float64
        Corner of the rectangle where row 0 and column 0 meet (in the plane through the part
        origin perpendicular to ``normal``; offsets along ``normal`` do not matter).
    across, along : (3,) float64
        Unit directions of the rows (width, ``W_b``) and the columns (length, ``L_b``).
    normal : (3,) float64
        The patch's unit average normal.
    width, length : float
        W_b <= L_b, metres.
    rows, columns : int
        N and M.
    size : float
        D_in, metres.
    """

    origin: np.ndarray
    across: np.ndarray
    along: np.ndarray
    normal: np.ndarray
    width: float
    length: float
    rows: int
    columns: int
    size: float

    def coords(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) float64 (across, along) plane coordinates of (..., 3) points."""
        rel = points - self.origin
        return np.stack([rel @ self.across, rel @ self.along], axis=-1)


def patch_grid(mesh: Mesh, patch: Patch, D_in: float) -> Grid:
    """The cell grid of ``patch``: its vertices projected along its average normal."""
    n = patch.normal
    e1, e2 = tangent_basis(n)
    pts = mesh.vertices[np.unique(mesh.faces[patch.faces])]
    center, axis, length, width = min_area_rectangle(np.stack([pts @ e1, pts @ e2], axis=1))
    along = axis[0] * e1 + axis[1] * e2
    across = -axis[1] * e1 + axis[0] * e2
    c3 = center[0] * e1 + center[1] * e2
    origin = c3 - (width / 2) * across - (length / 2) * along
    rows = max(1, math.ceil(width / D_in * (1 - SNAP)))
    columns = max(1, math.ceil(length / D_in * (1 - SNAP)))
    return Grid(origin, across, along, n, float(width), float(length), rows, columns, D_in)


def _clip(xy: np.ndarray, bary: np.ndarray, count: np.ndarray, axis: int, bound: float,
          keep_below: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sutherland-Hodgman against one half-plane, for many convex polygons at once.

    xy : (P, V, 2) plane coordinates; bary : (P, V, 3) barycentric coordinates in the parent
    triangle; count : (P,) corners in use. Keeps ``xy[..., axis] <= bound`` (``keep_below``) or
    ``>= bound``. Returns the same with V + 1 slots; new corners lie exactly on the line.
    """
    P, V = count.size, xy.shape[1]
    s = xy[:, :, axis] - bound if keep_below else bound - xy[:, :, axis]
    inside = s <= 0
    k = np.arange(V)
    valid = k[None, :] < count[:, None]
    nxt = (k[None, :] + 1) % count[:, None]
    s_next = np.take_along_axis(s, nxt, axis=1)
    emit_v = valid & inside
    emit_x = valid & (inside != np.take_along_axis(inside, nxt, axis=1))
    n_out = emit_v.astype(np.int64) + emit_x
    slot = np.cumsum(n_out, axis=1) - n_out
    out_xy = np.zeros((P, V + 1, 2))
    out_bary = np.zeros((P, V + 1, 3))
    p, q = np.nonzero(emit_v)
    out_xy[p, slot[p, q]] = xy[p, q]
    out_bary[p, slot[p, q]] = bary[p, q]
    p, q = np.nonzero(emit_x)
    t = (s[p, q] / (s[p, q] - s_next[p, q]))[:, None]
    r = nxt[p, q]
    cross_xy = xy[p, q] + t * (xy[p, r] - xy[p, q])
    cross_xy[:, axis] = bound
    at = slot[p, q] + emit_v[p, q]
    out_xy[p, at] = cross_xy
    out_bary[p, at] = bary[p, q] + t * (bary[p, r] - bary[p, q])
    return out_xy, out_bary, n_out.sum(axis=1)


def _bands(xy, bary, count, owner, axis: int, n_bands: int, size: float, progress_tick):
    """Clip polygons into bands ``k * size <= xy[axis] <= (k + 1) * size``, k < n_bands, the
    first and last unbounded. Returns (xy, bary, count, owner, band) of the pieces."""
    used = np.arange(xy.shape[1])[None, :] < count[:, None]
    lo_all = np.where(used, xy[:, :, axis], np.inf).min(axis=1)
    hi_all = np.where(used, xy[:, :, axis], -np.inf).max(axis=1)
    parts = []
    for band in range(n_bands):
        progress_tick()
        lo = band * size if band > 0 else -np.inf
        hi = (band + 1) * size if band < n_bands - 1 else np.inf
        sel = np.flatnonzero((lo_all < hi) & (hi_all > lo))
        if len(sel) == 0:
            continue
        pxy, pb, pc = xy[sel], bary[sel], count[sel]
        if band > 0:
            pxy, pb, pc = _clip(pxy, pb, pc, axis, lo, keep_below=False)
        if band < n_bands - 1:
            pxy, pb, pc = _clip(pxy, pb, pc, axis, hi, keep_below=True)
        keep = pc >= 3
        parts.append((pxy[keep], pb[keep], pc[keep], owner[sel][keep],
                      np.full(int(keep.sum()), band, dtype=np.int64)))
    width = max(p[0].shape[1] for p in parts)

    def pad(a):
        return np.pad(a, [(0, 0), (0, width - a.shape[1]), (0, 0)])

    return (np.concatenate([pad(p[0]) for p in parts]), np.concatenate([pad(p[1]) for p in parts]),
            *(np.concatenate([p[i] for p in parts]) for i in (2, 3, 4)))


@dataclass(frozen=True)
class Pieces:
    """A patch's faces clipped to its grid, sorted by cell.

    face : (P,) int64
        Parent mesh face of each piece.
    cell : (P,) int64
        Cell index ``row * M + column`` within the patch.
    corners : (P, 7, 3) float64
        3-D corners, the first ``count`` in use, in order around the polygon.
    count : (P,) int64
    area : (P,) float64
        Area in square metres.
    """

    face: np.ndarray
    cell: np.ndarray
    corners: np.ndarray
    count: np.ndarray
    area: np.ndarray


def clip_to_grid(mesh: Mesh, faces: np.ndarray, grid: Grid, progress_tick=lambda: None) -> Pieces:
    """Clip ``faces`` exactly to the cells of ``grid`` (see the module docstring, step 2)."""
    tri = mesh.triangles[faces]
    xy = grid.coords(tri)
    bary = np.broadcast_to(np.eye(3), (len(faces), 3, 3)).copy()
    count = np.full(len(faces), 3, dtype=np.int64)
    local = np.arange(len(faces), dtype=np.int64)
    xy, bary, count, local, row = _bands(xy, bary, count, local, 0, grid.rows, grid.size,
                                         progress_tick)
    xy, bary, count, piece, col = _bands(xy, bary, count, np.arange(len(local)), 1, grid.columns,
                                         grid.size, progress_tick)
    local, row = local[piece], row[piece]
    # shoelace on (b1, b2): the parent triangle has area 1/2 there
    b1, b2 = bary[:, :, 1], bary[:, :, 2]
    used = np.arange(bary.shape[1])[None, :] < count[:, None]
    nxt = (np.arange(bary.shape[1])[None, :] + 1) % count[:, None]
    cross = b1 * np.take_along_axis(b2, nxt, 1) - np.take_along_axis(b1, nxt, 1) * b2
    fraction = np.abs(np.where(used, cross, 0.0).sum(axis=1))
    keep = fraction > SLIVER
    corners = np.einsum("pvk,pkd->pvd", bary[keep], tri[local[keep]])
    corners = np.pad(corners, [(0, 0), (0, MAX_CORNERS - corners.shape[1]), (0, 0)])
    cell = row[keep] * grid.columns + col[keep]
    order = np.argsort(cell, kind="stable")
    return Pieces(face=faces[local[keep]][order], cell=cell[order], corners=corners[order],
                  count=count[keep][order],
                  area=(fraction[keep] * mesh.face_areas[faces[local[keep]]])[order])


# -- planning ------------------------------------------------------------------------------
class _PatchCells:
    """One patch's pieces arranged for gathering whole blocks of cells.

    Points (piece corners), samples and pieces are sorted by cell, so the cells ``c_lo..c_hi``
    of one row are one contiguous slice of each.
    """

    def __init__(self, mesh: Mesh, patch: Patch, grid: Grid, pieces: Pieces, occlusion: bool):
        self.patch, self.grid, self.pieces = patch, grid, pieces
        n_cells = grid.rows * grid.columns
        edges = np.arange(n_cells + 1)
        used = np.arange(MAX_CORNERS)[None, :] < pieces.count[:, None]
        self.points = pieces.corners[used]
        self.normals = np.repeat(mesh.face_normals[pieces.face], pieces.count, axis=0)
        self.point_start = np.searchsorted(np.repeat(pieces.cell, pieces.count), edges)
        self.piece_start = np.searchsorted(pieces.cell, edges)
        weighted = mesh.face_normals[pieces.face] * pieces.area[:, None]
        self.normal_sum = np.zeros((n_cells, 3))
        np.add.at(self.normal_sum, pieces.cell, weighted)
        self.occupied = np.zeros(n_cells, dtype=bool)
        self.occupied[pieces.cell] = True
        if occlusion:
            self.samples, of_piece = polygon_samples(pieces.corners, pieces.count)
            self.sample_face = pieces.face[of_piece]
            self.sample_start = np.searchsorted(pieces.cell[of_piece], edges)

    def _gather(self, start: np.ndarray, block) -> np.ndarray:
        r0, r1, c0, c1 = block
        M = self.grid.columns
        rows = np.arange(r0, r1 + 1) * M
        lo, hi = start[rows + c0], start[rows + c1 + 1]
        return np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)])

    def cells(self, block) -> np.ndarray:
        """Local indices of the non-empty cells of ``block`` (first/last row, first/last column)."""
        r0, r1, c0, c1 = block
        idx = (np.arange(r0, r1 + 1)[:, None] * self.grid.columns + np.arange(c0, c1 + 1)).ravel()
        return idx[self.occupied[idx]]

    def corners(self, block) -> tuple[np.ndarray, np.ndarray]:
        """(k, 3) corners of every piece in ``block`` and (k, 3) their face normals."""
        idx = self._gather(self.point_start, block)
        return self.points[idx], self.normals[idx]

    def plan_inputs(self, block) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What :func:`~workbench.viewpoint.plan_view` takes for the bounding-box viewpoint of
        ``block``'s pieces along minus their mean normal: corners, their normals, front."""
        r0, r1, c0, c1 = block
        s = self.normal_sum.reshape(self.grid.rows, self.grid.columns, 3)[r0:r1 + 1, c0:c1 + 1]
        s = s.sum(axis=(0, 1))
        return (*self.corners(block), -s / np.linalg.norm(s))

    def faces(self, block) -> np.ndarray:
        return np.unique(self.pieces.face[self._gather(self.piece_start, block)])

    def sample_rows(self, block) -> np.ndarray:
        return self._gather(self.sample_start, block)


def _grids(mesh, patches, D_in, params):
    """Every patch's grid, after the max_cells check."""
    grids = [patch_grid(mesh, p, D_in) for p in patches.patches]
    sizes = np.array([g.rows * g.columns for g in grids], dtype=np.int64)
    total = int(sizes.sum())
    if total > params["max_cells"]:
        big = int(np.argmax(sizes))
        raise ParameterError(
            f"D_in = {D_in:g} m gives {total} grid cells over {len(grids)} patches (largest: "
            f"patch {big}, {grids[big].rows} x {grids[big].columns}), more than max_cells = "
            f"{params['max_cells']}; raise D_in or max_cells", path="view.D_in")
    return grids


def _field(sensor: Sensor, params) -> tuple[float, float, int, int]:
    long, short = sensor.fov_at(sensor.D2) if params["fov"] == "at_D2" else sensor.max_fov()
    D_in = params["D_in"]
    N_f, M_f = field_cells(short, long, D_in)
    if N_f == 0:
        raise ParameterError(
            f"D_in = {D_in:g} m exceeds the field of view {short:.3g} x {long:.3g} m "
            f"(fov = {params['fov']}): not one cell fits in an image; use D_in <= {short:.3g} m"
            + (" or fov = max" if params["fov"] == "at_D2" else ""), path="view.D_in")
    return short, long, N_f, M_f


class _Occlusion:
    """Ray tests of feasible candidates: straight views batched to about RAY_CHUNK rays per
    call, then tilted lines of sight for the candidates that are blocked."""

    def __init__(self, rays: RayTest, sensor: Sensor):
        self.rays, self.sensor = rays, sensor
        self.pending: list = []
        self.size = 0
        self.blocked: list = []
        self.reaims = self.reaim_tries = 0
        self.cost: dict = {}  # key -> [rays cast, tilts tried, re-aimed] for that candidate

    def add(self, key, lay: "_PatchCells", view: View) -> None:
        self.pending.append((key, lay, view, lay.sample_rows(key[1])))
        self.size += len(self.pending[-1][3])
        self.cost[key] = [len(self.pending[-1][3]), 0, 0]
        if self.size >= RAY_CHUNK:
            self.flush()

    def flush(self) -> None:
        """Ray-test the pending straight views; keep the blocked ones with what they miss."""
        if not self.pending:
            return
        lengths = [len(p[3]) for p in self.pending]
        origins = np.repeat(np.array([p[2].position for p in self.pending]), lengths, axis=0)
        points = np.concatenate([p[1].samples[p[3]] for p in self.pending])
        faces = np.concatenate([p[1].sample_face[p[3]] for p in self.pending])
        seen = np.split(self.rays.visible(origins, points, faces), np.cumsum(lengths)[:-1])
        self.blocked += [(p, mask) for p, mask in zip(self.pending, seen) if not mask.all()]
        self.pending, self.size = [], 0

    def reaim(self, planned: dict, progress) -> None:
        """Replace each blocked view by the first tilted one that sees all of its cells, or by
        the reason it stays blocked."""
        self.flush()
        for i, ((key, lay, view, rows), seen) in enumerate(self.blocked):
            if i % 16 == 0:
                progress(i, len(self.blocked), f"re-aiming {len(self.blocked)} blocked candidates")
            samples, faces = lay.samples[rows], lay.sample_face[rows]
            points, normals = lay.corners(key[1])
            fronts = tilted_fronts(view.box, samples[~seen].mean(axis=0), normals, self.sensor)
            planned[key] = (f"occluded: {int((~seen).sum())} of {len(seen)} sample points of the "
                            f"cells are hidden from the viewpoint at standoff {view.standoff:.3g} m "
                            f"and from all {len(fronts)} tilted lines of sight tried")
            cost = self.cost[key]
            for front in fronts:
                self.reaim_tries += 1
                cost[1] += 1
                tilted = plan_view(points, normals, front, self.sensor)
                if isinstance(tilted, View):
                    cost[0] += len(samples)
                    if self.rays.visible(tilted.position, samples, faces).all():
                        planned[key] = tilted
                        self.reaims += 1
                        cost[2] = 1
                        break


MEMO_PATCHES = 512
"""Patches whose clipped cells, bounding-box views and occlusion outcomes are kept between runs.
A patch that a new theta_th leaves unchanged (same faces of the same mesh, same D_in, field and
sensor) reuses them, so a re-plan only computes what changed. An occlusion outcome is a function
of the whole mesh and the candidate, both in the key; it is kept with the rays and tilts it cost,
so the stats of a re-plan equal those of a fresh run."""
_MEMO: OrderedDict = OrderedDict()
_MEMO_LOCK = threading.Lock()


def run(inputs, params, progress) -> Viewpoints:
    start = time.perf_counter()
    mesh, patches, sensor = view_inputs(inputs, progress)
    D_in = params["D_in"]
    W_f, L_f, N_f, M_f = _field(sensor, params)
    grids = _grids(mesh, patches, D_in, params)
    n_gs = [count_generating_subpatches(g.rows, g.columns, N_f, M_f) for g in grids]
    if sum(n_gs) > params["max_candidates"]:
        big = int(np.argmax(n_gs))
        raise ParameterError(
            f"D_in = {D_in:g} m gives N_gs = {sum(n_gs)} generating subpatches (N_f x M_f = "
            f"{N_f} x {M_f}; largest: patch {big}, {n_gs[big]} on {grids[big].rows} x "
            f"{grids[big].columns} cells), more than max_candidates = {params['max_candidates']}; "
            "raise D_in or max_candidates", path="view.D_in")

    n = len(patches.patches)
    work = sum(g.rows + g.columns + 2 for g in grids) + sum(n_gs)
    done, last = 0, ""

    def tick(message=""):
        nonlocal done, last
        done += 1
        last = message or last
        if done % 64 == 0 or message:
            progress(done, work, last)

    # cells of every patch
    layouts, plans_of = [], []
    mesh_key = hashlib.sha1(mesh.vertices.tobytes() + mesh.faces.tobytes()).hexdigest()
    for patch, grid in zip(patches.patches, grids):
        faces = np.asarray(patch.faces, dtype=np.int64)
        key = (mesh_key, faces.tobytes(), D_in, N_f, M_f, sensor)
        with _MEMO_LOCK:
            memo = _MEMO.get(key)
            if memo is not None:
                _MEMO.move_to_end(key)
        if memo is None:
            tick(f"patch {patch.id + 1}/{n}: clipping {len(patch.faces)} faces to "
                 f"{grid.rows} x {grid.columns} cells")
            memo = (clip_to_grid(mesh, faces, grid, tick), {}, {})
            with _MEMO_LOCK:
                _MEMO[key] = memo
                while len(_MEMO) > MEMO_PATCHES:
                    _MEMO.popitem(last=False)
        layouts.append(_PatchCells(mesh, patch, grid, memo[0], params["occlusion"]))
        plans_of.append(memo[1:])
    offsets = np.cumsum([0] + [int(lay.occupied.sum()) for lay in layouts])
    global_of = [np.cumsum(lay.occupied) - 1 + off for lay, off in zip(layouts, offsets)]

    rays = RayTest(mesh) if params["occlusion"] else None
    occl = _Occlusion(rays, sensor) if rays else None
    planned: dict = {}   # (patch, block) -> View, or the failure reason
    failures = dict(fov=0, focus=0, resolution=0)
    reused = np.zeros(3, np.int64)  # rays, tilts tried, re-aimed: of occlusion outcomes reused
    per_patch, order = [], []
    subpatches = []  # per patch: generating subpatches, the non-empty ones, distinct blocks
    for lay, (plans, _) in zip(layouts, plans_of):
        subs = generating_subpatches(lay.grid.rows, lay.grid.columns, N_f, M_f)
        blocks = tight_blocks(lay.occupied.reshape(lay.grid.rows, lay.grid.columns), subs)
        nonempty = np.flatnonzero(blocks[:, 0] >= 0)
        _, first = np.unique(blocks[nonempty], axis=0, return_index=True)
        subpatches.append((subs, nonempty, [tuple(b) for b in blocks[nonempty[np.sort(first)]].tolist()]))
    new = [(plans, lay, block) for lay, (plans, _), (_, _, distinct) in zip(layouts, plans_of, subpatches)
           for block in distinct if block not in plans]
    if new:
        tick(f"planning {len(new)} bounding-box viewpoints")
        for (plans, _, block), view in zip(new, plan_views([lay.plan_inputs(b) for _, lay, b in new], sensor)):
            plans[block] = view
    for lay, count, (plans, seen), (subs, nonempty, distinct) in zip(layouts, n_gs, plans_of, subpatches):
        pid = lay.patch.id
        tick(f"patch {pid + 1}/{n}: planning {len(distinct)} distinct of {count} "
             "generating subpatches")
        for block in distinct:
            tick()
            key = (pid, block)
            order.append(key)
            view = plans[block]
            if isinstance(view, Failure):
                failures[view.constraint] += 1
                planned[key] = view.reason
                continue
            planned[key] = view
            if occl and block in seen:
                planned[key], cost = seen[block]
                reused += cost
            elif occl:
                occl.add(key, lay, view)
        per_patch.append(dict(patch=pid, rows=lay.grid.rows, columns=lay.grid.columns,
                              width=lay.grid.width, length=lay.grid.length,
                              cells=int(lay.occupied.sum()), pieces=len(lay.pieces.face),
                              generating_subpatches=count, empty_subpatches=len(subs) - len(nonempty),
                              distinct_subpatches=len(distinct)))
    if occl:
        occl.reaim(planned, progress)
        for key, cost in occl.cost.items():
            plans_of[key[0]][1][key[1]] = (planned[key], cost)
    failures["occluded"] = sum(1 for v in planned.values() if isinstance(v, str)
                               and v.startswith("occluded"))

    views, cells_of, faces_of = [], [], []
    covered = np.zeros(int(offsets[-1]), dtype=bool)
    for key in order:
        view = planned[key]
        if isinstance(view, str):
            continue
        pid, block = key
        lay = layouts[pid]
        cells = global_of[pid][lay.cells(block)].astype(np.int64)
        covered[cells] = True
        views.append((pid, view))
        cells_of.append(cells)
        faces_of.append(lay.faces(block))
    for entry in per_patch:
        entry["candidates"] = sum(1 for pid, _ in views if pid == entry["patch"])

    cell_patch = np.concatenate([np.full(int(lay.occupied.sum()), lay.patch.id, dtype=np.int64)
                                 for lay in layouts]) if layouts else np.zeros(0, np.int64)
    cell_index = np.concatenate([np.flatnonzero(lay.occupied) for lay in layouts]).astype(np.int64)
    cell_area = np.concatenate([np.bincount(lay.pieces.cell, lay.pieces.area,
                                            lay.grid.rows * lay.grid.columns)[lay.occupied]
                                for lay in layouts])
    uncovered_cells, face_reason = [], {}
    for g in np.flatnonzero(~covered).tolist():
        pid, index = int(cell_patch[g]), int(cell_index[g])
        lay = layouts[pid]
        row, col = divmod(index, lay.grid.columns)
        reason = planned[(pid, (row, row, col, col))]
        uncovered_cells.append(dict(cell=g, patch=pid, index=index, row=row, column=col,
                                    reason=reason))
        start, stop = lay.piece_start[index], lay.piece_start[index + 1]
        for f in np.unique(lay.pieces.face[start:stop]).tolist():
            face_reason.setdefault(f, f"cell {g} (patch {pid}, row {row}, column {col}): {reason}")
    uncovered = np.array(sorted(face_reason), dtype=np.int64)

    k = len(views)
    progress(work, work, f"{k} candidate viewpoints on {int(offsets[-1])} cells")
    seconds = time.perf_counter() - start
    stats = dict(D_in=D_in, fov=params["fov"], field=[W_f, L_f], N_f=N_f, M_f=M_f,
                 cells=int(offsets[-1]), grid_cells=sum(g.rows * g.columns for g in grids),
                 pieces=sum(len(lay.pieces.face) for lay in layouts),
                 generating_subpatches=sum(n_gs),
                 empty_subpatches=sum(e["empty_subpatches"] for e in per_patch),
                 distinct_subpatches=len(order), infeasible=failures, candidates=k,
                 patches=per_patch, uncovered_cells=uncovered_cells, cell_index=cell_index,
                 cell_area=cell_area, rays=int(rays.rays + reused[0]) if rays else 0,
                 ray_engine=rays.engine if rays else "",
                 reaims=int(occl.reaims + reused[2]) if occl else 0,
                 reaim_tries=int(occl.reaim_tries + reused[1]) if occl else 0, seconds=seconds)
    return viewpoints_of([(pid, view, faces) for (pid, view), faces in zip(views, faces_of)],
                         sensor, "view_cells", uncovered,
                         tuple(face_reason[f] for f in uncovered.tolist()), stats,
                         cells=tuple(cells_of), cell_patch=cell_patch)


@hookimpl
def workbench_register_stages(register):
    register(Stage(kind="view", name="view_cells", run=run, requires=("mesh", "patches", "sensor"),
                   params=PARAMS,
                   help="Square cells of side D_in on every flat patch and one bounding-box "
                        "viewpoint per generating subpatch: the candidates of a set cover "
                        "(seed 3.1.3)."))
