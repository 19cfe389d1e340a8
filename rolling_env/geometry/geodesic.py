"""Geodesic distances on the true surface X(u, v) (``surface.point``), tabulated once.

Method (the reasoning and the measured accuracy are in docs/geometry.md, "Geodesic
distances"):

1. **Graph.** The chart (``u`` in [0, 2 pi) periodic, ``v`` in ``v_range``) is sampled on
   rows uniform in v, each row with about as many nodes as its section perimeter holds row
   steps (the carrot's perimeter varies 9:1 along v, so a fixed column count would be very
   anisotropic); rows that carry coarse nodes (step 2) get a multiple of ``n_u``. Each node
   is joined to every node within ``edge_radius`` node spacings (3-D chord, at most a
   quarter turn in u). An edge's length is the chart segment between its ends measured on
   X as ``edge_pieces`` normal-section arcs ``s = 2 asin(k c / 2) / k`` (``c`` the chord,
   ``k = |(n_2 - n_1) . (X_2 - X_1)| / c^2`` the normal curvature from the exact normals;
   exact on circles, O(c^4) on smooth surfaces). Splitting the segment matters: a single
   arc over a ridge of the banana's section underestimates, and Dijkstra picks such edges.
2. **All pairs on a coarse grid.** From every node of the coarse ``n_u`` x ``(n_v + 1)``
   grid, Dijkstra on the graph's *covering*: ``u`` unwrapped a full turn either way, so
   the two ways round the section are separate sheets (their minimum has a kink at the cut
   locus, which interpolation would smear). Both sheets are kept for every pair: on a bent
   skeleton the way through the inside of the bend can be the long way in u even for small
   ``|du|``. The graph distance ``D`` exceeds the geodesic by at most 1 / cos(half the
   largest angle between stencil directions), about 0.5 % for ``edge_radius = 5``.
3. **Stored residual.** With ``Q(p, q)`` the squared length on X of the chart segment from
   p to q (two-point Gauss quadrature of ``sqrt(du^T g du)``, ``g`` the first fundamental
   form of X), the table stores ``rho = D^2 / Q - 1`` per node pair and sheet. ``rho`` is
   smooth and tends to 0 at the diagonal, so interpolating it is accurate where D itself
   (a cone at 0) is not.
4. **Query** ``d = sqrt(Q(p, q) (1 + rho~(p, q)))`` with ``rho~`` multilinear in both
   endpoints (16 table entries per sheet), the smaller of the two sheets. ``d(p, p) = 0``
   exactly, ``d(p, q) = d(q, p)`` up to rounding (the table is symmetrised), and short
   distances are the local metric of X.

The table is plain arrays (:class:`GeodesicTable`); :func:`geodesic_distance_kernel` is the
numba kernel (callable inside other kernels), :func:`geodesic_distance` the validated numpy
entry point over arrays, which calls the kernel. Nothing here imports Gymnasium or open3d.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import weakref
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, cast

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import GeodesicDomainError, GeometryError
from rolling_env.surfaces import EmbeddedSurfaceLike, FourierSurface, ScaledEmbeddedSurfaceLike

if TYPE_CHECKING:
    import os
    from pathlib import Path

FloatArray = NDArray[np.float64]

TWO_PI = 2.0 * math.pi
TABLE_VERSION = 1
"""Bumped whenever the table's content or layout changes (stale cached tables are rebuilt)."""

# Layout of GeodesicTable.params.
(
    P_V_MIN,
    P_V_MAX,
    P_N_U,
    P_N_V,
    P_OFFSETS,
    P_H_U,
    P_H_V,
    P_METRIC_N_U,
    P_METRIC_N_V,
    P_METRIC_H_U,
    P_METRIC_H_V,
) = range(11)
N_PARAMS = 11

DEFAULT_OPTIONS: dict[str, Any] = {
    "n_u": 32,
    "n_v": 12,
    "graph_nodes": 1200,
    "edge_radius": 5.0,
    "edge_pieces": 2,
    "metric_n_u": 128,
    "metric_n_v": 64,
}
"""Builder defaults: coarse grid ``n_u`` x ``n_v`` intervals; graph of about
``graph_nodes`` nodes (spacing sqrt(area / graph_nodes)); edges to all nodes within
``edge_radius`` node spacings, each measured as ``edge_pieces`` normal-section arcs along
the chart segment; metric grid ``metric_n_u`` x ``metric_n_v`` intervals."""


_Function = TypeVar("_Function", bound=Callable[..., Any])


def _jit(function: _Function) -> _Function:
    """``numba.njit`` with the project's options (numba is a declared dependency)."""
    # a numba Dispatcher is called exactly like the Python function it compiles
    return cast(_Function, numba.njit(cache=True, nogil=True, error_model="numpy")(function))


