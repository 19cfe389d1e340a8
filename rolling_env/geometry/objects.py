"""Procedural built-in objects (carrot, banana, egg) with exact ground truth.

The paper's scans are not available offline, so each built-in object is a tube around a
planar centreline ``c(s)`` (arc length ``s`` in metres) with a cross-section radius
``r(s, theta)`` in the centreline's rotation-minimising frame::

    p(s, theta) = c(s) + r(s, theta) * (cos(theta) N(s) + sin(theta) B(s))

The radius vanishes at both ends, so the tube closes into a watertight surface. Points are
sampled from the exact surface with scan artefacts: isotropic Gaussian sensor noise,
view-dependent (non-uniform) density, a few outliers and, optionally, a missing patch as
left by a single-view capture. Everything is seeded and deterministic; lengths are metres.

The ground truth (:class:`GroundTruth`) gives the exact centreline (for skeleton accuracy),
a fine triangle mesh of the exact surface and point-to-surface distances.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import GeometryError, UnknownObjectError

FloatArray = NDArray[np.float64]

BUILTIN_NAMES: tuple[str, ...] = ("carrot", "banana", "egg")

# Direction the simulated single-view sensor looks from (unit vector, object frame).
_VIEW_DIRECTION = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


@dataclass(frozen=True)
class TubeShape:
    """A tube of length ``length`` around a planar arc of radius ``bend_radius``.

    :param name: object name.
    :param length: centreline arc length L (metres).
    :param bend_radius: radius of curvature of the centreline (metres); ``inf`` = straight.
    :param radius: ``radius(s, theta) -> r`` (metres), vectorised, zero at ``s = 0, L``.
    """

    name: str
    length: float
    bend_radius: float
    radius: Callable[[FloatArray, FloatArray], FloatArray]

    def centreline(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Centre ``c``, tangent ``T``, normal ``N`` and binormal ``B`` at arc lengths ``s``.

        The arc lies in the x-y plane, centred so that the chord midpoint is at the origin
        and the chord is along x. Returns four arrays of shape (..., 3).
        """
        s = np.asarray(s, dtype=np.float64)
        half = 0.5 * self.length
        if np.isinf(self.bend_radius):
            c = np.stack([s - half, np.zeros_like(s), np.zeros_like(s)], axis=-1)
            t = np.broadcast_to([1.0, 0.0, 0.0], c.shape).copy()
            n = np.broadcast_to([0.0, 1.0, 0.0], c.shape).copy()
        else:
            rc = self.bend_radius
            phi = (s - half) / rc
            sagitta_offset = rc * (1.0 - np.cos(half / rc)) * (2.0 / 3.0)
            c = np.stack(
                [rc * np.sin(phi), rc * (1.0 - np.cos(phi)) - sagitta_offset, np.zeros_like(s)],
                axis=-1,
            )
            t = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(s)], axis=-1)
            n = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(s)], axis=-1)
        b = np.broadcast_to([0.0, 0.0, 1.0], c.shape).copy()
        return c, t, n, b

    def surface(self, s: FloatArray, theta: FloatArray) -> FloatArray:
        """Exact surface points ``p(s, theta)`` of shape (..., 3) (metres)."""
        s, theta = np.broadcast_arrays(np.asarray(s, np.float64), np.asarray(theta, np.float64))
        c, _, n, b = self.centreline(s)
        r = self.radius(s, theta)[..., None]
        return c + r * (np.cos(theta)[..., None] * n + np.sin(theta)[..., None] * b)

    def grid_mesh(
        self, n_s: int = 400, n_theta: int = 256
    ) -> tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray]:
        """Triangle mesh of the exact surface on an (s, theta) grid, wound outward.

        :return: vertices (V, 3), triangles (F, 3), and the grid parameters s (V,), theta (V,).
        """
        # Cosine spacing in s concentrates rows at the closed ends, where the radius varies fast.
        s = 0.5 * self.length * (1.0 - np.cos(np.linspace(0.0, np.pi, n_s)))
        theta = np.linspace(0.0, 2.0 * np.pi, n_theta, endpoint=False)
        ss, tt = np.meshgrid(s, theta, indexing="ij")
        vertices = self.surface(ss, tt).reshape(-1, 3)
        i, j = np.meshgrid(np.arange(n_s - 1), np.arange(n_theta), indexing="ij")
        j1 = (j + 1) % n_theta
        v00, v01 = i * n_theta + j, i * n_theta + j1
        v10, v11 = (i + 1) * n_theta + j, (i + 1) * n_theta + j1
        triangles = np.concatenate(
            [
                np.stack([v00, v11, v10], -1).reshape(-1, 3),
                np.stack([v00, v01, v11], -1).reshape(-1, 3),
            ]
        )
        return vertices, triangles.astype(np.int64), ss.ravel(), tt.ravel()


