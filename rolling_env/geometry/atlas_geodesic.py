"""Geodesic distance and the log map over a whole atlas, from goal sites to any contact.

Built on the closed mesh of :func:`~rolling_env.geometry.atlas_mesh.atlas_mesh` (no chart
appears in the distances, so they do not change at a chart switch):

1. **Stencil graph.** Each vertex is joined to every vertex within ``rings`` edge hops (the
   ``rings``-ring), each edge weighted by the normal-section arc ``2 asin(k c / 2) / k`` of its
   chord ``c`` (``k = |(n_j - n_i) . (x_j - x_i)| / c^2`` from the exact vertex normals; the
   formula of :mod:`rolling_env.geometry.geodesic`, exact on circles). A shortest graph path
   turns only between stencil directions, so it is longer than the geodesic by at most
   ``1 / cos`` of half the angle between neighbouring stencil directions (about 1 % for 3
   rings; the measured error is in benchmarks/results/atlas_geodesic.md).
2. **Table.** Dijkstra (``scipy.sparse.csgraph``) from each goal site (a vertex; sites spread
   by farthest-point sampling, :func:`choose_sites`) to every vertex: ``distances`` (S, V).
3. **Lookup** at a contact given in any chart ``(chart, a, b)``: the containing mesh face is
   found through a grid over that chart's coordinates (each face listed in the cells its chart
   coordinates cover; periodic coordinates wrapped), and the table distance is barycentric in
   it, with the weights of the contact point's projection on the face's plane (so two charts
   that locate the same face give the same value).
   Within :attr:`AtlasGeodesics.near_radius` of the goal the distance is the local normal-section
   arc of the chord from the contact to the site (exact on a sphere, ``O(c^4)`` else), blended
   smoothly into the table over one more ``near_radius``.
4. **Log map**: the tangent vector at the contact along the shortest geodesic to the goal,
   length the distance, in the contact frame ``(x_g, y_g)``. Far from the goal its direction is
   minus the gradient of the table's distance (a least-squares quadratic over each vertex's
   stencil, stored per site and vertex as an int16 angle in the vertex's tangent basis; the
   corners' unit directions interpolated barycentrically and projected on the contact's
   tangent plane); near the goal the chord's tangent projection
   ``t``, corrected to third order by the shape operator ``K`` (``exp_p(w) - p`` has tangent
   part ``w - (w.K w) K w / 6``, so ``w = t + (t.K t) K t / 6``), blended as the distance.

Everything a lookup needs is plain arrays (:meth:`AtlasGeodesics.arrays`) and the lookups are
numba kernels (:func:`atlas_distance_kernel`, :func:`atlas_log_kernel`) that other compiled
code can call; :func:`atlas_distance` and :func:`atlas_log_map` are the validated numpy entry
points, which call them. No optional dependency and nothing of Gymnasium is imported.

Units: metres; chart coordinates in the chart kind's unit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import dijkstra

from rolling_env.atlas.atlas import Atlas
from rolling_env.atlas.chart import HasWrap
from rolling_env.atlas.tube import TubeChart
from rolling_env.errors import GeodesicDomainError, MeshError
from rolling_env.geometry.atlas_mesh import AtlasMesh, match_tolerance
from rolling_env.geometry.geodesic import arcs_kernel as _arcs_kernel
from rolling_env.geometry.geodesic import normal_section_arc

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_RINGS = 5
"""Stencil of the graph and of the gradient fit: the 5-ring (about 90 neighbours; the graph's
error falls with the square of the angle between stencil directions)."""
NEAR_FACTOR = 4.0
"""``near_radius`` in mean edge lengths: inside it the local chord formulas hold (the table's
gradient fit spans 5 rings, and near the goal the distance is a cone it cannot follow)."""
DOMAIN_SLACK = 1.0
"""A face is located in a chart when all its corners lie in the chart with a margin above
``-DOMAIN_SLACK enter_margin`` (a contact leaves a chart at ``leave_margin`` >= 0)."""


def _jit(function: Any) -> Any:
    return numba.njit(cache=True, nogil=True, error_model="numpy")(function)


# ---------------------------------------------------------------------- the record
@dataclass(frozen=True)
class AtlasGeodesics:
    """Distances from goal sites over an atlas mesh, and how to look them up (plain arrays).

    :ivar sites: (S,) vertex index of each goal site.
    :ivar site_chart: (S,) chart of each site; ``site_a``, ``site_b`` its coordinates there.
    :ivar site_points: (S, 3) the sites (metres); ``site_normals`` (S, 3) their normals.
    :ivar distances: (S, V) float32 graph distance (metres) from each site to each vertex.
    :ivar vertices: (V, 3); ``faces`` (F, 3) the mesh.
    :ivar basis: (V, 2, 3) an orthonormal basis ``e1, e2`` of each vertex's tangent plane.
    :ivar direction: (S, V) int16, the direction of minus the distance's gradient at each
        vertex as the angle from ``e1`` towards ``e2`` in units of ``pi / 32767`` rad.
    :ivar grid: (C, 9) per chart: ``a0, b0, da, db, n_a, n_b, period_a, period_b, first cell``.
    :ivar cell_ptr: CSR row pointers of the grid cells (all charts' cells in a row).
    :ivar cell_entry: the entries listed in each cell.
    :ivar entry_face: (N,) the face of each entry.
    :ivar near_radius: metres (:data:`NEAR_FACTOR` mean edge lengths).
    :ivar info: build statistics (seconds, sizes).
    """

    sites: IntArray
    site_chart: IntArray
    site_a: FloatArray
    site_b: FloatArray
    site_points: FloatArray
    site_normals: FloatArray
    distances: NDArray[np.float32]
    vertices: FloatArray
    faces: IntArray
    basis: FloatArray
    direction: NDArray[np.int16]
    grid: FloatArray
    cell_ptr: IntArray
    cell_entry: IntArray
    entry_face: IntArray
    near_radius: float
    info: dict[str, float] = field(default_factory=dict)

    def arrays(self) -> tuple[Any, ...]:
        """The arrays of a lookup kernel, in its argument order (after the query)."""
        return (
            self.distances, self.vertices, self.faces, self.basis, self.direction, self.grid,
            self.cell_ptr, self.cell_entry, self.entry_face, self.site_points,
            self.site_normals, self.near_radius,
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
    """Per site and vertex the angle of minus the fitted gradient in the vertex basis (S, V)."""
    n = len(ptr) - 1
    row = np.repeat(np.arange(n), np.diff(ptr))
    d = table.astype(np.float64).T  # (V, S)
    angle = np.empty(table.shape, np.int16)
    components = []
    for k in range(2):
        w = sp.csr_matrix((weights[:, k], index, ptr), shape=(n, n))
        total = np.bincount(row, weights[:, k], n)
        components.append(np.asarray(w @ d) - total[:, None] * d)  # (V, S)
    angle[:] = np.round(np.arctan2(-components[1], -components[0]).T / ANGLE_UNIT).astype(np.int16)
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


def build_atlas_geodesics(
    atlas: Atlas,
    result: AtlasMesh,
    sites: ArrayLike | int = 256,
    rings: int = DEFAULT_RINGS,
    seed: int = 0,
) -> AtlasGeodesics:
    """The distance table of ``result`` (a mesh of ``atlas``) from its goal sites.

    :param sites: vertex indices of the goal sites, or how many to choose
        (:func:`choose_sites` with ``seed``).
    :param rings: stencil size of the graph and the gradient fit (>= 2).
    :raises MeshError: bad sites or rings.
    """
    start = time.perf_counter()
    mesh = result.mesh
    n = len(mesh.vertices)
    if isinstance(sites, int | np.integer):
        site_index = choose_sites(result, int(sites), seed)
    else:
        site_index = np.asarray(sites, dtype=np.int64).ravel()
        if site_index.size == 0 or site_index.min() < 0 or site_index.max() >= n:
            raise MeshError(f"sites must be vertex indices in 0..{n - 1}, got {sites!r}")
    if not (isinstance(rings, int) and 2 <= rings <= 6):
        raise MeshError(f"rings must be an integer in 2..6, got {rings!r}")
    reach = stencil(mesh.faces, n, rings)
    ptr = reach.indptr.astype(np.int64)
    index = reach.indices.astype(np.int64)
    row = np.repeat(np.arange(n), np.diff(ptr))
    points, normals = mesh.vertices, result.normals
    chord = points[index] - points[row]
    weight = np.empty(len(index))
    _arcs_kernel(
        np.linalg.norm(chord, axis=1), np.sum((normals[index] - normals[row]) * chord, 1), weight
    )
    graph = sp.csr_matrix((weight, index, ptr), shape=(n, n))
    stage = time.perf_counter()
    table = dijkstra(graph, directed=True, indices=site_index).astype(np.float32)
    solve = time.perf_counter() - stage
    if not np.all(np.isfinite(table)):
        raise MeshError("the mesh is not connected: some vertices are unreachable from a site")
    basis, weights = _gradient_weights(points, normals, ptr, index)
    direction = _directions(table, ptr, index, weights)
    grid, cell_ptr, cell_entry, entry_face = _locator(atlas, result)
    one = mesh.faces[:, [0, 1, 2]]
    mean_edge = float(
        np.mean(np.linalg.norm(points[one] - points[np.roll(one, 1, axis=1)], axis=2))
    )
    info = {
        "vertices": float(n),
        "sites": float(len(site_index)),
        "stencil_edges": float(len(index)),
        "dijkstra_seconds": solve,
        "seconds": time.perf_counter() - start,
        "mean_edge": mean_edge,
    }
    return AtlasGeodesics(
        sites=site_index,
        site_chart=result.chart[site_index],
        site_a=result.a[site_index],
        site_b=result.b[site_index],
        site_points=points[site_index],
        site_normals=normals[site_index],
        distances=table,
        vertices=points,
        faces=mesh.faces,
        basis=basis,
        direction=direction,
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
def _local_arc(
    site_points: FloatArray, site_normals: FloatArray, site: int, p: FloatArray, n: FloatArray
) -> float:
    """Normal-section arc (metres) of the chord from ``p`` (normal ``n``) to the site."""
    cx = site_points[site, 0] - p[0]
    cy = site_points[site, 1] - p[1]
    cz = site_points[site, 2] - p[2]
    dn = (site_normals[site, 0] - n[0]) * cx + (site_normals[site, 1] - n[1]) * cy
    dn += (site_normals[site, 2] - n[2]) * cz
    return normal_section_arc(math.sqrt(cx * cx + cy * cy + cz * cz), dn)


@_jit
def _blend(d_table: float, near: float) -> float:
    """Weight of the table (0 inside ``near`` of the goal, 1 beyond ``2 near``, C^1)."""
    t = min(max((d_table - near) / near, 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


@_jit
def atlas_distance_kernel(
    site: int, chart: int, a: float, b: float, p: FloatArray, n: FloatArray,
    distances: NDArray[np.float32], vertices: FloatArray, faces: IntArray,
    basis: FloatArray, direction: NDArray[np.int16], grid: FloatArray,
    cell_ptr: IntArray, cell_entry: IntArray, entry_face: IntArray,
    site_points: FloatArray, site_normals: FloatArray, near: float,
) -> float:  # fmt: skip
    """Geodesic distance (metres) from goal site ``site`` to the contact ``(chart, a, b)``
    at point ``p`` (3,) with outward normal ``n`` (3,) (module docstring, step 3)."""
    face, w0, w1, w2 = locate_kernel(
        chart, a, b, p, vertices, faces, grid, cell_ptr, cell_entry, entry_face
    )
    d = w0 * distances[site, faces[face, 0]] + w1 * distances[site, faces[face, 1]]
    d += w2 * distances[site, faces[face, 2]]
    w = _blend(d, near)
    if w >= 1.0:
        return d
    return w * d + (1.0 - w) * _local_arc(site_points, site_normals, site, p, n)


@_jit
def _vertex_direction(
    site: int, i: int, basis: FloatArray, direction: NDArray[np.int16]
) -> tuple[float, float, float]:
    """The 3-D unit direction of minus the distance's gradient stored at vertex ``i``."""
    angle = direction[site, i] * ANGLE_UNIT
    c, s = math.cos(angle), math.sin(angle)
    return (
        c * basis[i, 0, 0] + s * basis[i, 1, 0],
        c * basis[i, 0, 1] + s * basis[i, 1, 1],
        c * basis[i, 0, 2] + s * basis[i, 1, 2],
    )


@_jit
def atlas_log_kernel(
    site: int, chart: int, a: float, b: float, p: FloatArray, frame: FloatArray,
    shape: FloatArray, distances: NDArray[np.float32], vertices: FloatArray, faces: IntArray,
    basis: FloatArray, direction: NDArray[np.int16], grid: FloatArray,
    cell_ptr: IntArray, cell_entry: IntArray, entry_face: IntArray,
    site_points: FloatArray, site_normals: FloatArray, near: float,
) -> tuple[float, float, float]:  # fmt: skip
    """The log map of goal site ``site`` at the contact ``(chart, a, b)``: ``(e_x, e_y, d)``
    in the contact frame (metres; module docstring, step 4).

    :param p: (3,) the contact point; :param frame: (3, 3) rows ``x_g, y_g, z_g``;
    :param shape: (3,) ``k_xx, k_xy, k_yy``, the shape operator in ``(x_g, y_g)`` (1/m,
        positive where convex; :func:`rolling_env.kinematics.exact.contact_geometry`).
    """
    face, w0, w1, w2 = locate_kernel(
        chart, a, b, p, vertices, faces, grid, cell_ptr, cell_entry, entry_face
    )
    d = w0 * distances[site, faces[face, 0]] + w1 * distances[site, faces[face, 1]]
    d += w2 * distances[site, faces[face, 2]]
    w = _blend(d, near)
    # local: the chord's tangent projection, corrected to third order
    cx = site_points[site, 0] - p[0]
    cy = site_points[site, 1] - p[1]
    cz = site_points[site, 2] - p[2]
    tx = cx * frame[0, 0] + cy * frame[0, 1] + cz * frame[0, 2]
    ty = cx * frame[1, 0] + cy * frame[1, 1] + cz * frame[1, 2]
    kx = shape[0] * tx + shape[1] * ty
    ky = shape[1] * tx + shape[2] * ty
    q = (tx * kx + ty * ky) / 6.0
    lx, ly = tx + q * kx, ty + q * ky
    norm_l = math.sqrt(lx * lx + ly * ly)
    if norm_l > 0.0:
        lx, ly = lx / norm_l, ly / norm_l
    if w < 1.0:
        n = frame[2]
        d = w * d + (1.0 - w) * _local_arc(site_points, site_normals, site, p, n)
    if w > 0.0:
        gx = gy = gz = 0.0
        for corner, weight in ((0, w0), (1, w1), (2, w2)):
            vx, vy, vz = _vertex_direction(site, faces[face, corner], basis, direction)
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
def atlas_distances_kernel(
    site: IntArray, chart: IntArray, a: FloatArray, b: FloatArray, p: FloatArray,
    n: FloatArray, out: FloatArray, distances: NDArray[np.float32], vertices: FloatArray,
    faces: IntArray, basis: FloatArray, direction: NDArray[np.int16],
    grid: FloatArray, cell_ptr: IntArray, cell_entry: IntArray, entry_face: IntArray,
    site_points: FloatArray, site_normals: FloatArray, near: float,
) -> None:  # fmt: skip
    """:func:`atlas_distance_kernel` over rows (1-D queries, (N, 3) points), into ``out``."""
    for k in range(len(site)):
        out[k] = atlas_distance_kernel(
            site[k], chart[k], a[k], b[k], p[k], n[k], distances, vertices, faces,
            basis, direction, grid, cell_ptr, cell_entry, entry_face,
            site_points, site_normals, near,
        )  # fmt: skip


@_jit
def atlas_logs_kernel(
    site: IntArray, chart: IntArray, a: FloatArray, b: FloatArray, p: FloatArray,
    frame: FloatArray, shape: FloatArray, out: FloatArray, distances: NDArray[np.float32],
    vertices: FloatArray, faces: IntArray, basis: FloatArray, direction: NDArray[np.int16],
    grid: FloatArray, cell_ptr: IntArray, cell_entry: IntArray,
    entry_face: IntArray, site_points: FloatArray,
    site_normals: FloatArray, near: float,
) -> None:  # fmt: skip
    """:func:`atlas_log_kernel` over rows, into ``out`` (N, 3): ``e_x, e_y, d``."""
    for k in range(len(site)):
        out[k, 0], out[k, 1], out[k, 2] = atlas_log_kernel(
            site[k], chart[k], a[k], b[k], p[k], frame[k], shape[k], distances, vertices,
            faces, basis, direction, grid, cell_ptr, cell_entry,
            entry_face, site_points, site_normals, near,
        )  # fmt: skip


# ---------------------------------------------------------------------- numpy entries
def _queries(
    geo: AtlasGeodesics, site: ArrayLike, chart: ArrayLike, a: ArrayLike, b: ArrayLike
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    s, c, aa, bb = np.broadcast_arrays(*(np.asarray(x) for x in (site, chart, a, b)))
    s_i, c_i = s.ravel().astype(np.int64), c.ravel().astype(np.int64)
    if np.any(s.ravel() != s_i) or np.any((s_i < 0) | (s_i >= len(geo.sites))):
        raise GeodesicDomainError(f"site must be an index in 0..{len(geo.sites) - 1}, got {site!r}")
    if np.any(c.ravel() != c_i) or np.any((c_i < 0) | (c_i >= len(geo.grid))):
        raise GeodesicDomainError(
            f"chart must be an index in 0..{len(geo.grid) - 1}, got {chart!r}"
        )
    a_f, b_f = aa.ravel().astype(np.float64), bb.ravel().astype(np.float64)
    if not (np.all(np.isfinite(a_f)) and np.all(np.isfinite(b_f))):
        raise GeodesicDomainError("chart coordinates must be finite")
    return s_i, c_i, a_f, b_f


def _rows(value: ArrayLike, n: int, width: tuple[int, ...], name: str) -> FloatArray:
    array = np.ascontiguousarray(np.broadcast_to(np.asarray(value, np.float64), (n, *width)))
    if not np.all(np.isfinite(array)):
        raise GeodesicDomainError(f"{name} must be finite")
    return array


def atlas_distance(
    geo: AtlasGeodesics, site: ArrayLike, chart: ArrayLike, a: ArrayLike, b: ArrayLike,
    point: ArrayLike, normal: ArrayLike,
) -> FloatArray:  # fmt: skip
    """Geodesic distances (metres, (N,)) from goal sites to contacts (broadcast, flattened).

    :param point: (N, 3) or (3,) the contacts ``X(a, b)``; :param normal: their outward
        normals (the caller has both from its chart).
    :raises GeodesicDomainError: a bad site or chart index or non-finite input.
    """
    s, c, a_f, b_f = _queries(geo, site, chart, a, b)
    out = np.empty(len(s))
    p, n = _rows(point, len(s), (3,), "point"), _rows(normal, len(s), (3,), "normal")
    atlas_distances_kernel(s, c, a_f, b_f, p, n, out, *geo.arrays())
    return out


def atlas_log_map(
    geo: AtlasGeodesics, site: ArrayLike, chart: ArrayLike, a: ArrayLike, b: ArrayLike,
    point: ArrayLike, frame: ArrayLike, shape: ArrayLike,
) -> FloatArray:  # fmt: skip
    """The log map of goal sites at contacts: (N, 3) rows ``e_x, e_y, d`` (metres) in the
    contact frames (module docstring, step 4).

    :param point: (N, 3) contacts; :param frame: (N, 3, 3) rows ``x_g, y_g, z_g``;
    :param shape: (N, 3) ``k_xx, k_xy, k_yy`` (1/m) — as in
        :class:`~rolling_env.kinematics.exact.ContactGeometry`.
    :raises GeodesicDomainError: a bad site or chart index or non-finite input.
    """
    s, c, a_f, b_f = _queries(geo, site, chart, a, b)
    out = np.empty((len(s), 3))
    p = _rows(point, len(s), (3,), "point")
    f = _rows(frame, len(s), (3, 3), "frame")
    k = _rows(shape, len(s), (3,), "shape")
    atlas_logs_kernel(s, c, a_f, b_f, p, f, k, out, *geo.arrays())
    return out
