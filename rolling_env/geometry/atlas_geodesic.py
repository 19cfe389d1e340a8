"""Geodesic distance and the log map over a whole atlas, between any two contacts.

Built on a closed mesh of the atlas (:func:`~rolling_env.geometry.atlas_mesh.atlas_mesh`;
:func:`pair_mesh` picks its spacing from a vertex budget). No chart appears in the
distances, so they do not change at a chart switch:

1. **Stencil graph.** Each vertex is joined to its mesh neighbours and to every vertex within
   ``rings`` edge hops (the ``rings``-ring) where the arc formula holds for the chord (as a
   shortcut below), each edge weighted by the normal-section arc ``2 asin(k c / 2) / k`` of its
   chord ``c`` (``k = |(n_j - n_i) . (x_j - x_i)| / c^2`` from the exact vertex normals; the
   formula of :mod:`rolling_env.geometry.geodesic`, exact on circles).
2. **All pairs, with shortcuts** (:func:`all_pairs_kernel`). Dijkstra from every vertex, where a
   vertex ``v`` reached from ``u`` may instead hang directly off ``u``'s own predecessor ``a``
   with the normal-section arc of the chord ``a v`` (any-angle search, "Theta*"): a graph path
   can only turn between stencil directions (up to +0.6 % for 5 rings), the shortcut follows
   the geodesic's own direction. A shortcut is taken only where the arc formula holds
   (:func:`_shortcut_arc`): a chord of at most :data:`SHORTCUT_EDGES` mean edges and
   :data:`SHORTCUT_REACH` radii of curvature at either end (so it cannot span a torus's hole),
   nearly flat (arc / chord - 1 <= :data:`SHORTCUT_BEND`), both ends bending alike
   (:data:`SHORTCUT_ASYMMETRY`: the curvature does not change much along it, unlike across a
   cylinder's seam with its cap), and no detour away from the path through ``u`` (shorter by at
   most :data:`SHORTCUT_DETOUR`). The table ``distances`` (V, V) float32 is made exactly
   symmetric (the shorter of both ways).
3. **Lookup** of a contact given in any chart ``(chart, a, b)`` with its 3-D point: the
   containing mesh face is found through a grid over that chart's coordinates (each face listed
   in the cells its chart coordinates cover; periodic coordinates wrapped) and the face under
   the 3-D point wins, with the barycentric weights of the point's projection on the face's
   plane (so two charts that locate the same point give the same face and weights).
4. **Distance** between contacts ``p`` (weights ``w_i`` at corners ``x_i``) and ``q`` (``w'_l``,
   ``y_l``): ``d^2 = sum_il w_i w'_l D_il^2 - sum_i w_i |x_i - p'|^2 - sum_l w'_l |y_l - q'|^2``
   (``p'``, ``q'`` the projections on the faces). For a distance field ``|x - s|`` of a point
   or virtual source ``s`` this is exact (``sum_i w_i |x_i - s|^2 = |p' - s|^2 + sum_i w_i
   |x_i - p'|^2``), so interpolating both ends costs ``O(h^2 K)`` (``K`` the Gauss curvature)
   instead of the ``h^2 / (8 d)`` of a barycentric distance. The terms are summed in an order
   that swapping ``p`` and ``q`` only permutes within commuting pairs, so ``d(p, q) = d(q, p)``
   exactly. Within :attr:`AtlasGeodesics.near_radius` the distance is the normal-section arc
   of the chord ``p q`` (exact on a sphere, ``O(c^4)`` else; zero at ``p = q``), blended
   smoothly into the table over one more ``near_radius``.
5. **Log map** of ``q`` at ``p``: the tangent vector at ``p`` along the shortest geodesic to
   ``q``, length the distance, in the contact frame ``(x_g, y_g)``. Far from ``q`` its
   direction is minus the gradient of the table's distance (a least-squares quadratic over each
   vertex's 2-ring, stored per pair ``(l, i)`` as an int16 angle in vertex ``i``'s tangent
   basis; the unit directions of the corner pairs interpolated with weights ``w_i w'_l`` and
   projected on the contact's tangent plane); near ``q`` the chord's tangent projection ``t``,
   corrected to third order by the shape operator ``K`` (``exp_p(w) - p`` has tangent part
   ``w - (w.K w) K w / 6``, so ``w = t + (t.K t) K t / 6``), blended as the distance.

A goal site (a mesh vertex) is the special case of a contact with weights ``(1, 0, 0)``.
Everything a lookup needs is plain arrays, handed to the kernels as one named tuple
(:class:`GeodesicTables`, :meth:`AtlasGeodesics.tables`); the lookups are numba kernels
(:func:`atlas_distance_kernel`, :func:`atlas_log_kernel`) that other compiled code can call,
and :func:`atlas_distance` / :func:`atlas_log_map` are the validated numpy entry points that
call them. Memory is ``6 V^2`` bytes (3000 vertices: 54 MB), so the mesh is coarser than a
rendering mesh, and the build is ``O(V^2 log V)`` (all sources; numba threads).

Accuracy (benchmarks/results/atlas_geodesic.md) scales with the mesh edge ``h`` against the
radii of curvature. The limit is the cut locus, where two geodesics of equal length meet and
the distance has a kink: an interpolation from vertex values cuts across it, up to about
``h / 2`` short within about ``h`` of it (on a sphere, near the antipode). No optional
dependency and nothing of Gymnasium is imported.

Units: metres; chart coordinates in the chart kind's unit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from rolling_env.atlas.atlas import Atlas
from rolling_env.atlas.chart import HasWrap
from rolling_env.atlas.tube import TubeChart
from rolling_env.errors import GeodesicDomainError, MeshError
from rolling_env.geometry.atlas_mesh import AtlasMesh, atlas_mesh, match_tolerance
from rolling_env.geometry.geodesic import normal_section_arc

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_RINGS = 5
"""Stencil of the graph: the 5-ring (about 90 neighbours)."""
GRADIENT_RINGS = 2
"""Stencil of the gradient fit (about 18 neighbours): small against the distance (a cone,
whose quadratic fit over a wide stencil errs by several degrees on these coarse meshes)."""
NEAR_FACTOR = 4.0
"""``near_radius`` in mean edge lengths: inside it the local chord formulas hold (near the
goal the distance is a cone that the table's interpolation and gradient fit cannot follow)."""
DOMAIN_SLACK = 1.0
"""A face is located in a chart when all its corners lie in the chart with a margin above
``-DOMAIN_SLACK enter_margin`` (a contact leaves a chart at ``leave_margin`` >= 0)."""
SHORTCUT_EDGES = 12.0
"""Longest shortcut chord in mean edge lengths (longer ones bend too far off the arc)."""
SHORTCUT_REACH = 1.0
"""Longest shortcut chord in radii of the largest curvature at either end."""
SHORTCUT_BEND = 0.04
"""Largest ``arc / chord - 1`` of a shortcut (``k c`` up to about 1, where the normal-section
arc is within ~0.1 % of the geodesic on the test ellipsoid; benchmarks/results)."""
SHORTCUT_ASYMMETRY = 0.07
"""Largest ``|s_i - s_j| / (s_i + s_j)`` of a shortcut's two end angles (below)."""
SHORTCUT_DETOUR = 0.2
"""A shortcut may be at most this fraction shorter than the path through ``u`` it replaces."""
MAX_VERTICES = 8000
"""Largest mesh of the all-pairs table (6 V^2 bytes: 384 MB at 8000)."""
DEFAULT_VERTICES = 3000
"""Vertex budget of :func:`pair_mesh` (54 MB of tables)."""


def _jit(function: Any) -> Any:
    return numba.njit(cache=True, nogil=True, error_model="numpy")(function)


# ---------------------------------------------------------------------- the record
class GeodesicTables(NamedTuple):
    """What a lookup kernel needs (one argument of the kernels; see :class:`AtlasGeodesics`)."""

    distances: NDArray[np.float32]
    direction: NDArray[np.int16]
    vertices: FloatArray
    faces: IntArray
    basis: FloatArray
    grid: FloatArray
    cell_ptr: IntArray
    cell_entry: IntArray
    entry_face: IntArray
    near: float


@dataclass(frozen=True)
class AtlasGeodesics:
    """All-pairs distances over an atlas mesh, and how to look them up (plain arrays; a
    cache can store every field with ``numpy.savez``).

    :ivar distances: (V, V) float32 symmetric distance (metres) between vertices.
    :ivar direction: (V, V) int16, ``direction[l, i]``: at vertex ``i`` the direction of minus
        the gradient of the distance to vertex ``l``, as the angle from ``e1`` towards ``e2``
        in units of :data:`ANGLE_UNIT`.
    :ivar vertices: (V, 3); ``faces`` (F, 3) the mesh; ``normals`` (V, 3) exact normals.
    :ivar chart: (V,) the chart owning each vertex; ``a``, ``b`` (V,) its coordinates there.
    :ivar basis: (V, 2, 3) an orthonormal basis ``e1, e2`` of each vertex's tangent plane.
    :ivar grid: (C, 9) per chart: ``a0, b0, da, db, n_a, n_b, period_a, period_b, first cell``.
    :ivar cell_ptr: CSR row pointers of the grid cells (all charts' cells in a row).
    :ivar cell_entry: the entries listed in each cell.
    :ivar entry_face: (N,) the face of each entry.
    :ivar near_radius: metres (:data:`NEAR_FACTOR` mean edge lengths).
    :ivar info: build statistics (seconds, sizes).
    """

    distances: NDArray[np.float32]
    direction: NDArray[np.int16]
    vertices: FloatArray
    faces: IntArray
    normals: FloatArray
    chart: IntArray
    a: FloatArray
    b: FloatArray
    basis: FloatArray
    grid: FloatArray
    cell_ptr: IntArray
    cell_entry: IntArray
    entry_face: IntArray
    near_radius: float
    info: dict[str, float] = field(default_factory=dict)

    def tables(self) -> GeodesicTables:
        """The arrays of a lookup kernel as its one ``tables`` argument."""
        return GeodesicTables(
            self.distances, self.direction, self.vertices, self.faces, self.basis, self.grid,
            self.cell_ptr, self.cell_entry, self.entry_face, float(self.near_radius),
        )  # fmt: skip


# ---------------------------------------------------------------------- build
def stencil(faces: IntArray, n_vertices: int, rings: int) -> sp.csr_matrix:
    """The ``rings``-ring neighbourhoods (V, V) as a boolean CSR matrix, no diagonal."""
    f = faces
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    one = sp.csr_matrix((np.ones(len(rows), bool), (rows, cols)), shape=(n_vertices,) * 2)
    reach = one.copy()
    for _ in range(rings - 1):
        reach = (reach + reach @ one).astype(bool)
    reach.setdiag(False)
    reach.eliminate_zeros()
    reach.sort_indices()
    return reach.tocsr()


def _gradient_weights(
    points: FloatArray, normals: FloatArray, ptr: IntArray, index: IntArray
) -> tuple[FloatArray, FloatArray]:
    """Each vertex's tangent basis (V, 2, 3) and per stencil edge ``(i, j)`` the weights (E, 2)
    with ``grad_i d = sum_j w_ij (d_j - d_i)`` in that basis: the gradient of the least-squares
    quadratic ``d_i + g.x + x^T H x / 2`` of ``d`` over ``i``'s stencil in its tangent plane (a
    plane alone would take the distance's curvature ``~1 / d`` for a gradient on an uneven
    stencil)."""
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(normals, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(normals, e1)
    row = np.repeat(np.arange(len(points)), np.diff(ptr))
    offset = points[index] - points[row]
    x, y = np.sum(offset * e1[row], axis=1), np.sum(offset * e2[row], axis=1)
    scale = np.sqrt(np.bincount(row, x * x + y * y, len(points)) / np.diff(ptr))[row]
    x, y = x / scale, y / scale  # dimensionless, so the normal equations are well scaled
    features = np.stack([x, y, 0.5 * x * x, x * y, 0.5 * y * y], axis=1)  # (E, 5)
    normal = np.zeros((len(points), 5, 5))
    for p in range(5):
        for q in range(p, 5):
            normal[:, p, q] = normal[:, q, p] = np.bincount(
                row, features[:, p] * features[:, q], len(points)
            )
    if np.any(np.diff(ptr) < 6) or np.any(np.linalg.cond(normal) > 1e10):
        raise MeshError("a vertex's stencil is too small or degenerate for the gradient fit")
    inverse = np.linalg.inv(normal)[:, :2, :]  # (V, 2, 5): the gradient rows
    weights = np.einsum("epk,ek->ep", inverse[row], features) / scale[:, None]
    return np.stack([e1, e2], axis=1), np.asarray(weights, np.float64)


ANGLE_UNIT = math.pi / 32767.0
"""Radians per unit of :attr:`AtlasGeodesics.direction` (int16: 0.0055 degrees)."""


def _directions(
    table: NDArray[np.float32], ptr: IntArray, index: IntArray, weights: FloatArray
) -> NDArray[np.int16]:
    """Per target ``l`` (row) and vertex ``i`` the angle of minus the fitted gradient of
    ``table[l]`` in ``i``'s basis (S, V), in blocks of rows (memory ``O(V x block)``)."""
    n = len(ptr) - 1
    row = np.repeat(np.arange(n), np.diff(ptr))
    angle = np.empty(table.shape, np.int16)
    w = [sp.csr_matrix((weights[:, k], index, ptr), shape=(n, n)) for k in range(2)]
    total = [np.bincount(row, weights[:, k], n) for k in range(2)]
    for start in range(0, len(table), 256):
        block = slice(start, min(start + 256, len(table)))
        d = table[block].astype(np.float64).T  # (V, block)
        gx, gy = (np.asarray(w[k] @ d) - total[k][:, None] * d for k in range(2))
        angle[block] = np.round(np.arctan2(-gy, -gx).T / ANGLE_UNIT).astype(np.int16)
    return angle


def choose_sites(result: AtlasMesh, count: int, seed: int = 0) -> IntArray:
    """``count`` vertices spread over the surface by farthest-point sampling (3-D distance),
    from a vertex drawn with ``seed``: the goal sites.

    :raises MeshError: ``count`` not in ``1..V``.
    """
    points = result.mesh.vertices
    if not (isinstance(count, int | np.integer) and 1 <= count <= len(points)):
        raise MeshError(f"count must be an integer in 1..{len(points)}, got {count!r}")
    chosen = np.empty(int(count), np.int64)
    chosen[0] = np.random.default_rng(seed).integers(len(points))
    nearest = np.linalg.norm(points - points[chosen[0]], axis=1)
    for k in range(1, int(count)):
        chosen[k] = int(np.argmax(nearest))
        nearest = np.minimum(nearest, np.linalg.norm(points - points[chosen[k]], axis=1))
    return chosen


def _chart_coordinates(
    atlas: Atlas, k: int, result: AtlasMesh
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Every vertex's coordinates in chart ``k`` and whether it lies in the chart's domain
    (reproduced by the inverse, margin above ``-DOMAIN_SLACK enter_margin``)."""
    chart = atlas.charts[k]
    points = result.mesh.vertices
    a, b = np.full(len(points), np.nan), np.full(len(points), np.nan)
    ok = np.zeros(len(points), bool)
    floor = -DOMAIN_SLACK * atlas.enter_margin
    for start in range(0, len(points), 512):
        block = slice(start, min(start + 512, len(points)))
        own = result.chart[block] == k
        ca, cb = chart.inverse(points[block])
        if isinstance(chart, HasWrap):
            ca, cb = chart.wrap(ca, cb)
        ca = np.where(own, result.a[block], ca)
        cb = np.where(own, result.b[block], cb)
        good = np.isfinite(ca) & np.isfinite(cb)
        sa, sb = np.where(good, ca, 0.0), np.where(good, cb, 0.0)
        x = chart.embedding_derivatives(sa, sb).x
        good &= np.linalg.norm(x - points[block], axis=1) <= match_tolerance(atlas)
        good &= np.asarray(chart.margin(sa, sb), float) > floor
        a[block], b[block], ok[block] = ca, cb, good
    return a, b, ok


def _periods(atlas: Atlas, k: int) -> tuple[float, float]:
    chart = atlas.charts[k]
    if isinstance(chart, TubeChart):
        lo, hi = chart.domain
        return 2.0 * math.pi, (hi - lo) if chart.periodic_v else 0.0
    return 0.0, 0.0


def _unwrap(values: FloatArray, period: float) -> FloatArray:
    """Face corners (F, 3) unwrapped around the first corner."""
    if period <= 0.0:
        return values
    first = values[:, :1]
    return first + np.mod(values - first + 0.5 * period, period) - 0.5 * period


def _locator(atlas: Atlas, result: AtlasMesh) -> tuple[FloatArray, IntArray, IntArray, IntArray]:
    """Per-chart cell grids over the chart coordinates, listing the faces over each cell."""
    faces = result.mesh.faces
    grid = np.zeros((len(atlas.charts), 9))
    cells: list[IntArray] = []
    entries: list[IntArray] = []
    entry_face: list[IntArray] = []
    first_cell = first_entry = 0
    for k in range(len(atlas.charts)):
        a, b, ok = _chart_coordinates(atlas, k, result)
        mine = np.flatnonzero(ok[faces].all(axis=1))
        pa, pb = _periods(atlas, k)
        chart_k = atlas.charts[k]
        if isinstance(chart_k, HasWrap):
            a, b = chart_k.wrap(a, b)
        ca = _unwrap(a[faces[mine]], pa)
        cb = _unwrap(b[faces[mine]], pb)
        lo_a, hi_a = ca.min(axis=1), ca.max(axis=1)
        lo_b, hi_b = cb.min(axis=1), cb.max(axis=1)
        if pa > 0.0:
            a0, span_a = -math.pi, pa
        else:
            a0, span_a = float(lo_a.min()), float(hi_a.max() - lo_a.min())
        if pb > 0.0:
            assert isinstance(chart_k, TubeChart)
            b0, span_b = chart_k.domain[0], pb
        else:
            b0, span_b = float(lo_b.min()), float(hi_b.max() - lo_b.min())
        size_a = 1.5 * float(np.median(hi_a - lo_a))
        size_b = 1.5 * float(np.median(hi_b - lo_b))
        n_a = int(np.clip(math.ceil(span_a / size_a), 1, 4096))
        n_b = int(np.clip(math.ceil(span_b / size_b), 1, 4096))
        da, db = span_a / n_a, span_b / n_b
        grid[k] = (a0, b0, da, db, n_a, n_b, pa, pb, first_cell)
        i0 = np.floor((lo_a - a0) / da).astype(np.int64)
        i1 = np.floor((hi_a - a0) / da).astype(np.int64)
        j0 = np.floor((lo_b - b0) / db).astype(np.int64)
        j1 = np.floor((hi_b - b0) / db).astype(np.int64)
        for di in range(int((i1 - i0).max()) + 1):
            for dj in range(int((j1 - j0).max()) + 1):
                use = (i0 + di <= i1) & (j0 + dj <= j1)
                ia, jb = i0[use] + di, j0[use] + dj
                ia = np.mod(ia, n_a) if pa > 0.0 else np.clip(ia, 0, n_a - 1)
                jb = np.mod(jb, n_b) if pb > 0.0 else np.clip(jb, 0, n_b - 1)
                cells.append(first_cell + ia * n_b + jb)
                entries.append(first_entry + np.flatnonzero(use))
        entry_face.append(mine)
        first_cell += n_a * n_b
        first_entry += len(mine)
    cell = np.concatenate(cells)
    entry = np.concatenate(entries)
    order = np.argsort(cell, kind="stable")
    ptr = np.zeros(first_cell + 1, np.int64)
    np.cumsum(np.bincount(cell, minlength=first_cell), out=ptr[1:])
    return grid, ptr, entry[order], np.concatenate(entry_face)


@_jit
def _shortcut_arc(
    i: int, j: int, points: FloatArray, normals: FloatArray, reach: FloatArray
) -> float:
    """Normal-section arc (metres) between vertices ``i`` and ``j`` if the arc formula holds
    for it (module docstring, step 2), else infinity: the chord within both ends' ``reach``
    (metres; at most a radius of curvature, so it cannot span a feature such as a torus's
    hole), the arc at most ``1 + SHORTCUT_BEND`` chords, and both ends bending alike (the
    sines ``s_i``, ``s_j`` of the chord's angles to the tangent planes within
    ``SHORTCUT_ASYMMETRY`` of their sum, plus 0.01: a curvature that changes along the
    chord, as at a cylinder's seam with its cap, makes the arc of one circle too short)."""
    cx = points[j, 0] - points[i, 0]
    cy = points[j, 1] - points[i, 1]
    cz = points[j, 2] - points[i, 2]
    square = cx * cx + cy * cy + cz * cz
    longest = min(reach[i], reach[j])
    if square > longest * longest or square <= 0.0:
        return np.inf
    chord = math.sqrt(square)
    s_i = -(normals[i, 0] * cx + normals[i, 1] * cy + normals[i, 2] * cz) / chord
    s_j = (normals[j, 0] * cx + normals[j, 1] * cy + normals[j, 2] * cz) / chord
    if abs(s_i - s_j) > SHORTCUT_ASYMMETRY:
        return np.inf
    arc = normal_section_arc(chord, (s_i + s_j) * chord)
    if arc - chord > SHORTCUT_BEND * chord:
        return np.inf
    return arc


@_jit
def edge_weights_kernel(
    ptr: IntArray, index: IntArray, points: FloatArray, normals: FloatArray,
    reach: FloatArray, first_ring: NDArray[np.bool_], out: FloatArray,
) -> None:  # fmt: skip
    """Stencil edge weights (metres) into ``out`` (E,): the normal-section arc of a mesh edge
    (``first_ring``), and of a longer stencil edge where :func:`_shortcut_arc` accepts it
    (else infinity: no edge)."""
    for i in range(len(ptr) - 1):
        for e in range(ptr[i], ptr[i + 1]):
            j = index[e]
            if first_ring[e]:
                cx = points[j, 0] - points[i, 0]
                cy = points[j, 1] - points[i, 1]
                cz = points[j, 2] - points[i, 2]
                dn = (normals[j, 0] - normals[i, 0]) * cx + (normals[j, 1] - normals[i, 1]) * cy
                dn += (normals[j, 2] - normals[i, 2]) * cz
                out[e] = normal_section_arc(math.sqrt(cx * cx + cy * cy + cz * cz), dn)
            else:
                out[e] = _shortcut_arc(i, j, points, normals, reach)


@_jit
def _heap_push(keys: FloatArray, items: IntArray, size: int, key: float, item: int) -> int:
    i = size
    while i > 0:
        parent = (i - 1) // 2
        if keys[parent] <= key:
            break
        keys[i], items[i] = keys[parent], items[parent]
        i = parent
    keys[i], items[i] = key, item
    return size + 1


@_jit
def _heap_pop(keys: FloatArray, items: IntArray, size: int) -> tuple[float, int, int]:
    key, item = keys[0], items[0]
    size -= 1
    if size > 0:
        last_key, last_item = keys[size], items[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            if child + 1 < size and keys[child + 1] < keys[child]:
                child += 1
            if keys[child] >= last_key:
                break
            keys[i], items[i] = keys[child], items[child]
            i = child
        keys[i], items[i] = last_key, last_item
    return key, item, size


@_jit
def shortcut_dijkstra_kernel(
    source: int, ptr: IntArray, index: IntArray, weight: FloatArray, points: FloatArray,
    normals: FloatArray, reach: FloatArray, out: FloatArray, parent: IntArray,
    done: NDArray[np.bool_], keys: FloatArray, items: IntArray,
) -> None:  # fmt: skip
    """Distances (metres) from vertex ``source`` to every vertex into ``out`` (V,): Dijkstra
    over the stencil graph (CSR ``ptr``, ``index``, ``weight``) with the predecessor shortcuts
    of the module docstring, step 2 (chords up to ``reach`` (V,) metres at either end).
    ``parent``, ``done``
    (V,) and ``keys``, ``items`` (E + 1,) are work arrays."""
    out[:] = np.inf
    parent[:] = -1
    done[:] = False
    out[source], parent[source] = 0.0, source
    size = _heap_push(keys, items, 0, 0.0, source)
    while size > 0:
        key, u, size = _heap_pop(keys, items, size)
        if done[u] or key > out[u]:
            continue
        done[u] = True
        a = parent[u]
        for e in range(ptr[u], ptr[u + 1]):
            v = index[e]
            if done[v]:
                continue
            best, via = out[u] + weight[e], u
            if a != u:
                arc = _shortcut_arc(a, v, points, normals, reach)
                if arc * (1.0 + SHORTCUT_DETOUR) >= best - out[a] and out[a] + arc < best:
                    best, via = out[a] + arc, a
            if best < out[v]:
                out[v], parent[v] = best, via
                size = _heap_push(keys, items, size, best, v)


@numba.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def all_pairs_kernel(
    ptr: IntArray, index: IntArray, weight: FloatArray, points: FloatArray,
    normals: FloatArray, reach: FloatArray, table: NDArray[np.float32],
) -> None:  # fmt: skip
    """:func:`shortcut_dijkstra_kernel` from every vertex: row ``s`` of ``table`` (V, V)
    (sources in parallel over numba's threads; each row is independent, so the result does
    not depend on the thread count)."""
    n = len(ptr) - 1
    for s in numba.prange(n):
        out = np.empty(n)
        parent = np.empty(n, np.int64)
        done = np.empty(n, np.bool_)
        keys = np.empty(len(index) + 1)
        items = np.empty(len(index) + 1, np.int64)
        shortcut_dijkstra_kernel(
            s, ptr, index, weight, points, normals, reach, out, parent, done, keys, items
        )
        for v in range(n):
            table[s, v] = out[v]


def pair_mesh(atlas: Atlas, vertices: int = DEFAULT_VERTICES) -> AtlasMesh:
    """The atlas mesh (:func:`~rolling_env.geometry.atlas_mesh.atlas_mesh`) with about
    ``vertices`` vertices (within ~15 %): a trial mesh's count fixes the spacing (vertices ~
    area / spacing^2).

    :raises MeshError: ``vertices`` not an integer in ``100..MAX_VERTICES``.
    """
    if not (isinstance(vertices, int | np.integer) and 100 <= vertices <= MAX_VERTICES):
        raise MeshError(f"vertices must be an integer in 100..{MAX_VERTICES}, got {vertices!r}")
    spacing = 2e-3
    result = atlas_mesh(atlas, spacing)
    for _ in range(3):
        count = len(result.mesh.vertices)
        if abs(count / vertices - 1.0) < 0.15:
            break
        spacing *= math.sqrt(count / vertices)
        result = atlas_mesh(atlas, spacing)
    return result


def _reach(
    faces: IntArray, points: FloatArray, normals: FloatArray, mean_edge: float
) -> FloatArray:
    """Per vertex the longest shortcut chord (metres): :data:`SHORTCUT_EDGES` mean edges, and
    at most :data:`SHORTCUT_REACH` radii of the largest curvature ``|n_j - n_i| / |x_j - x_i|``
    over the vertex's edges (so a chord cannot span a feature such as a torus's hole)."""
    i = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    j = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    bend = np.linalg.norm(normals[j] - normals[i], axis=1) / np.linalg.norm(
        points[j] - points[i], axis=1
    )
    curvature = np.zeros(len(points))
    np.maximum.at(curvature, i, bend)
    np.maximum.at(curvature, j, bend)
    return np.minimum(SHORTCUT_EDGES * mean_edge, SHORTCUT_REACH / np.maximum(curvature, 1e-12))


def build_atlas_geodesics(
    atlas: Atlas, result: AtlasMesh, rings: int = DEFAULT_RINGS
) -> AtlasGeodesics:
    """The all-pairs distance and direction tables of ``result`` (a mesh of ``atlas``;
    :func:`pair_mesh` makes one of a given size).

    :param rings: stencil size of the graph and the gradient fit (2..6).
    :raises MeshError: bad rings, a mesh above :data:`MAX_VERTICES` or not connected.
    """
    start = time.perf_counter()
    mesh = result.mesh
    n = len(mesh.vertices)
    if not (isinstance(rings, int) and 2 <= rings <= 6):
        raise MeshError(f"rings must be an integer in 2..6, got {rings!r}")
    if n > MAX_VERTICES:
        raise MeshError(
            f"the mesh has {n} vertices, above the {MAX_VERTICES} of the all-pairs table "
            f"({6 * n * n / 2**20:.0f} MB); mesh it coarser (pair_mesh)"
        )
    ring = stencil(mesh.faces, n, rings)
    ptr = ring.indptr.astype(np.int64)
    index = ring.indices.astype(np.int64)
    points, normals = np.ascontiguousarray(mesh.vertices), np.ascontiguousarray(result.normals)
    one = mesh.faces[:, [0, 1, 2]]
    mean_edge = float(
        np.mean(np.linalg.norm(points[one] - points[np.roll(one, 1, axis=1)], axis=2))
    )
    reach = _reach(mesh.faces, points, normals, mean_edge)
    # mesh edges keep their arc; longer stencil edges only where the arc formula holds
    first_ring = (ring.astype(np.int8) + stencil(mesh.faces, n, 1).astype(np.int8)).data == 2
    weight = np.empty(len(index))
    edge_weights_kernel(ptr, index, points, normals, reach, first_ring, weight)
    stage = time.perf_counter()
    table = np.empty((n, n), np.float32)
    all_pairs_kernel(ptr, index, weight, points, normals, reach, table)
    solve = time.perf_counter() - stage
    if not np.all(np.isfinite(table)):
        raise MeshError("the mesh is not connected: some vertices are unreachable")
    table = np.minimum(table, table.T)  # exactly symmetric: the shorter way of the two
    fit = stencil(mesh.faces, n, min(rings, GRADIENT_RINGS))
    fit_ptr, fit_index = fit.indptr.astype(np.int64), fit.indices.astype(np.int64)
    basis, weights = _gradient_weights(points, normals, fit_ptr, fit_index)
    direction = _directions(table, fit_ptr, fit_index, weights)
    grid, cell_ptr, cell_entry, entry_face = _locator(atlas, result)
    info = {
        "vertices": float(n),
        "stencil_edges": float(len(index)),
        "dijkstra_seconds": solve,
        "seconds": time.perf_counter() - start,
        "mean_edge": mean_edge,
        "megabytes": (table.nbytes + direction.nbytes) / 2**20,
    }
    return AtlasGeodesics(
        distances=table,
        direction=direction,
        vertices=points,
        faces=mesh.faces,
        normals=normals,
        chart=result.chart,
        a=result.a,
        b=result.b,
        basis=basis,
        grid=grid,
        cell_ptr=cell_ptr,
        cell_entry=cell_entry,
        entry_face=entry_face,
        near_radius=NEAR_FACTOR * mean_edge,
        info=info,
    )


# ---------------------------------------------------------------------- kernels
@_jit
def _wrap_near(x: float, centre: float, period: float) -> float:
    """``x`` shifted by whole periods to within half a period of ``centre``."""
    if period <= 0.0:
        return x
    return centre + ((x - centre + 0.5 * period) % period) - 0.5 * period


@_jit
def _projected_weights(
    face: int, p: FloatArray, vertices: FloatArray, faces: IntArray
) -> tuple[float, float, float]:
    """Barycentric weights (unclamped) of ``p``'s projection on the plane of face ``face``."""
    i0, i1, i2 = faces[face, 0], faces[face, 1], faces[face, 2]
    e0x = vertices[i1, 0] - vertices[i0, 0]
    e0y = vertices[i1, 1] - vertices[i0, 1]
    e0z = vertices[i1, 2] - vertices[i0, 2]
    e1x = vertices[i2, 0] - vertices[i0, 0]
    e1y = vertices[i2, 1] - vertices[i0, 1]
    e1z = vertices[i2, 2] - vertices[i0, 2]
    qx, qy, qz = p[0] - vertices[i0, 0], p[1] - vertices[i0, 1], p[2] - vertices[i0, 2]
    d00 = e0x * e0x + e0y * e0y + e0z * e0z
    d01 = e0x * e1x + e0y * e1y + e0z * e1z
    d11 = e1x * e1x + e1y * e1y + e1z * e1z
    d20 = qx * e0x + qy * e0y + qz * e0z
    d21 = qx * e1x + qy * e1y + qz * e1z
    det = d00 * d11 - d01 * d01
    w1 = (d11 * d20 - d01 * d21) / det
    w2 = (d00 * d21 - d01 * d20) / det
    return 1.0 - w1 - w2, w1, w2


@_jit
def locate_kernel(
    chart: int, a: float, b: float, p: FloatArray, vertices: FloatArray, faces: IntArray,
    grid: FloatArray, cell_ptr: IntArray, cell_entry: IntArray, entry_face: IntArray,
) -> tuple[int, float, float, float]:  # fmt: skip
    """The mesh face under the contact ``p`` (3,) at chart point ``(a, b)`` and the weights of
    ``p``'s projection on it: ``(face, w0, w1, w2)``.

    The chart point picks the cell of the chart's grid; of the faces listed there, the one
    whose projected weights are the least negative wins (the cell ring around it is searched
    when the cell is empty), so two charts holding the point pick the same face and weights.
    Weights are clamped to the face (a point a rounding outside it)."""
    a0, b0, da, db = grid[chart, 0], grid[chart, 1], grid[chart, 2], grid[chart, 3]
    n_a, n_b = int(grid[chart, 4]), int(grid[chart, 5])
    pa, pb, first = grid[chart, 6], grid[chart, 7], int(grid[chart, 8])
    ia = math.floor((_wrap_near(a, a0 + 0.5 * pa, pa) - a0) / da)
    jb = math.floor((_wrap_near(b, b0 + 0.5 * pb, pb) - b0) / db)
    ia = min(max(ia, 0), n_a - 1)
    jb = min(max(jb, 0), n_b - 1)
    best, best_score = -1, -np.inf
    w_best = (1.0, 0.0, 0.0)
    for radius in range(max(n_a, n_b)):
        for i in range(ia - radius, ia + radius + 1):
            for j in range(jb - radius, jb + radius + 1):
                if max(abs(i - ia), abs(j - jb)) != radius:
                    continue
                ii, jj = i, j
                if pa > 0.0:
                    ii = ii % n_a
                elif ii < 0 or ii >= n_a:
                    continue
                if pb > 0.0:
                    jj = jj % n_b
                elif jj < 0 or jj >= n_b:
                    continue
                cell = first + ii * n_b + jj
                for e in range(cell_ptr[cell], cell_ptr[cell + 1]):
                    face = entry_face[cell_entry[e]]
                    w = _projected_weights(face, p, vertices, faces)
                    score = min(w[0], min(w[1], w[2]))
                    if score > best_score:
                        best, best_score, w_best = face, score, w
        if best >= 0 and (best_score >= -1e-9 or radius >= 1):
            break
    w0, w1, w2 = max(w_best[0], 0.0), max(w_best[1], 0.0), max(w_best[2], 0.0)
    total = w0 + w1 + w2
    if total <= 0.0:
        return best, 1.0, 0.0, 0.0
    return best, w0 / total, w1 / total, w2 / total


@_jit
def _local_arc(p: FloatArray, n_p: FloatArray, q: FloatArray, n_q: FloatArray) -> float:
    """Normal-section arc (metres) of the chord from ``p`` (normal ``n_p``) to ``q`` (``n_q``);
    swapping the ends only negates both factors of each product (the same value)."""
    cx, cy, cz = q[0] - p[0], q[1] - p[1], q[2] - p[2]
    dn = (n_q[0] - n_p[0]) * cx + (n_q[1] - n_p[1]) * cy + (n_q[2] - n_p[2]) * cz
    return normal_section_arc(math.sqrt(cx * cx + cy * cy + cz * cz), dn)


@_jit
def _blend(d_table: float, near: float) -> float:
    """Weight of the table (0 inside ``near`` of the goal, 1 beyond ``2 near``, C^1)."""
    t = min(max((d_table - near) / near, 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


@_jit
def _spread(
    face: int, w: tuple[float, float, float], vertices: FloatArray, faces: IntArray
) -> float:
    """``sum_i w_i |x_i - p'|^2`` (m^2) over the corners of ``face``, ``p' = sum_i w_i x_i``."""
    px = py = pz = 0.0
    for c in range(3):
        i = faces[face, c]
        px += w[c] * vertices[i, 0]
        py += w[c] * vertices[i, 1]
        pz += w[c] * vertices[i, 2]
    total = 0.0
    for c in range(3):
        i = faces[face, c]
        dx, dy, dz = vertices[i, 0] - px, vertices[i, 1] - py, vertices[i, 2] - pz
        total += w[c] * (dx * dx + dy * dy + dz * dz)
    return total


@_jit
def _term(tables: GeodesicTables, fp: int, i: int, wp: float, fq: int, l: int, wq: float) -> float:
    d = np.float64(tables.distances[tables.faces[fp, i], tables.faces[fq, l]])
    return (wp * wq) * (d * d)


@_jit
def table_distance_kernel(
    fp: int, wp: tuple[float, float, float], fq: int, wq: tuple[float, float, float],
    tables: GeodesicTables,
) -> float:  # fmt: skip
    """The table's distance (metres) between located contacts (face, weights) ``p`` and ``q``
    (module docstring, step 4); the same bits for ``(q, p)``."""
    t = (
        _term(tables, fp, 0, wp[0], fq, 0, wq[0])
        + _term(tables, fp, 1, wp[1], fq, 1, wq[1])
        + _term(tables, fp, 2, wp[2], fq, 2, wq[2])
    )
    for i in range(3):
        for j in range(i + 1, 3):
            t += _term(tables, fp, i, wp[i], fq, j, wq[j]) + _term(
                tables, fp, j, wp[j], fq, i, wq[i]
            )
    spread = _spread(fp, wp, tables.vertices, tables.faces)
    spread = spread + _spread(fq, wq, tables.vertices, tables.faces)
    return math.sqrt(max(t - spread, 0.0))


@_jit
def locate_contact_kernel(
    chart: int, a: float, b: float, p: FloatArray, tables: GeodesicTables
) -> tuple[int, tuple[float, float, float]]:
    """:func:`locate_kernel` with the tables: ``(face, (w0, w1, w2))``."""
    face, w0, w1, w2 = locate_kernel(
        chart, a, b, p, tables.vertices, tables.faces, tables.grid, tables.cell_ptr,
        tables.cell_entry, tables.entry_face,
    )  # fmt: skip
    return face, (w0, w1, w2)


@_jit
def located_distance_kernel(
    fp: int, wp: tuple[float, float, float], p: FloatArray, n_p: FloatArray,
    fq: int, wq: tuple[float, float, float], q: FloatArray, n_q: FloatArray,
    tables: GeodesicTables,
) -> float:  # fmt: skip
    """Geodesic distance (metres) between located contacts: the table blended with the local
    arc near ``q`` (module docstring, step 4)."""
    d = table_distance_kernel(fp, wp, fq, wq, tables)
    w = _blend(d, tables.near)
    if w >= 1.0:
        return d
    return w * d + (1.0 - w) * _local_arc(p, n_p, q, n_q)


@_jit
def atlas_distance_kernel(
    chart_p: int, a_p: float, b_p: float, p: FloatArray, n_p: FloatArray,
    chart_q: int, a_q: float, b_q: float, q: FloatArray, n_q: FloatArray,
    tables: GeodesicTables,
) -> float:  # fmt: skip
    """Geodesic distance (metres) between the contacts ``p`` at ``(chart_p, a_p, b_p)`` (point
    (3,), outward normal ``n_p`` (3,)) and ``q`` likewise, each in any chart holding it."""
    fp, wp = locate_contact_kernel(chart_p, a_p, b_p, p, tables)
    fq, wq = locate_contact_kernel(chart_q, a_q, b_q, q, tables)
    return located_distance_kernel(fp, wp, p, n_p, fq, wq, q, n_q, tables)


@_jit
def _vertex_direction(
    target: int, i: int, basis: FloatArray, direction: NDArray[np.int16]
) -> tuple[float, float, float]:
    """The 3-D unit direction at vertex ``i`` of minus the gradient of the distance to
    vertex ``target``."""
    angle = direction[target, i] * ANGLE_UNIT
    c, s = math.cos(angle), math.sin(angle)
    return (
        c * basis[i, 0, 0] + s * basis[i, 1, 0],
        c * basis[i, 0, 1] + s * basis[i, 1, 1],
        c * basis[i, 0, 2] + s * basis[i, 1, 2],
    )


@_jit
def located_log_kernel(
    fp: int, wp: tuple[float, float, float], p: FloatArray, frame: FloatArray,
    shape: FloatArray, fq: int, wq: tuple[float, float, float], q: FloatArray,
    n_q: FloatArray, tables: GeodesicTables,
) -> tuple[float, float, float]:  # fmt: skip
    """The log map of ``q`` at ``p`` between located contacts: ``(e_x, e_y, d)`` in ``p``'s
    frame (metres; module docstring, step 5). ``d`` is :func:`located_distance_kernel`'s."""
    d = table_distance_kernel(fp, wp, fq, wq, tables)
    w = _blend(d, tables.near)
    if w < 1.0:
        d = w * d + (1.0 - w) * _local_arc(p, frame[2], q, n_q)
    # local: the chord's tangent projection, corrected to third order
    cx, cy, cz = q[0] - p[0], q[1] - p[1], q[2] - p[2]
    tx = cx * frame[0, 0] + cy * frame[0, 1] + cz * frame[0, 2]
    ty = cx * frame[1, 0] + cy * frame[1, 1] + cz * frame[1, 2]
    kx = shape[0] * tx + shape[1] * ty
    ky = shape[1] * tx + shape[2] * ty
    h = (tx * kx + ty * ky) / 6.0
    lx, ly = tx + h * kx, ty + h * ky
    norm_l = math.sqrt(lx * lx + ly * ly)
    if norm_l > 0.0:
        lx, ly = lx / norm_l, ly / norm_l
    if w > 0.0:
        gx = gy = gz = 0.0
        for i in range(3):
            for j in range(3):
                weight = wp[i] * wq[j]
                if weight == 0.0:
                    continue
                vx, vy, vz = _vertex_direction(
                    tables.faces[fq, j], tables.faces[fp, i], tables.basis, tables.direction
                )
                gx += weight * vx
                gy += weight * vy
                gz += weight * vz
        ex = gx * frame[0, 0] + gy * frame[0, 1] + gz * frame[0, 2]
        ey = gx * frame[1, 0] + gy * frame[1, 1] + gz * frame[1, 2]
        norm_t = math.sqrt(ex * ex + ey * ey)
        if norm_t > 1e-6:
            lx = (1.0 - w) * lx + w * ex / norm_t
            ly = (1.0 - w) * ly + w * ey / norm_t
            norm_l = math.sqrt(lx * lx + ly * ly)
            if norm_l > 0.0:
                lx, ly = lx / norm_l, ly / norm_l
    if not (norm_l > 0.0 and math.isfinite(norm_l)):
        return 0.0, 0.0, d
    return lx * d, ly * d, d


@_jit
def atlas_log_kernel(
    chart_p: int, a_p: float, b_p: float, p: FloatArray, frame: FloatArray, shape: FloatArray,
    chart_q: int, a_q: float, b_q: float, q: FloatArray, n_q: FloatArray,
    tables: GeodesicTables,
) -> tuple[float, float, float]:  # fmt: skip
    """The log map of the contact ``q`` at the contact ``p``: ``(e_x, e_y, d)`` in ``p``'s
    contact frame (metres; module docstring, step 5).

    :param p: (3,) the contact point; :param frame: (3, 3) rows ``x_g, y_g, z_g`` at ``p``;
    :param shape: (3,) ``k_xx, k_xy, k_yy``, the shape operator in ``(x_g, y_g)`` (1/m,
        positive where convex; :func:`rolling_env.kinematics.exact.contact_geometry`);
    :param q: (3,) the other contact and ``n_q`` (3,) its normal.
    """
    fp, wp = locate_contact_kernel(chart_p, a_p, b_p, p, tables)
    fq, wq = locate_contact_kernel(chart_q, a_q, b_q, q, tables)
    return located_log_kernel(fp, wp, p, frame, shape, fq, wq, q, n_q, tables)


@_jit
def locate_rows_kernel(
    chart: IntArray, a: FloatArray, b: FloatArray, p: FloatArray, tables: GeodesicTables,
    face: IntArray, weights: FloatArray,
) -> None:  # fmt: skip
    """:func:`locate_contact_kernel` over rows, into ``face`` (N,) and ``weights`` (N, 3)."""
    for k in range(len(chart)):
        f, w = locate_contact_kernel(chart[k], a[k], b[k], p[k], tables)
        face[k] = f
        weights[k, 0], weights[k, 1], weights[k, 2] = w


@_jit
def distance_rows_kernel(
    fp: IntArray, wp: FloatArray, p: FloatArray, n_p: FloatArray, fq: IntArray,
    wq: FloatArray, q: FloatArray, n_q: FloatArray, tables: GeodesicTables, out: FloatArray,
) -> None:  # fmt: skip
    """:func:`located_distance_kernel` over rows (located contacts), into ``out`` (N,)."""
    for k in range(len(fp)):
        out[k] = located_distance_kernel(
            fp[k], (wp[k, 0], wp[k, 1], wp[k, 2]), p[k], n_p[k],
            fq[k], (wq[k, 0], wq[k, 1], wq[k, 2]), q[k], n_q[k], tables,
        )  # fmt: skip


@_jit
def log_rows_kernel(
    fp: IntArray, wp: FloatArray, p: FloatArray, frame: FloatArray, shape: FloatArray,
    fq: IntArray, wq: FloatArray, q: FloatArray, n_q: FloatArray, tables: GeodesicTables,
    out: FloatArray,
) -> None:  # fmt: skip
    """:func:`located_log_kernel` over rows, into ``out`` (N, 3): ``e_x, e_y, d``."""
    for k in range(len(fp)):
        out[k, 0], out[k, 1], out[k, 2] = located_log_kernel(
            fp[k], (wp[k, 0], wp[k, 1], wp[k, 2]), p[k], frame[k], shape[k],
            fq[k], (wq[k, 0], wq[k, 1], wq[k, 2]), q[k], n_q[k], tables,
        )  # fmt: skip


# ---------------------------------------------------------------------- numpy entries
@dataclass(frozen=True)
class Contacts:
    """Contacts on the atlas, each in a chart that holds it (arrays broadcast to N rows).

    :ivar chart: chart index; ``a``, ``b`` the coordinates there.
    :ivar point: (N, 3) or (3,) the surface points ``X(a, b)`` (metres).
    :ivar normal: their outward unit normals (default: row 2 of ``frame``).
    :ivar frame: (N, 3, 3) rows ``x_g, y_g, z_g`` (the log map needs it at its base point).
    :ivar shape: (N, 3) ``k_xx, k_xy, k_yy`` (1/m), likewise; both as in
        :class:`~rolling_env.kinematics.exact.ContactGeometry`.
    """

    chart: ArrayLike
    a: ArrayLike
    b: ArrayLike
    point: ArrayLike
    normal: ArrayLike | None = None
    frame: ArrayLike | None = None
    shape: ArrayLike | None = None


def _finite_rows(value: ArrayLike, n: int, width: tuple[int, ...], name: str) -> FloatArray:
    try:
        array = np.asarray(value, np.float64)
        array = np.ascontiguousarray(np.broadcast_to(array, (n, *width)))
    except (TypeError, ValueError) as exc:
        raise GeodesicDomainError(
            f"{name} must broadcast to shape {(n, *width)}, got {np.shape(value)}"
        ) from exc
    bad = ~np.isfinite(array)
    if bad.any():
        row = int(np.flatnonzero(bad.reshape(n, -1).any(axis=1))[0])
        raise GeodesicDomainError(
            f"{name} must be finite, got {array[row].tolist()!r} in row {row}"
        )
    return array


@dataclass(frozen=True)
class _Located:
    face: IntArray
    weights: FloatArray
    point: FloatArray
    normal: FloatArray


def _locate(geo: AtlasGeodesics, contacts: Contacts, n: int, name: str) -> _Located:
    """Validate ``contacts`` (``n`` rows) and find their faces; refuses a point farther from
    its face than ``near_radius`` (a point that its chart coordinates do not locate)."""
    if not isinstance(contacts, Contacts):
        raise GeodesicDomainError(f"{name} must be Contacts, got {type(contacts).__name__}")
    raw = np.asarray(contacts.chart)
    try:
        c = np.broadcast_to(raw, (n,))
    except ValueError as exc:
        raise GeodesicDomainError(
            f"{name}.chart must broadcast to ({n},), got {raw.shape}"
        ) from exc
    c_i = c.astype(np.int64)
    bad = (c != c_i) | (c_i < 0) | (c_i >= len(geo.grid))
    if bad.any():
        raise GeodesicDomainError(
            f"{name}.chart must be an index in 0..{len(geo.grid) - 1}, got "
            f"{c[np.flatnonzero(bad)[0]].item()!r}"
        )
    a = _finite_rows(contacts.a, n, (), f"{name}.a")
    b = _finite_rows(contacts.b, n, (), f"{name}.b")
    point = _finite_rows(contacts.point, n, (3,), f"{name}.point")
    source = contacts.normal
    if source is None:
        if contacts.frame is None:
            raise GeodesicDomainError(f"{name} needs a normal or a frame")
        source = np.asarray(contacts.frame, np.float64)[..., 2, :]
    normal = _finite_rows(source, n, (3,), f"{name}.normal")
    length = np.linalg.norm(normal, axis=1)
    if np.any(np.abs(length - 1.0) > 1e-6):
        row = int(np.argmax(np.abs(length - 1.0)))
        raise GeodesicDomainError(
            f"{name}.normal must be unit vectors, got {normal[row].tolist()!r} in row {row}"
        )
    face = np.empty(n, np.int64)
    weights = np.empty((n, 3))
    locate_rows_kernel(c_i.copy(), a, b, point, geo.tables(), face, weights)
    corner = geo.vertices[geo.faces[face]]  # (n, 3, 3)
    gap = np.linalg.norm(np.einsum("nk,nkj->nj", weights, corner) - point, axis=1)
    if np.any(gap > geo.near_radius):
        row = int(np.argmax(gap))
        raise GeodesicDomainError(
            f"{name}.point {point[row].tolist()!r} (row {row}) is {gap[row]:.3g} m from the "
            f"surface where chart {c_i[row]} at ({a[row]:.6g}, {b[row]:.6g}) locates it; pass "
            "the chart point X(a, b)"
        )
    return _Located(face, weights, point, normal)


def _count(*contacts: Contacts) -> int:
    shapes = []
    for c in contacts:
        if isinstance(c, Contacts):
            shapes += [np.shape(c.chart), np.shape(c.a), np.shape(c.b)]
            shapes.append(np.shape(c.point)[:-1])
    try:
        shape = np.broadcast_shapes(*shapes)
    except ValueError as exc:
        raise GeodesicDomainError(f"contact arrays do not broadcast: {shapes}") from exc
    return int(np.prod(shape)) if shape else 1


def atlas_distance(geo: AtlasGeodesics, p: Contacts, q: Contacts) -> FloatArray:
    """Geodesic distances (metres, (N,)) between contacts ``p`` and ``q`` (rows broadcast);
    symmetric, zero at ``p = q``, the same from every chart holding a point.

    :raises GeodesicDomainError: a bad chart index, non-finite or non-unit input, or a point
        its chart coordinates do not locate.
    """
    n = _count(p, q)
    lp, lq = _locate(geo, p, n, "p"), _locate(geo, q, n, "q")
    out = np.empty(n)
    distance_rows_kernel(
        lp.face, lp.weights, lp.point, lp.normal, lq.face, lq.weights, lq.point, lq.normal,
        geo.tables(), out,
    )  # fmt: skip
    return out


def atlas_log_map(geo: AtlasGeodesics, p: Contacts, q: Contacts) -> FloatArray:
    """The log map of contacts ``q`` at contacts ``p``: (N, 3) rows ``e_x, e_y, d`` (metres)
    in ``p``'s contact frames (module docstring, step 5); ``p`` needs ``frame`` and ``shape``.

    :raises GeodesicDomainError: as :func:`atlas_distance`, or ``p`` without frame or shape.
    """
    if not isinstance(p, Contacts) or p.frame is None or p.shape is None:
        raise GeodesicDomainError("p must be Contacts with a frame and a shape for the log map")
    n = _count(p, q)
    lp, lq = _locate(geo, p, n, "p"), _locate(geo, q, n, "q")
    frame = _finite_rows(p.frame, n, (3, 3), "p.frame")
    shape = _finite_rows(p.shape, n, (3,), "p.shape")
    out = np.empty((n, 3))
    log_rows_kernel(
        lp.face, lp.weights, lp.point, frame, shape, lq.face, lq.weights, lq.point, lq.normal,
        geo.tables(), out,
    )  # fmt: skip
    return out
