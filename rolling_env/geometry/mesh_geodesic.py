"""Geodesic distances and the log map on a triangle mesh of a surface (potpourri3d, pygeodesic).

The building block for geodesics on any triangulated surface (a chart grid of a fitted
surface today; the triangulated atlas of a closed surface next): a :class:`TriangleMesh`
(vertices, faces), surface points on it as (face, barycentric) pairs (:class:`SurfacePoints`),
and a locator from chart coordinates to surface points (:class:`ChartGridLocator` for the grid
of :func:`~rolling_env.geometry.geodesic.chart_mesh`).

Points that are not vertices are inserted into the mesh as vertices first
(:func:`insert_sites`: the face that holds a point is split in three), so distances between
them are those of the solver between vertices, with nothing interpolated:

- ``method="exact"``: exact polyhedral geodesics (MMP, pygeodesic), the reference;
- ``method="heat"``: the heat method (potpourri3d, Crane et al. 2013): one sparse
  factorisation per mesh, then two back-substitutions per source; approximate (its error on
  the built-in objects is in benchmarks/results/mesh_geodesic.md).

:func:`log_map` is potpourri3d's log map (``MeshVectorHeatSolver.compute_log_map``, strategy
``"AffineLocal"``): for every target, the tangent vector at the source whose exponential
reaches it (length = geodesic distance inside the injectivity radius), returned in 3-D
(metres). The env ids' distances do not use this module (they use the tables
of :mod:`rolling_env.geometry.geodesic`, unchanged for v0/v1). Nothing here imports
Gymnasium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env._optional import require
from rolling_env.errors import MeshError
from rolling_env.geometry.geodesic import chart_mesh
from rolling_env.surfaces import EmbeddedSurfaceLike

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Method = Literal["exact", "heat"]
METHODS = ("exact", "heat")

SITE_TOLERANCE = 1e-3
"""A point whose barycentric coordinate in its face exceeds ``1 - SITE_TOLERANCE`` is that
vertex; one closer than this to an edge is moved into the face to this distance (in
barycentric units: at most 1e-3 of the face's size), so no inserted triangle is a sliver."""


def _finite_array(value: ArrayLike, name: str, dtype: Any, ndim: int) -> NDArray[Any]:
    """``value`` as a finite C-contiguous array of ``dtype`` (float64 or int64), shape (N, 3)
    for ``ndim = 2`` or (N,), else :class:`MeshError` naming ``name`` and the problem."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:  # strings, ragged lists
        raise MeshError(f"{name} must be an array of numbers ({exc})") from None
    if array.ndim != ndim or (ndim == 2 and array.shape[1] != 3):
        raise MeshError(
            f"{name} must have shape {'(N, 3)' if ndim == 2 else '(N,)'}, got {array.shape}"
        )
    if not np.isfinite(array).all():
        raise MeshError(f"{name} must be finite, got {array[~np.isfinite(array)].flat[0]}")
    if np.dtype(dtype).kind == "i":
        if np.any(array != np.round(array)):
            raise MeshError(f"{name} must be whole numbers (indices)")
        return np.ascontiguousarray(array, dtype=np.int64)
    return np.ascontiguousarray(array)


@dataclass(frozen=True)
class TriangleMesh:
    """A triangle mesh.

    :param vertices: shape (V, 3), metres.
    :param faces: shape (F, 3), vertex indices, counter-clockwise seen from outside.
    :raises MeshError: wrong shapes, non-finite vertices, indices out of range, a face that
        repeats a vertex or has zero area.
    """

    vertices: FloatArray
    faces: IntArray

    def __post_init__(self) -> None:
        vertices = _finite_array(self.vertices, "vertices", np.float64, 2)
        faces = _finite_array(self.faces, "faces", np.int64, 2)
        if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
            bad = faces[(faces < 0) | (faces >= len(vertices))][0]
            raise MeshError(f"face index {bad} is outside the {len(vertices)} vertices")
        area = self.face_areas(vertices, faces)
        if not faces.size or area.min() <= 0.0:
            where = int(np.argmin(area)) if faces.size else -1
            raise MeshError(f"face {where} is degenerate (zero area) or the mesh has no face")
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)

    @staticmethod
    def face_areas(vertices: FloatArray, faces: IntArray) -> FloatArray:
        """Areas (m^2) of the faces, shape (F,)."""
        a, b, c = (vertices[faces[:, k]] for k in range(3))
        return np.asarray(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1), np.float64)

    def position(self, points: SurfacePoints) -> FloatArray:
        """The 3-D positions (N, 3) of surface points, metres."""
        points.check(len(self.faces))
        corners = self.vertices[self.faces[points.face]]  # (N, 3 corners, 3)
        return np.asarray(np.einsum("nk,nkd->nd", points.barycentric, corners), np.float64)


@dataclass(frozen=True)
class SurfacePoints:
    """Points on a mesh: a face each and barycentric coordinates in it.

    :param face: shape (N,), face indices.
    :param barycentric: shape (N, 3), non-negative, rows summing to 1 (weights of the face's
        three vertices in order).
    """

    face: IntArray
    barycentric: FloatArray

    def __post_init__(self) -> None:
        face = _finite_array(np.atleast_1d(self.face), "face", np.int64, 1)
        bary = _finite_array(np.atleast_2d(self.barycentric), "barycentric", np.float64, 2)
        if len(face) != len(bary):
            raise MeshError(f"{len(face)} faces but {len(bary)} barycentric rows")
        worst = np.abs(bary.sum(axis=1) - 1.0).max(initial=0.0)
        if bary.min(initial=0.0) < -1e-9 or worst > 1e-9:
            raise MeshError(
                f"barycentric coordinates must be >= 0 and sum to 1 per row, got min "
                f"{bary.min():.6g} and a row sum off by {worst:.3g}"
            )
        object.__setattr__(self, "face", face)
        object.__setattr__(self, "barycentric", np.clip(bary, 0.0, 1.0))

    def __len__(self) -> int:
        return len(self.face)

    def check(self, n_faces: int) -> None:
        """:raises MeshError: a face index outside ``0..n_faces - 1``."""
        bad = (self.face < 0) | (self.face >= n_faces)
        if bad.any():
            raise MeshError(f"face {self.face[bad][0]} is outside the mesh's {n_faces} faces")


@dataclass(frozen=True)
class ChartGridLocator:
    """Chart coordinates (u periodic, v) -> surface points of the chart-grid mesh.

    The mesh is :func:`~rolling_env.geometry.geodesic.chart_mesh`'s (vertex ``i n_u + j`` at
    ``(u_j, v_i)``; cell ``(i, j)`` split along its diagonal into faces ``[a, b, d]`` and
    ``[a, d, c]``); a chart point maps to the point of its triangle with the same affine
    chart coordinates.

    :param n_u: vertices per row (u step ``2 pi / n_u``).
    :param n_v: rows, from ``v_range[0]`` to ``v_range[1]``.
    :param v_range: (v_min, v_max), radians.
    """

    n_u: int
    n_v: int
    v_range: tuple[float, float]

    def locate(self, u: ArrayLike, v: ArrayLike) -> SurfacePoints:
        """The surface points of chart points (broadcast, flattened).

        :raises MeshError: a non-finite coordinate or a v outside ``v_range``.
        """
        u_arr, v_arr = (np.ravel(a).astype(np.float64) for a in np.broadcast_arrays(u, v))
        v_min, v_max = self.v_range
        if not (np.isfinite(u_arr).all() and np.isfinite(v_arr).all()):
            raise MeshError("chart coordinates must be finite")
        if np.any((v_arr < v_min) | (v_arr > v_max)):
            bad = v_arr[(v_arr < v_min) | (v_arr > v_max)][0]
            raise MeshError(
                f"v = {bad:.6g} is outside the mesh's v range [{v_min:.6g}, {v_max:.6g}]"
            )
        s = np.mod(u_arr, 2.0 * math.pi) * (self.n_u / (2.0 * math.pi))
        t = (v_arr - v_min) * ((self.n_v - 1) / (v_max - v_min))
        j = np.minimum(np.floor(s).astype(np.int64), self.n_u - 1)
        i = np.minimum(np.floor(t).astype(np.int64), self.n_v - 2)
        fu, fv = s - j, t - i
        cell = i * self.n_u + j
        lower = fu >= fv  # face [a, b, d]; else [a, d, c] in the second block
        face = np.where(lower, cell, cell + (self.n_v - 1) * self.n_u)
        bary = np.where(
            lower[:, None],
            np.stack([1.0 - fu, fu - fv, fv], axis=1),
            np.stack([1.0 - fv, fu, fv - fu], axis=1),
        )
        return SurfacePoints(face, np.clip(bary, 0.0, 1.0))


def chart_grid_mesh(
    surface: EmbeddedSurfaceLike, n_u: int, n_v: int
) -> tuple[TriangleMesh, ChartGridLocator]:
    """The chart-grid triangulation of ``surface`` (an open tube) and its locator.

    :param n_u: vertices per row; :param n_v: rows over the whole ``v_range``.
    """
    if not (isinstance(n_u, int) and isinstance(n_v, int) and n_u >= 3 and n_v >= 2):
        raise MeshError(f"a chart grid needs integers n_u >= 3 and n_v >= 2, got {n_u!r} x {n_v!r}")
    points, faces, _, _ = chart_mesh(surface, n_u, n_v)
    v_range = (float(surface.v_range[0]), float(surface.v_range[1]))
    return TriangleMesh(points, faces.astype(np.int64)), ChartGridLocator(n_u, n_v, v_range)


# ---------------------------------------------------------------------- sites
def _barycentric(triangle: FloatArray, point: FloatArray) -> FloatArray:
    """Barycentric coordinates (3,) of the projection of ``point`` on a triangle's plane."""
    a, b, c = triangle
    e0, e1, p = b - a, c - a, point - a
    d00, d01, d11 = e0 @ e0, e0 @ e1, e1 @ e1
    d20, d21 = p @ e0, p @ e1
    denominator = d00 * d11 - d01 * d01
    w1 = (d11 * d20 - d01 * d21) / denominator
    w2 = (d00 * d21 - d01 * d20) / denominator
    return np.array([1.0 - w1 - w2, w1, w2])