# ---------------------------------------------------------------------- the table
@dataclass(frozen=True)
class GeodesicTable:
    """Tabulated geodesic distances of one surface (plain arrays; see the module docstring).

    :param rho: shape (n_u, n_v + 1, n_v + 1, 2 J + 1), float32: ``D^2 / Q - 1`` from coarse
        node (column i, row k) to coarse node (row k', column i + o) with the column offset
        ``o = -J..J`` unwrapped (sheets of the covering).
    :param metric: shape (metric_n_v + 1, metric_n_u + 1, 3): ``E, F, G`` (m^2) of X on a
        uniform (v, u) grid, u over [0, 2 pi] (last column repeats the first).
    :param params: shape (N_PARAMS,): ``v_min, v_max, n_u, n_v, J, h_u, h_v, metric_n_u,
        metric_n_v, metric_h_u, metric_h_v`` (see the ``P_*`` indices).
    :param info: build statistics (seconds, graph size), not needed for queries.
    """

    rho: NDArray[np.float32]
    metric: FloatArray
    params: FloatArray
    info: dict[str, float]

    @property
    def v_range(self) -> tuple[float, float]:
        """Valid v interval (radians)."""
        return float(self.params[P_V_MIN]), float(self.params[P_V_MAX])

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays to store (see :meth:`from_arrays`)."""
        return {
            "version": np.array(TABLE_VERSION),
            "rho": self.rho,
            "metric": self.metric,
            "params": self.params,
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> GeodesicTable:
        """Inverse of :meth:`arrays`; raises GeometryError for another table version."""
        version = int(arrays["version"])
        if version != TABLE_VERSION:
            raise GeometryError(
                f"geodesic table version {version}, expected {TABLE_VERSION}; rebuild it"
            )
        return cls(
            np.ascontiguousarray(arrays["rho"], dtype=np.float32),
            np.ascontiguousarray(arrays["metric"], dtype=np.float64),
            np.ascontiguousarray(arrays["params"], dtype=np.float64),
            {},
        )


# ---------------------------------------------------------------------- metric of X
def _chart_tangents(
    surface: FourierSurface, u: FloatArray, v: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """X_u and X_v (metres per radian), each (..., 3), of ``surface.point``.

    TO BE REPLACED by the surface classes' exact derivatives of X when they land (issue 11,
    another branch); until then this is the analytic chain rule of the two point() formulas:
    straight skeleton ``X = (R cos u, R sin u, alpha v)``; bent skeleton
    ``X = c(t) + R e(u, t)``, ``t = alpha v``, with the rotation-minimising frame's
    ``N' = -(k . N) T``, ``B' = -(k . B) T`` (as in FittedSurface.normal).
    """
    r, r_u, _ = surface.radius_derivatives(u, v)
    r_v = surface.radius(u, v, dv=1)
    cos_u, sin_u = np.cos(u)[..., None], np.sin(u)[..., None]
    curve = getattr(surface, "curve", None)
    if curve is None:
        x_u = np.stack([r_u * np.cos(u) - r * np.sin(u), r_u * np.sin(u) + r * np.cos(u)], -1)
        x_u = np.concatenate([x_u, np.zeros_like(r)[..., None]], axis=-1)
        x_v = np.stack([r_v * np.cos(u), r_v * np.sin(u), np.full_like(r, surface.alpha)], -1)
        return x_u, x_v
    t = surface.alpha * v
    tangent, normal, binormal = curve.frame(t)
    kappa = curve.curvature_vector(t)
    e = cos_u * normal + sin_u * binormal
    e_u = -sin_u * normal + cos_u * binormal
    x_u = r_u[..., None] * e + r[..., None] * e_u
    stretch = 1.0 - r * np.sum(kappa * e, axis=-1)
    x_v = surface.alpha * stretch[..., None] * tangent + r_v[..., None] * e
    return x_u, x_v


def metric_grid(surface: FourierSurface, n_u: int, n_v: int) -> FloatArray:
    """First fundamental form ``E, F, G`` of X on a (n_v + 1, n_u + 1) grid, shape (.., 3).

    u runs over [0, 2 pi] (last column = first), v over ``surface.v_range``.
    """
    u = np.linspace(0.0, TWO_PI, n_u + 1)
    v_min, v_max = surface.v_range
    v = np.linspace(v_min, v_max, n_v + 1)
    x_u, x_v = _chart_tangents(surface, u[None, :], v[:, None])
    out = np.stack([np.sum(x_u * x_u, -1), np.sum(x_u * x_v, -1), np.sum(x_v * x_v, -1)], axis=-1)
    out[:, -1] = out[:, 0]  # exact periodicity
    return np.ascontiguousarray(out)


# ---------------------------------------------------------------------- kernels
@_jit
def _metric_at(
    metric: FloatArray, params: FloatArray, u: float, v: float
) -> tuple[float, float, float]:
    """Bilinear E, F, G at (u in [0, 2 pi), v in range) from the metric grid."""
    tu = u / params[P_METRIC_H_U]
    n_mu = int(params[P_METRIC_N_U])
    iu = min(max(int(tu), 0), n_mu - 1)
    fu = tu - iu
    tv = (v - params[P_V_MIN]) / params[P_METRIC_H_V]
    n_mv = int(params[P_METRIC_N_V])
    iv = min(max(int(tv), 0), n_mv - 1)
    fv = tv - iv
    w00 = (1.0 - fv) * (1.0 - fu)
    w01 = (1.0 - fv) * fu
    w10 = fv * (1.0 - fu)
    w11 = fv * fu
    e = (
        w00 * metric[iv, iu, 0]
        + w01 * metric[iv, iu + 1, 0]
        + w10 * metric[iv + 1, iu, 0]
        + w11 * metric[iv + 1, iu + 1, 0]
    )
    f = (
        w00 * metric[iv, iu, 1]
        + w01 * metric[iv, iu + 1, 1]
        + w10 * metric[iv + 1, iu, 1]
        + w11 * metric[iv + 1, iu + 1, 1]
    )
    g = (
        w00 * metric[iv, iu, 2]
        + w01 * metric[iv, iu + 1, 2]
        + w10 * metric[iv + 1, iu, 2]
        + w11 * metric[iv + 1, iu + 1, 2]
    )
    return e, f, g


@_jit
def _squared_sheet(
    rho: NDArray[np.float32],
    metric: FloatArray,
    params: FloatArray,
    u1: float,
    i1: int,
    a1: float,
    k1: int,
    b1: float,
    v1: float,
    k2: int,
    b2: float,
    v2: float,
    du: float,
) -> float:
    """``Q (1 + rho~)`` on the sheet where q sits at chart displacement (du, v2 - v1)."""
    n_u = int(params[P_N_U])
    n_off = int(params[P_OFFSETS])
    tq = (u1 + du) / params[P_H_U]
    fq = math.floor(tq)
    i2 = int(fq)
    a2 = tq - fq
    base = i2 - i1
    acc = 0.0
    for a in range(2):
        wa = a1 if a == 1 else 1.0 - a1
        col = i1 + a
        if col >= n_u:
            col -= n_u
        for b in range(2):
            wb = b1 if b == 1 else 1.0 - b1
            row = k1 + b
            for d in range(2):
                wd = b2 if d == 1 else 1.0 - b2
                row2 = k2 + d
                off = base - a
                lo = min(max(off, -n_off), n_off) + n_off
                hi = min(max(off + 1, -n_off), n_off) + n_off
                inner = (1.0 - a2) * rho[col, row, row2, lo] + a2 * rho[col, row, row2, hi]
                acc += wa * wb * wd * inner
    return chart_segment_squared(metric, params, u1, v1, du, v2 - v1) * (1.0 + acc)


GAUSS_NODE = 0.5 / math.sqrt(3.0)  # two-point Gauss-Legendre nodes at 1/2 -+ this


@_jit
def chart_segment_squared(
    metric: FloatArray, params: FloatArray, u1: float, v1: float, du: float, dv: float
) -> float:
    """``Q``: squared length on X of the chart segment from (u1, v1) to (u1 + du, v1 + dv).

    Two-point Gauss quadrature of ``sqrt(du^T g du)`` along the segment (exact to fourth
    order); symmetric under exchanging the ends, 0 for a zero displacement.
    """
    length = 0.0
    for node in (0.5 - GAUSS_NODE, 0.5 + GAUSS_NODE):
        u = u1 + node * du
        u -= TWO_PI * math.floor(u / TWO_PI)
        e, f, g = _metric_at(metric, params, u, v1 + node * dv)
        length += 0.5 * math.sqrt(max(e * du * du + 2.0 * f * du * dv + g * dv * dv, 0.0))
    return length * length


@_jit
def geodesic_distance_kernel(
    rho: NDArray[np.float32],
    metric: FloatArray,
    params: FloatArray,
    u1: float,
    v1: float,
    u2: float,
    v2: float,
) -> float:
    """Geodesic distance (metres) between (u1, v1) and (u2, v2) on the tabulated surface.

    Numba kernel over the plain arrays of a :class:`GeodesicTable` (``table.rho``,
    ``table.metric``, ``table.params``); any real u is accepted (periodic), v is clamped to
    the valid range (validate it first: :func:`geodesic_distance` does). ~20 table reads,
    no allocation, so it can be called per row inside other kernels.
    """
    v_min = params[P_V_MIN]
    v_max = params[P_V_MAX]
    n_u = int(params[P_N_U])
    n_v = int(params[P_N_V])
    # Written so that NaN and huge inputs land in range too: no out-of-bounds table read.
    v1 = v1 if v1 >= v_min else v_min
    v1 = v1 if v1 <= v_max else v_max
    v2 = v2 if v2 >= v_min else v_min
    v2 = v2 if v2 <= v_max else v_max
    du = u2 - u1
    du -= TWO_PI * math.floor((du + math.pi) / TWO_PI)  # [-pi, pi)
    du = du if abs(du) < 4.0 else 0.0  # rounding may leave |du| a hair above pi; NaN -> 0
    u1 -= TWO_PI * math.floor(u1 / TWO_PI)
    u1 = u1 if 0.0 <= u1 < TWO_PI else 0.0
    t1 = u1 / params[P_H_U]
    i1 = min(int(t1), n_u - 1)
    a1 = t1 - i1
    s1 = (v1 - v_min) / params[P_H_V]
    k1 = min(int(s1), n_v - 1)
    b1 = s1 - k1
    s2 = (v2 - v_min) / params[P_H_V]
    k2 = min(int(s2), n_v - 1)
    b2 = s2 - k2
    d2 = _squared_sheet(rho, metric, params, u1, i1, a1, k1, b1, v1, k2, b2, v2, du)
    other = du - TWO_PI if du > 0.0 else du + TWO_PI  # the other way round the section
    d2 = min(d2, _squared_sheet(rho, metric, params, u1, i1, a1, k1, b1, v1, k2, b2, v2, other))
    return math.sqrt(d2) if d2 > 0.0 else 0.0


@_jit
def geodesic_distances_kernel(
    rho: NDArray[np.float32],
    metric: FloatArray,
    params: FloatArray,
    u1: FloatArray,
    v1: FloatArray,
    u2: FloatArray,
    v2: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`geodesic_distance_kernel` over 1-D arrays of equal length, into ``out``."""
    for n in range(out.shape[0]):
        out[n] = geodesic_distance_kernel(rho, metric, params, u1[n], v1[n], u2[n], v2[n])