def _carrot_radius(s: FloatArray, theta: FloatArray) -> FloatArray:
    length, r_max, crown = 0.17, 0.0135, 0.012
    x = np.clip(s / length, 0.0, 1.0)
    cap = np.clip(s / crown, 0.0, 1.0)
    profile = r_max * np.sqrt(np.clip(1.0 - (1.0 - cap) ** 2, 0.0, None)) * (1.0 - x) ** 0.9
    # Slightly oval section, shallow longitudinal ridges and transverse growth rings.
    shape = (
        1.0
        + 0.035 * np.cos(2.0 * theta + 0.4)
        + 0.012 * np.cos(5.0 * theta + 1.0 + 6.0 * x)
        + 0.008 * np.sin(3.0 * theta)
        + 0.012 * np.sin(2.0 * np.pi * s / 0.011)
    )
    return profile * shape


def _banana_radius(s: FloatArray, theta: FloatArray) -> FloatArray:
    length, r_max = 0.19, 0.0175
    x = np.clip(s / length, 0.0, 1.0)
    warped = x**0.85  # the stem end (s = L) tapers more slowly than the blossom end
    profile = r_max * np.sin(np.pi * warped) ** 0.55
    # Rounded-pentagonal section, slightly flattened towards the inside of the curve.
    shape = 1.0 + 0.035 * np.cos(5.0 * theta) - 0.04 * np.cos(theta) + 0.03 * np.cos(2.0 * theta)
    return profile * shape


def _egg_radius(s: FloatArray, theta: FloatArray) -> FloatArray:
    # Hügelschäffer's egg curve (Narushin, Romanov & Griffin 2021, Eq. 1):
    # y = B/2 sqrt((L^2 - 4x^2) / (L^2 + 8 w x + 4 w^2)), x in [-L/2, L/2].
    length, breadth, shift = 0.057, 0.043, 0.0028
    x = np.clip(s - 0.5 * length, -0.5 * length, 0.5 * length)
    ratio = (length**2 - 4.0 * x**2) / (length**2 + 8.0 * shift * x + 4.0 * shift**2)
    return 0.5 * breadth * np.sqrt(np.clip(ratio, 0.0, None)) + 0.0 * theta


SHAPES: dict[str, TubeShape] = {
    "carrot": TubeShape("carrot", 0.17, 0.5, _carrot_radius),
    "banana": TubeShape("banana", 0.19, 0.13, _banana_radius),
    "egg": TubeShape("egg", 0.057, np.inf, _egg_radius),
}