def insert_sites(mesh: TriangleMesh, points: SurfacePoints) -> tuple[TriangleMesh, IntArray]:
    """``mesh`` with each point made a vertex, and the vertex index of each point.

    A point at (within :data:`SITE_TOLERANCE` of) a vertex is that vertex; any other point
    splits the face that holds it (after the earlier points' splits) into three. The original
    vertices keep their indices (new ones are appended) and the surface is unchanged as a
    set, so distances between original vertices do not change.

    :return: the refined mesh and the site vertex of each point, shape (N,).
    """
    points.check(len(mesh.faces))
    vertices = list(mesh.vertices)
    faces = [list(f) for f in mesh.faces]
    children: dict[int, list[int]] = {}  # original face -> its current pieces
    sites = np.empty(len(points), np.int64)
    for n, (origin, position) in enumerate(zip(points.face, mesh.position(points), strict=True)):
        pieces = children.setdefault(int(origin), [int(origin)])
        weights = [
            _barycentric(np.array([vertices[k] for k in faces[f]]), position) for f in pieces
        ]
        best = int(np.argmax([w.min() for w in weights]))
        face, w = pieces[best], np.clip(weights[best], 0.0, None)
        w = w / w.sum()
        if w.max() > 1.0 - SITE_TOLERANCE:
            sites[n] = faces[face][int(np.argmax(w))]
            continue
        w = np.maximum(w, SITE_TOLERANCE)
        a, b, c = faces[face]
        new = len(vertices)
        vertices.append((w / w.sum()) @ np.array([vertices[a], vertices[b], vertices[c]]))
        faces[face] = [a, b, new]
        faces.extend([[b, c, new], [c, a, new]])
        pieces.extend([len(faces) - 2, len(faces) - 1])
        sites[n] = new
    return TriangleMesh(np.array(vertices), np.array(faces, np.int64)), sites