@_jit
def _dijkstra_sources(
    indptr: NDArray[np.int64],
    jumps: NDArray[np.int64],
    weights: FloatArray,
    cover_u: FloatArray,
    sources: NDArray[np.int64],
    source_cols: NDArray[np.int64],
    cover_slot: NDArray[np.int64],
    cover_col: NDArray[np.int64],
    u_limit: float,
    out: FloatArray,
) -> None:
    """Graph distances from each source to every coarse node, on the covering in u.

    The covering holds each base node three times (windings -1, 0, 1 of u); cover node
    ``c`` is base node ``c % n_base`` at the unwrapped angle ``cover_u[c]``.

    :param indptr, jumps, weights: CSR adjacency of the base graph; edge ``e`` of base
        node ``b`` leads from cover node ``c`` (of base ``b``) to cover node ``c + jumps[e]``.
    :param cover_u: (3 n_base,) unwrapped angle of each cover node.
    :param sources: cover node (winding 0) of each source; ``source_cols`` its coarse
        column unwrapped (0..n_u - 1).
    :param cover_slot: per cover node its coarse row (or -1); ``cover_col`` its unwrapped
        coarse column (column + winding n_u).
    :param u_limit: covering half-width in u (radians) around the source.
    :param out: (n_sources, n_v + 1, 2 n_off + 1) results, filled in place.
    """
    n_cover = cover_u.shape[0]
    n_base = n_cover // 3
    n_off = (out.shape[2] - 1) // 2
    dist = np.empty(n_cover)
    done = np.zeros(n_cover, dtype=np.bool_)
    capacity = weights.shape[0] * 3 + 16
    heap_d = np.empty(capacity)
    heap_n = np.empty(capacity, dtype=np.int64)
    for s in range(sources.shape[0]):
        dist[:] = np.inf
        done[:] = False
        start = sources[s]
        u_lo = cover_u[start] - u_limit
        u_hi = cover_u[start] + u_limit
        dist[start] = 0.0
        size = 1
        heap_d[0] = 0.0
        heap_n[0] = start
        while size > 0:
            d = heap_d[0]
            node = heap_n[0]
            size -= 1
            if size > 0:  # sift the last entry down from the root
                last_d = heap_d[size]
                last_n = heap_n[size]
                i = 0
                while True:
                    c = 2 * i + 1
                    if c >= size:
                        break
                    if c + 1 < size and heap_d[c + 1] < heap_d[c]:
                        c += 1
                    if heap_d[c] >= last_d:
                        break
                    heap_d[i] = heap_d[c]
                    heap_n[i] = heap_n[c]
                    i = c
                heap_d[i] = last_d
                heap_n[i] = last_n
            if done[node]:
                continue
            done[node] = True
            slot = cover_slot[node]
            if slot >= 0:
                off = cover_col[node] - source_cols[s]
                if -n_off <= off <= n_off:
                    out[s, slot, off + n_off] = d
            base = node % n_base
            for e in range(indptr[base], indptr[base + 1]):
                target = node + jumps[e]
                if target < 0 or target >= n_cover:
                    continue
                u_t = cover_u[target]
                if u_t > u_hi or u_t < u_lo:
                    continue
                nd = d + weights[e]
                if nd < dist[target]:
                    dist[target] = nd
                    i = size  # sift up
                    size += 1
                    while i > 0:
                        p = (i - 1) >> 1
                        if heap_d[p] <= nd:
                            break
                        heap_d[i] = heap_d[p]
                        heap_n[i] = heap_n[p]
                        i = p
                    heap_d[i] = nd
                    heap_n[i] = target