@dataclass
class GroundTruth:
    """Exact geometry of a built-in object, for measuring errors in metres."""

    shape: TubeShape
    _mesh: tuple[FloatArray, NDArray[np.int64]] | None = field(default=None, repr=False)

    @property
    def length(self) -> float:
        """Centreline (true skeleton) arc length in metres."""
        return self.shape.length

    def axis(self, n: int = 200) -> FloatArray:
        """``n`` points on the exact centreline, shape (n, 3), from ``s = 0`` to ``s = L``."""
        return self.shape.centreline(np.linspace(0.0, self.shape.length, n))[0]

    def surface(self, s: FloatArray, theta: FloatArray) -> FloatArray:
        """Exact surface point(s) at arc length ``s`` and section angle ``theta``."""
        return self.shape.surface(s, theta)

    def mesh(self) -> tuple[FloatArray, NDArray[np.int64]]:
        """Fine triangle mesh (vertices (V, 3), triangles (F, 3)) of the exact surface.

        The 400 x 256 grid deviates from the exact surface by a few micrometres at most.
        """
        if self._mesh is None:
            vertices, triangles, _, _ = self.shape.grid_mesh()
            self._mesh = (vertices, triangles)
        return self._mesh

    def distance(self, points: FloatArray) -> FloatArray:
        """Unsigned distance (metres) from ``points`` (..., 3) to the exact surface."""
        vertices, triangles = self.mesh()
        return mesh_distance(points, vertices, triangles)


def mesh_distance(
    points: FloatArray, vertices: FloatArray, triangles: NDArray[np.int64]
) -> FloatArray:
    """Unsigned distance (metres) from ``points`` (..., 3) to a triangle mesh.

    Exact point-to-triangle distance through open3d's ``RaycastingScene``; without open3d,
    the distance to a dense area-weighted sample of the mesh (an upper bound).
    """
    points = np.asarray(points, dtype=np.float64)
    shape = points.shape[:-1]
    flat = points.reshape(-1, 3)
    try:
        from rolling_env._optional import require_open3d

        o3d = require_open3d("exact point-to-mesh distance")
    except ImportError:
        from scipy.spatial import cKDTree

        dense = sample_mesh(vertices, triangles, 400_000, np.random.default_rng(0))
        return cKDTree(dense).query(flat)[0].reshape(shape)
    # float32 queries lose ~1e-8 m, far below the errors being measured.
    centre = vertices.mean(axis=0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(vertices - centre, np.float32)),
        o3d.core.Tensor(np.asarray(triangles, np.uint32)),
    )
    dist = scene.compute_distance(o3d.core.Tensor(np.asarray(flat - centre, np.float32)))
    return dist.numpy().astype(np.float64).reshape(shape)