# ---------------------------------------------------------------------- solvers
LOG_MAP_STRATEGY = "AffineLocal"
"""potpourri3d's log-map strategy (its default in 1.4), named so a new default cannot change
:func:`log_map`."""


class MeshGeodesics:
    """Geodesic distances from vertices of one mesh, with the solver built once.

    :param mesh: the triangle mesh (insert non-vertex points first: :func:`insert_sites`).
    :param method: ``"exact"`` (MMP, pygeodesic) or ``"heat"`` (potpourri3d heat method).
    :param t_coef: the heat method's time step factor (potpourri3d's ``t_coef``; 1 = h^2).
    """

    def __init__(self, mesh: TriangleMesh, method: Method = "heat", t_coef: float = 1.0) -> None:
        if method not in METHODS:
            raise MeshError(f"method must be one of {METHODS}, got {method!r}")
        if not (math.isfinite(t_coef) and t_coef > 0):
            raise MeshError(f"t_coef must be a positive number, got {t_coef!r}")
        self.mesh, self.method = mesh, method
        if method == "exact":
            geodesic = require("pygeodesic.geodesic", "exact mesh geodesics")
            self._exact = geodesic.PyGeodesicAlgorithmExact(mesh.vertices, mesh.faces)
        else:
            pp3d = require("potpourri3d", "heat-method mesh geodesics")
            self._heat = pp3d.MeshHeatMethodDistanceSolver(mesh.vertices, mesh.faces, t_coef)

    def distances(self, source: int) -> FloatArray:
        """Geodesic distance (metres) from vertex ``source`` to every vertex, shape (V,)."""
        if not 0 <= int(source) < len(self.mesh.vertices):
            raise MeshError(
                f"source vertex {source} is outside the {len(self.mesh.vertices)} vertices"
            )
        if self.method == "exact":
            distance, _ = self._exact.geodesicDistances(np.array([int(source)]), None)
        else:
            distance = self._heat.compute_distance(int(source))
        return np.asarray(distance, np.float64)