# ---------------------------------------------------------------------- the builder
def _graph(
    surface: ScaledEmbeddedSurfaceLike,
    n_u: int,
    n_v: int,
    graph_nodes: int,
    edge_radius: float,
    n_sub: int,
) -> dict[str, Any]:  # arrays and int counts, keyed by name
    """Nodes and CSR edges of the fine graph (see the module docstring, step 1)."""
    v_min, v_max = surface.v_range
    # Node spacing from the surface area, so every surface gets about graph_nodes nodes.
    probe_u = np.linspace(0.0, TWO_PI, 129)
    probe = surface.point(probe_u[None, :], np.linspace(v_min, v_max, 65)[:, None])
    side_u = np.diff(probe, axis=1)[:-1]
    side_v = np.diff(probe, axis=0)[:, :-1]
    area = float(np.sum(np.linalg.norm(np.cross(side_u, side_v), axis=-1)))
    spacing = math.sqrt(area / graph_nodes)
    rows_per_cell = max(1, round(surface.alpha * (v_max - v_min) / n_v / spacing))
    n_rows = n_v * rows_per_cell + 1
    row_v = np.linspace(v_min, v_max, n_rows)
    ring = surface.point(probe_u[None, :], row_v[:, None])
    perimeter = np.sum(np.linalg.norm(np.diff(ring, axis=1), axis=-1), axis=1)
    row_h = np.linalg.norm(np.diff(ring, axis=0), axis=-1).mean(axis=1)
    row_spacing = np.maximum(
        np.concatenate([row_h[:1], 0.5 * (row_h[1:] + row_h[:-1]), row_h[-1:]]), 1e-12
    )
    # About square cells: as many columns as the perimeter holds row steps; rows that carry
    # coarse nodes (every rows_per_cell-th) get a multiple of n_u, so coarse nodes are nodes.
    wanted = perimeter / row_spacing
    coarse_row = np.arange(n_rows) % rows_per_cell == 0
    cols = np.where(
        coarse_row,
        n_u * np.maximum(1, np.rint(wanted / n_u)),
        np.maximum(8, np.rint(wanted)),
    ).astype(np.int64)
    first = np.concatenate([[0], np.cumsum(cols)])
    n_nodes = int(first[-1])
    row_of = np.repeat(np.arange(n_rows), cols)
    col_of = np.arange(n_nodes) - first[row_of]
    node_u = TWO_PI * col_of / cols[row_of]
    node_v = row_v[row_of]
    x = surface.point(node_u, node_v)
    normal = surface.normal(node_u, node_v)

    # node spacing of each row: the larger of the row step and the step round the section
    row_step = np.maximum(row_spacing, perimeter / cols)
    reach = edge_radius * row_step
    row_reach = math.ceil(edge_radius * np.max(row_step / row_spacing))
    src_list, dst_list, wind_list = [], [], []
    for i in range(n_rows):
        for j in range(i, min(n_rows, i + row_reach + 1)):
            k = np.arange(cols[i])
            centre = np.rint(k * cols[j] / cols[i]).astype(np.int64)
            half = math.ceil(cols[j] / 4)  # at most a quarter turn of u
            window = np.arange(-half, half + 1) if j > i else np.arange(1, half + 1)
            k2 = centre[:, None] + window[None, :]
            wrapped = np.mod(k2, cols[j])
            winding = np.floor_divide(k2, cols[j])
            a = np.broadcast_to(first[i] + k[:, None], k2.shape)
            b = first[j] + wrapped
            chord = np.linalg.norm(x[b] - x[a], axis=-1)
            local = (chord <= max(reach[i], reach[j]) * (1.0 + 1e-9)) & (
                np.abs(TWO_PI * k2 / cols[j] - TWO_PI * k[:, None] / cols[i]) <= 0.5 * math.pi
            )
            src_list.append(a[local])
            dst_list.append(b[local])
            wind_list.append(winding[local])
    src = np.concatenate(src_list)
    dst = np.concatenate(dst_list)
    wind = np.concatenate(wind_list)
    # Edge length: the chart segment from src to dst, as n_sub normal-section arcs.
    du = TWO_PI * (col_of[dst] + wind * cols[row_of[dst]]) / cols[row_of[dst]] - node_u[src]
    dv = node_v[dst] - node_v[src]
    prev_x, prev_n = x[src], normal[src]
    length = np.zeros(src.size)
    for j in range(1, n_sub + 1):
        if j == n_sub:
            next_x, next_n = x[dst], normal[dst]
        else:
            fraction = j / n_sub
            next_u = node_u[src] + fraction * du
            next_v = node_v[src] + fraction * dv
            next_x, next_n = surface.point(next_u, next_v), surface.normal(next_u, next_v)
        length += _arc_length(next_x - prev_x, next_n - prev_n)
        prev_x, prev_n = next_x, next_n
    # both directions; the reverse edge crosses the opposite winding
    all_src = np.concatenate([src, dst])
    all_dst = np.concatenate([dst, src])
    all_wind = np.concatenate([wind, -wind])
    all_len = np.concatenate([length, length])
    order = np.argsort(all_src, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(all_src, minlength=n_nodes))])
    return {
        "indptr": indptr.astype(np.int64),
        "neighbours": all_dst[order].astype(np.int64),
        "windings": all_wind[order].astype(np.int64),
        "weights": all_len[order].astype(np.float64),
        "node_u": node_u,
        "row_of": row_of,
        "col_of": col_of,
        "cols": cols,
        "first": first,
        "rows_per_cell": rows_per_cell,
        "n_edges": int(src.size),
    }