def sample_mesh(
    vertices: FloatArray,
    triangles: NDArray[np.int64],
    n: int,
    rng: np.random.Generator,
    weights: FloatArray | None = None,
) -> FloatArray:
    """``n`` points sampled on a triangle mesh with probability ∝ area (× ``weights`` per face).

    :return: shape (n, 3).
    """
    tri = vertices[triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    prob = area if weights is None else area * weights
    if not np.any(prob > 0):
        raise GeometryError("the mesh has no triangle of positive area to sample from")
    face = rng.choice(len(triangles), size=n, p=prob / prob.sum())
    r1, r2 = rng.random(n), rng.random(n)
    root = np.sqrt(r1)
    w0, w1, w2 = 1.0 - root, root * (1.0 - r2), root * r2
    t = tri[face]
    return w0[:, None] * t[:, 0] + w1[:, None] * t[:, 1] + w2[:, None] * t[:, 2]


@dataclass(frozen=True)
class BuiltinObject:
    """A sampled built-in object: the scan-like ``points`` and the exact ``truth``."""

    name: str
    points: FloatArray
    truth: GroundTruth
    seed: int
    noise: float


def builtin_object(
    name: str,
    seed: int = 0,
    n_points: int = 20_000,
    noise: float = 0.0005,
    outlier_fraction: float = 0.003,
    density_contrast: float = 3.0,
    missing_patch: bool = False,
) -> BuiltinObject:
    """Sample a built-in object as a simulated scan.

    :param name: ``"carrot"``, ``"banana"`` or ``"egg"``.
    :param seed: random seed; equal arguments give identical points.
    :param n_points: number of surface samples before outliers are added.
    :param noise: standard deviation of the isotropic Gaussian sensor noise (metres).
    :param outlier_fraction: fraction of extra points drawn uniformly in the enlarged
        bounding box.
    :param density_contrast: ratio of the highest to the lowest point density (surfaces
        facing the simulated sensor are sampled more densely); 1 gives uniform density.
    :param missing_patch: remove a patch of surface (about 35 degrees half-angle around one
        normal direction over the middle of the object), as left by a single-view capture.
    :return: the :class:`BuiltinObject`; ``points`` has shape (M, 3) in metres.
    """
    key = str(name).lower()
    if key not in SHAPES:
        raise UnknownObjectError(
            f"unknown built-in object {name!r}; choose one of {', '.join(BUILTIN_NAMES)}"
        )
    shape = SHAPES[key]
    points = sample_shape(
        shape, seed, n_points, noise, outlier_fraction, density_contrast, missing_patch
    )
    return BuiltinObject(key, points, GroundTruth(shape), seed, noise)


def sample_shape(
    shape: TubeShape,
    seed: int = 0,
    n_points: int = 20_000,
    noise: float = 0.0005,
    outlier_fraction: float = 0.003,
    density_contrast: float = 3.0,
    missing_patch: bool = False,
) -> FloatArray:
    """Scan-like samples (M, 3) of any :class:`TubeShape`; arguments as :func:`builtin_object`."""
    if not (isinstance(n_points, int | np.integer) and n_points >= 1):
        raise GeometryError(f"n_points must be a positive integer, got {n_points!r}")
    if not (np.isfinite(noise) and noise >= 0):
        raise GeometryError(f"noise must be a non-negative length in metres, got {noise!r}")
    if not 0 <= outlier_fraction < 0.5:
        raise GeometryError(f"outlier_fraction must be in [0, 0.5), got {outlier_fraction!r}")
    if not density_contrast >= 1:
        raise GeometryError(f"density_contrast must be >= 1, got {density_contrast!r}")
    rng = np.random.default_rng(seed)
    vertices, triangles, grid_s, grid_theta = shape.grid_mesh(160, 96)
    tri = vertices[triangles]
    face_normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(face_normal, axis=1)
    face_normal /= np.maximum(2.0 * area[:, None], 1e-300)
    facing = 0.5 + 0.5 * face_normal @ _VIEW_DIRECTION
    prob = area * (1.0 + (density_contrast - 1.0) * facing)

    # Sample triangles of the parameter grid, then map the barycentric parameters through the
    # exact surface function, so the noise-free samples lie exactly on the surface.
    face = rng.choice(len(triangles), size=n_points, p=prob / prob.sum())
    r1, r2 = rng.random(n_points), rng.random(n_points)
    root = np.sqrt(r1)
    bary = np.stack([1.0 - root, root * (1.0 - r2), root * r2], axis=-1)
    s_tri = grid_s[triangles[face]]
    theta_tri = grid_theta[triangles[face]]
    # The last column of the grid wraps from theta ~ 2 pi back to 0: unwrap per triangle.
    theta_tri = np.where(theta_tri - theta_tri[:, :1] < -np.pi, theta_tri + 2 * np.pi, theta_tri)
    theta_tri = np.where(theta_tri - theta_tri[:, :1] > np.pi, theta_tri - 2 * np.pi, theta_tri)
    s = np.sum(bary * s_tri, axis=1)
    theta = np.sum(bary * theta_tri, axis=1)
    points = shape.surface(s, theta)

    if missing_patch:
        c = shape.centreline(s)[0]
        outward = points - c
        outward /= np.maximum(np.linalg.norm(outward, axis=1, keepdims=True), 1e-300)
        hidden_direction = np.array([0.0, -0.6, -0.8])
        in_middle = np.abs(s / shape.length - 0.5) < 0.3
        keep = ~(in_middle & (outward @ hidden_direction > np.cos(np.radians(35.0))))
        points = points[keep]
    points = points + rng.normal(scale=noise, size=points.shape)
    n_outliers = round(outlier_fraction * len(points))
    if n_outliers:
        low, high = points.min(axis=0), points.max(axis=0)
        margin = 0.2 * (high - low)
        outliers = rng.uniform(low - margin, high + margin, size=(n_outliers, 3))
        points = np.concatenate([points, outliers])
        points = points[rng.permutation(len(points))]
    return points