def distances(
    mesh: TriangleMesh,
    sources: SurfacePoints,
    targets: SurfacePoints,
    method: Method = "heat",
) -> FloatArray:
    """Geodesic distances (metres) between surface points, shape (len(sources), len(targets)).

    Sources and targets are inserted into the mesh (:func:`insert_sites`) and the solver is
    built once on the refined mesh.
    """
    refined, sites = insert_sites(mesh, _concatenate(sources, targets))
    solver = MeshGeodesics(refined, method)
    source_sites, target_sites = sites[: len(sources)], sites[len(sources) :]
    return np.stack([solver.distances(s)[target_sites] for s in source_sites])


def log_map(mesh: TriangleMesh, source: SurfacePoints, targets: SurfacePoints) -> FloatArray:
    """The log map at one surface point: tangent vectors (metres, 3-D) to each target.

    ``exp_source(result[k])`` reaches ``targets[k]`` along a geodesic and ``|result[k]|`` is
    its length (potpourri3d's ``"AffineLocal"`` strategy; a distance only inside the
    injectivity radius: beyond the cut locus it is shorter).

    :return: shape (len(targets), 3), in the tangent plane at the source.
    """
    if len(source) != 1:
        raise MeshError(f"log_map takes one source point, got {len(source)}")
    pp3d = require("potpourri3d", "the log map")
    refined, sites = insert_sites(mesh, _concatenate(source, targets))
    solver = pp3d.MeshVectorHeatSolver(refined.vertices, refined.faces)
    coordinates = solver.compute_log_map(int(sites[0]), LOG_MAP_STRATEGY)[sites[1:]]  # (T, 2)
    basis_x, basis_y, _ = solver.get_tangent_frames()
    frame = np.stack([basis_x[sites[0]], basis_y[sites[0]]])  # (2, 3)
    return np.asarray(coordinates @ frame, np.float64)


def _concatenate(first: SurfacePoints, second: SurfacePoints) -> SurfacePoints:
    return SurfacePoints(
        np.concatenate([first.face, second.face]),
        np.concatenate([first.barycentric, second.barycentric]),
    )