def _arc_length(offset: FloatArray, normal_change: FloatArray) -> FloatArray:
    """:func:`normal_section_arc` of chords ``offset = X_2 - X_1`` (..., 3) with
    ``normal_change = n_2 - n_1`` (..., 3), (...) metres."""
    chord = np.ascontiguousarray(np.linalg.norm(offset, axis=-1), dtype=np.float64)
    normal_dot = np.ascontiguousarray(np.sum(normal_change * offset, -1), dtype=np.float64)
    out = np.empty(chord.shape)
    arcs_kernel(chord.reshape(-1), normal_dot.reshape(-1), out.reshape(-1))
    return out


@_jit
def normal_section_arc(chord: float, normal_dot: float) -> float:
    """Arc ``2 asin(k c / 2) / k`` (metres) of the normal section through two surface points
    ``chord`` = c apart, with ``normal_dot = (n_2 - n_1) . (x_2 - x_1)`` (``k = |normal_dot| /
    c^2``, the normal curvature along the chord): exact on circles and spheres, the geodesic
    length to ``O(c^4)`` on smooth surfaces. The edge length of the chart tables here and of
    the atlas tables (:mod:`rolling_env.geometry.atlas_geodesic`)."""
    if chord <= 0.0:
        return 0.0
    k = abs(normal_dot) / (chord * chord)
    kc = min(0.5 * k * chord, 1.0)
    if kc <= 1e-8:
        return chord
    return 2.0 * math.asin(kc) / k


@_jit
def arcs_kernel(chord: FloatArray, normal_dot: FloatArray, out: FloatArray) -> None:
    """:func:`normal_section_arc` over arrays (graph edge weights), into ``out``."""
    for k in range(len(chord)):
        out[k] = normal_section_arc(chord[k], normal_dot[k])


def _validate_options(options: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(DEFAULT_OPTIONS))
    if unknown:
        raise GeometryError(
            f"unknown geodesic table option(s) {unknown}; known: {sorted(DEFAULT_OPTIONS)}"
        )
    opts = {**DEFAULT_OPTIONS, **options}
    for name, low in (
        ("n_u", 4),
        ("n_v", 4),
        ("metric_n_u", 4),
        ("metric_n_v", 4),
        ("edge_pieces", 1),
    ):
        value = opts[name]
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise GeometryError(f"{name} must be an integer >= {low}, got {value!r}")
        opts[name] = int(value)
    if opts["n_u"] % 4:
        raise GeometryError(f"n_u must be a multiple of 4, got {opts['n_u']}")
    radius = float(opts["edge_radius"])
    if not (math.isfinite(radius) and 1.5 <= radius <= 12.0):
        raise GeometryError(f"edge_radius must be in [1.5, 12] node spacings, got {radius}")
    opts["edge_radius"] = radius
    nodes = opts["graph_nodes"]
    if isinstance(nodes, bool) or not isinstance(nodes, int | np.integer) or nodes < 64:
        raise GeometryError(f"graph_nodes must be an integer >= 64, got {nodes!r}")
    opts["graph_nodes"] = int(nodes)
    return opts


def build_geodesic_table(surface: FourierSurface, **options: Any) -> GeodesicTable:
    """Tabulate the geodesic distances of X = ``surface.point`` (module docstring, 1-3).

    :param surface: a :class:`~rolling_env.surfaces.FourierSurface` or
        :class:`~rolling_env.geometry.FittedSurface` (``point``, ``normal``,
        ``radius_derivatives``, ``radius``, ``alpha``, ``v_range``).
    :param options: see :data:`DEFAULT_OPTIONS`.
    :raises GeometryError: an unknown or invalid option, or a surface whose graph is not
        connected (degenerate sections).
    """
    opts = _validate_options(options)
    # CPU seconds of this process (wall time on a shared machine mostly measures the others)
    start = time.process_time()
    wall_start = time.perf_counter()
    n_u, n_v = opts["n_u"], opts["n_v"]
    v_min, v_max = (float(x) for x in surface.v_range)
    h_u, h_v = TWO_PI / n_u, (v_max - v_min) / n_v
    metric = metric_grid(surface, opts["metric_n_u"], opts["metric_n_v"])
    graph = _graph(
        surface,
        n_u,
        n_v,
        opts["graph_nodes"],
        opts["edge_radius"],
        opts["edge_pieces"],
    )
    t_graph = time.process_time() - start

    # Coarse nodes are graph nodes: coarse row k = graph row k * rows_per_cell, coarse
    # column i = graph column i * cols / n_u of that row.
    row_of, col_of, cols = graph["row_of"], graph["col_of"], graph["cols"]
    rows_per_cell = graph["rows_per_cell"]
    stride = np.where(row_of % rows_per_cell == 0, cols[row_of] // n_u, 0)  # 0: no coarse node
    is_coarse = (stride > 0) & (col_of % np.maximum(stride, 1) == 0)
    slot = np.where(is_coarse, row_of // rows_per_cell, -1).astype(np.int64)
    col = np.where(is_coarse, col_of // np.maximum(stride, 1), 0).astype(np.int64)
    # Both ways round the section are kept for every pair: on a bent skeleton the way
    # through the inside of the bend can be the long way in u even for small |du|.
    n_off = n_u  # unwrapped column offsets kept: a full turn each way
    n_base = row_of.size
    windings = np.arange(-1, 2)
    cover_u = (graph["node_u"][None, :] + TWO_PI * windings[:, None]).ravel()
    cover_slot = np.tile(slot, 3)
    cover_col = (col[None, :] + n_u * windings[:, None]).ravel()
    coarse = np.flatnonzero(is_coarse)
    sources = coarse[np.lexsort((slot[coarse], col[coarse]))]  # (column, row) order
    out = np.full((sources.size, n_v + 1, 2 * n_off + 1), np.inf)
    _dijkstra_sources(
        graph["indptr"],
        graph["neighbours"]
        - np.repeat(np.arange(n_base), np.diff(graph["indptr"]))
        + n_base * graph["windings"],
        graph["weights"],
        cover_u,
        (sources + n_base).astype(np.int64),
        col[sources],
        cover_slot,
        cover_col,
        (n_off + 1) * h_u,
        out,
    )
    if not np.all(np.isfinite(out)):
        raise GeometryError(
            "the geodesic graph of the surface is not connected (degenerate sections?)"
        )
    distance = out.reshape(n_u, n_v + 1, n_v + 1, 2 * n_off + 1)
    t_solve = time.process_time() - start - t_graph

    params = np.zeros(N_PARAMS)
    params[[P_V_MIN, P_V_MAX, P_N_U, P_N_V, P_OFFSETS, P_H_U, P_H_V]] = [
        v_min,
        v_max,
        n_u,
        n_v,
        n_off,
        h_u,
        h_v,
    ]
    params[[P_METRIC_N_U, P_METRIC_N_V]] = opts["metric_n_u"], opts["metric_n_v"]
    params[P_METRIC_H_U] = TWO_PI / opts["metric_n_u"]
    params[P_METRIC_H_V] = (v_max - v_min) / opts["metric_n_v"]
    rho = _relative_residual(distance, metric, params)
    info = {
        "seconds": time.process_time() - start,
        "wall_seconds": time.perf_counter() - wall_start,
        "seconds_graph": t_graph,
        "seconds_dijkstra": t_solve,
        "graph_nodes": float(graph["node_u"].size),
        "graph_edges": float(graph["n_edges"]),
    }
    return GeodesicTable(rho.astype(np.float32), metric, params, info)


def _relative_residual(distance: FloatArray, metric: FloatArray, params: FloatArray) -> FloatArray:
    """``rho = D^2 / Q - 1`` per coarse node pair (0 on the diagonal), symmetrised."""
    n_u, n_v1, _, n_o = distance.shape
    n_off = (n_o - 1) // 2
    h_u, h_v, v_min = params[P_H_U], params[P_H_V], params[P_V_MIN]
    col = np.arange(n_u)[:, None, None, None]
    row = np.arange(n_v1)[None, :, None, None]
    row2 = np.arange(n_v1)[None, None, :, None]
    off = np.arange(-n_off, n_off + 1)[None, None, None, :]
    du = off * h_u + 0.0 * (col + row + row2)
    dv = (row2 - row) * h_v + 0.0 * du
    shape = np.broadcast_shapes(du.shape, dv.shape)
    u_start = np.broadcast_to(col * h_u, shape).ravel()
    v_start = np.broadcast_to(v_min + row * h_v, shape).ravel()
    q_flat = np.empty(u_start.size)
    _chart_segments_squared(metric, params, u_start, v_start, du.ravel(), dv.ravel(), q_flat)
    q = q_flat.reshape(shape)
    diagonal = (off == 0) & (row == row2)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(diagonal | (q <= 0.0), 0.0, distance**2 / q - 1.0)
    if not np.all(np.isfinite(rho)):
        raise GeometryError("the geodesic table is not finite (degenerate sections?)")
    # Symmetrise: rho(i, k -> i + o, k') and rho(i + o, k' -> i, k) are the same pair.
    swapped = rho[np.mod(col + off, n_u), row2, row, n_off - off]
    return 0.5 * (rho + swapped)


@_jit
def _chart_segments_squared(
    metric: FloatArray,
    params: FloatArray,
    u: FloatArray,
    v: FloatArray,
    du: FloatArray,
    dv: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`chart_segment_squared` over 1-D arrays, into ``out``."""
    for n in range(out.shape[0]):
        out[n] = chart_segment_squared(metric, params, u[n], v[n], du[n], dv[n])


def chart_mesh(
    surface: EmbeddedSurfaceLike, n_u: int, n_v: int
) -> tuple[FloatArray, NDArray[np.int32], FloatArray, FloatArray]:
    """Triangulation of X on an n_v x n_u chart grid (u periodic, v over the whole range).

    For reference solvers (exact polyhedral geodesics in the tests and the benchmark).

    :return: ``points`` (n_v n_u, 3) metres, vertex ``i n_u + j`` at ``(u[j], v[i])``;
        ``faces`` (2 (n_v - 1) n_u, 3); the grid angles ``u`` (n_u,) and ``v`` (n_v,).
    """
    u = np.linspace(0.0, TWO_PI, n_u, endpoint=False)
    v_min, v_max = surface.v_range
    v = np.linspace(v_min, v_max, n_v)
    points = surface.point(u[None, :], v[:, None]).reshape(-1, 3)
    index = np.arange(n_v * n_u).reshape(n_v, n_u)
    right = np.roll(index, -1, axis=1)
    a, b, c, d = index[:-1], right[:-1], index[1:], right[1:]
    faces = np.concatenate(
        [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    )
    return points, faces.astype(np.int32), u, v


# ---------------------------------------------------------------------- numpy entry point
def _plain(value: float) -> str:
    return f"{float(value):.6g}"


def geodesic_distance(
    table: GeodesicTable, u1: ArrayLike, v1: ArrayLike, u2: ArrayLike, v2: ArrayLike
) -> FloatArray:
    """Geodesic distance on X (metres) between (u1, v1) and (u2, v2), broadcasting.

    :param table: from :func:`build_geodesic_table` (or :func:`surface_geodesic_table`).
    :param u1, u2: polar angles (radians, any real value: periodic).
    :param v1, v2: skeleton parameters (radians) within ``table.v_range``.
    :raises GeodesicDomainError: a non-finite input or a v outside the valid range.
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (u1, v1, u2, v2)))
    shape = arrays[0].shape
    flat = [np.ascontiguousarray(a).ravel() for a in arrays]
    for name, a in zip(("u1", "v1", "u2", "v2"), flat, strict=True):
        bad = ~np.isfinite(a)
        if np.any(bad):
            raise GeodesicDomainError(
                f"{name} must be finite, got {_plain(a[np.argmax(bad)])} at index "
                f"{int(np.argmax(bad))}"
            )
    v_min, v_max = table.v_range
    for name, a in (("v1", flat[1]), ("v2", flat[3])):
        bad = (a < v_min) | (a > v_max)
        if np.any(bad):
            raise GeodesicDomainError(
                f"{name} = {_plain(a[np.argmax(bad)])} is outside the surface's v range "
                f"[{_plain(v_min)}, {_plain(v_max)}]"
            )
    flat_u1, flat_v1, flat_u2, flat_v2 = flat
    out = np.empty(flat_u1.size)
    geodesic_distances_kernel(
        table.rho, table.metric, table.params, flat_u1, flat_v1, flat_u2, flat_v2, out
    )
    return out.reshape(shape)


# ---------------------------------------------------------------------- cached with the surface
TABLE_NAME = "geodesic"


class _AttachedArraysSurface(Protocol):
    """A surface that stores arrays with itself and saves them (FittedSurface)."""

    def attach_arrays(self, name: str, arrays: dict[str, np.ndarray]) -> None: ...

    def save(self, path: str | os.PathLike[str]) -> Path: ...


# surface -> (options key, table) for surfaces that cannot carry attached arrays
_MEMO: weakref.WeakKeyDictionary[Any, tuple[str, GeodesicTable]] = weakref.WeakKeyDictionary()


def surface_geodesic_table(surface: FourierSurface, **options: Any) -> GeodesicTable:
    """The surface's geodesic table: stored with a FittedSurface, built on first use.

    For a :class:`~rolling_env.geometry.FittedSurface` the table's arrays travel with the
    surface (:meth:`~rolling_env.geometry.FittedSurface.attach_arrays`): a surface loaded
    from the fit cache with a table returns it without rebuilding, and a table built here is
    written back into the surface's cache entry (``surface.path``), so later processes load
    it. Other surfaces keep the table in memory for the life of the surface object.
    """
    opts = _validate_options(options)
    options_key = repr(sorted(opts.items()))
    stored = _stored_table(surface, options_key)
    if stored is not None:
        return stored
    table = build_geodesic_table(surface, **opts)
    attached = getattr(surface, "attached_arrays", None)
    if attached is not None:
        # cast: the getattr check above is the duck-typed "carries attached arrays"
        # capability (FittedSurface), which the FourierSurface type cannot express.
        cast(_AttachedArraysSurface, surface).attach_arrays(
            TABLE_NAME, {**table.arrays(), "options": np.array(options_key)}
        )
        path = getattr(surface, "path", None)
        if path is not None:
            with contextlib.suppress(OSError):  # a read-only cache must not fail the build
                cast(_AttachedArraysSurface, surface).save(path)
    else:
        _MEMO[surface] = (options_key, table)
    return table


def _stored_table(surface: FourierSurface, options_key: str) -> GeodesicTable | None:
    """The table of ``surface`` with ``options_key`` already attached or memoised, or None."""
    attached = getattr(surface, "attached_arrays", None)
    if attached is not None:
        stored = attached(TABLE_NAME)
        if stored is not None and str(stored.get("options")) == options_key:
            try:
                return GeodesicTable.from_arrays(stored)
            except (GeometryError, KeyError):
                pass  # stale: rebuilt by the caller
    memo = _MEMO.get(surface)
    if memo is not None and memo[0] == options_key:
        return memo[1]
    return None


PROGRESS_MIN_TABLES = 3
""":func:`surface_geodesic_tables` shows its progress from this many tables to build on."""


def surface_geodesic_tables(
    surfaces: Sequence[FourierSurface], **options: Any
) -> list[GeodesicTable]:
    """:func:`surface_geodesic_table` of each surface (a multi-object env's bank).

    With :data:`PROGRESS_MIN_TABLES` or more tables to build (about a second each), says so
    in one line on stderr first and shows a progress bar (on a terminal), so that a first
    ``gym.make("RollingContact-Random-v1")`` is not silent; tables already stored with
    their surfaces load without a word.
    """
    opts = _validate_options(options)
    options_key = repr(sorted(opts.items()))
    missing = [s for s in surfaces if _stored_table(s, options_key) is None]
    if len(missing) < PROGRESS_MIN_TABLES:
        return [surface_geodesic_table(s, **opts) for s in surfaces]
    from tqdm.auto import tqdm

    print(
        f"rolling_env: building the geodesic tables of {len(missing)} surfaces (about 1 s "
        f"each on one core, {min(len(missing), os.cpu_count() or 1)} at a time; stored with "
        "the fitted surfaces, so only once)",
        file=sys.stderr,
        flush=True,
    )
    # One thread per core: the Dijkstra kernel releases the GIL (nogil), and each table is
    # built from its own surface alone, so the tables are the same in any order.
    workers = min(len(missing), os.cpu_count() or 1)
    with (
        tqdm(total=len(missing), desc="geodesic tables", unit="table", disable=None) as bar,
        ThreadPoolExecutor(max_workers=workers) as pool,
    ):
        for future in as_completed(
            [pool.submit(surface_geodesic_table, surface, **opts) for surface in missing]
        ):
            future.result()  # a build error surfaces here, named as in a serial build
            bar.update()
    return [surface_geodesic_table(s, **opts) for s in surfaces]
