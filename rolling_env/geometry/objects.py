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

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rolling_env.catalog import BUILTIN_OBJECTS
from rolling_env.errors import GeometryError, UnknownObjectError

FloatArray = NDArray[np.float64]

BUILTIN_NAMES: tuple[str, ...] = BUILTIN_OBJECTS  # one definition: rolling_env.catalog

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
    check_scan_arguments(n_points, noise)
    check_scan_options(outlier_fraction, density_contrast)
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
    return add_scan_noise(points, rng, noise, outlier_fraction)


def check_scan_arguments(n_points: object, noise: float) -> None:
    """Refuse a non-positive or non-integer ``n_points`` and a negative or non-finite
    ``noise`` (metres) with a :class:`GeometryError` naming the value."""
    if not (isinstance(n_points, int | np.integer) and n_points >= 1):
        raise GeometryError(f"n_points must be a positive integer, got {n_points!r}")
    if not (np.isfinite(noise) and noise >= 0):
        raise GeometryError(f"noise must be a non-negative length in metres, got {noise!r}")


def check_scan_options(outlier_fraction: float, density_contrast: float) -> None:
    """Refuse an ``outlier_fraction`` outside [0, 0.5) and a ``density_contrast`` below 1
    with a :class:`GeometryError` naming the value."""
    if not 0 <= outlier_fraction < 0.5:
        raise GeometryError(f"outlier_fraction must be in [0, 0.5), got {outlier_fraction!r}")
    if not density_contrast >= 1:
        raise GeometryError(f"density_contrast must be >= 1, got {density_contrast!r}")


def add_scan_noise(
    points: FloatArray, rng: np.random.Generator, noise: float, outlier_fraction: float
) -> FloatArray:
    """Isotropic Gaussian noise (std ``noise``, metres) and uniform outliers in the
    bounding box enlarged by 20 % per side (``outlier_fraction`` of the points), shuffled."""
    points = points + rng.normal(scale=noise, size=points.shape)
    n_outliers = round(outlier_fraction * len(points))
    if n_outliers:
        low, high = points.min(axis=0), points.max(axis=0)
        margin = 0.2 * (high - low)
        outliers = rng.uniform(low - margin, high + margin, size=(n_outliers, 3))
        points = np.concatenate([points, outliers])
        points = points[rng.permutation(len(points))]
    return points


# --- procedural test objects for the failure modes of real scans -----------------------
#
# Flat-ended and compact objects (a bottle, a can, a spray can, a box) as scanned, with
# exact ground truth. They are not built-in env objects: the fit tests and the benchmark
# use them to check that caps are detected, the skeleton stays inside and compact bodies
# are refused. All are watertight; lengths are metres, the long axis is x.


@dataclass(frozen=True)
class RevolvedShape:
    """A solid of revolution about the x axis with flat end caps.

    :param name: object name.
    :param length: extent along x, from 0 to ``length`` (metres).
    :param profile: ``profile(x) -> r`` (metres), vectorised, positive on [0, length]; a
        flat disc of radius ``profile(0)`` closes x = 0 and one of ``profile(length)``
        closes x = length. Steps of the profile are closed by flat annuli.
    :param breaks: x positions (metres) where the profile steps (an annulus is added).
    """

    name: str
    length: float
    profile: Callable[[FloatArray], FloatArray]
    breaks: tuple[float, ...] = ()

    def mesh(self, n_x: int = 600, n_theta: int = 256) -> tuple[FloatArray, NDArray[np.int64]]:
        """Watertight triangle mesh: lateral grid, cap discs and step annuli.

        :return: vertices (V, 3), triangles (F, 3), wound outward.
        """
        theta = np.linspace(0.0, 2.0 * np.pi, n_theta, endpoint=False)
        ring = np.stack([np.zeros_like(theta), np.cos(theta), np.sin(theta)], axis=1)
        edges = [0.0, *self.breaks, self.length]
        vertices: list[FloatArray] = []
        triangles: list[NDArray[np.int64]] = []
        rims: list[tuple[float, int, float]] = []  # (x, first vertex index, radius)
        offset = 0
        for lo, hi in itertools.pairwise(edges):
            eps = 1e-9 * self.length
            x = np.linspace(lo + eps if lo > 0 else lo, hi - eps if hi < self.length else hi, n_x)
            r = np.asarray(self.profile(x), dtype=np.float64)
            grid = x[:, None, None] * np.array([1.0, 0.0, 0.0]) + r[:, None, None] * ring[None]
            vertices.append(grid.reshape(-1, 3))
            i, j = np.meshgrid(np.arange(n_x - 1), np.arange(n_theta), indexing="ij")
            j1 = (j + 1) % n_theta
            a, b = offset + i * n_theta + j, offset + i * n_theta + j1
            c, d = a + n_theta, b + n_theta
            triangles.append(np.concatenate([np.stack([a, c, d], -1), np.stack([a, d, b], -1)]))
            rims += [(x[0], offset, r[0]), (x[-1], offset + (n_x - 1) * n_theta, r[-1])]
            offset += n_x * n_theta
        around = np.arange(n_theta)
        around_next = (around + 1) % n_theta
        # End discs: fans around a centre vertex.
        for (x_end, first, _), outward in ((rims[0], -1.0), (rims[-1], 1.0)):
            vertices.append(np.array([[x_end, 0.0, 0.0]]))
            centre = np.full(n_theta, offset)
            fan = np.stack([centre, first + around_next, first + around], -1)
            triangles.append(fan if outward < 0 else fan[:, [0, 2, 1]])
            offset += 1
        # Step annuli between consecutive pieces.
        for (_, end_first, _), (_, start_first, _) in zip(rims[1:-1:2], rims[2::2]):
            a, b = end_first + around, end_first + around_next
            c, d = start_first + around, start_first + around_next
            triangles.append(np.concatenate([np.stack([a, c, d], -1), np.stack([a, d, b], -1)]))
        return np.concatenate(vertices), np.concatenate(
            [t.reshape(-1, 3) for t in triangles]
        ).astype(np.int64)

    def inside(self, points: FloatArray) -> NDArray[np.bool_]:
        """True where ``points`` (..., 3) lie inside the solid."""
        points = np.asarray(points, dtype=np.float64)
        x = points[..., 0]
        radial = np.hypot(points[..., 1], points[..., 2])
        r = np.asarray(self.profile(np.clip(x, 0.0, self.length)), dtype=np.float64)
        return (x >= 0.0) & (x <= self.length) & (radial < r)

    def lateral_area(self, n: int = 20_001) -> float:
        """Area of the side surface (caps and step annuli excluded), square metres."""
        x = np.linspace(0.0, self.length, n)
        r = np.asarray(self.profile(x), dtype=np.float64)
        dr = np.diff(r)
        keep = np.abs(dr) < 0.05 * self.length  # steps are annuli, not side surface
        ds = np.hypot(np.diff(x), dr)
        return float(np.sum((np.pi * (r[1:] + r[:-1]) * ds)[keep]))


def _smoothstep(x: FloatArray) -> FloatArray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _fillet(x: FloatArray, radius: float, fillet: float) -> FloatArray:
    """Upper bound of a profile near a flat end whose rim is rounded with radius ``fillet``
    (``x`` measured from the end; ``inf`` beyond the fillet): apply with ``np.minimum``."""
    x = np.asarray(x, dtype=np.float64)
    inner = np.clip(fillet - x, 0.0, None)
    rounded = radius - fillet + np.sqrt(np.clip(fillet**2 - inner**2, 0.0, None))
    return np.where(x < fillet, rounded, np.inf)  # no constraint away from the end


def _bottle_profile(x: FloatArray) -> FloatArray:
    # 23 cm bottle: 70 mm body with a 4 mm fillet at the flat base, a 45 mm shoulder,
    # a 28 mm neck of 26 mm diameter and a flat cap with a 1.5 mm fillet.
    x = np.asarray(x, dtype=np.float64)
    body, neck = 0.035, 0.013
    r = body + (neck - body) * _smoothstep((x - 0.14) / 0.045)
    r = np.minimum(r, _fillet(x, body, 0.004))
    return np.minimum(r, _fillet(0.23 - x, neck, 0.0015))


def _can_profile(x: FloatArray) -> FloatArray:
    # 140 x 102 mm can, flat lids with 2 mm rounded rims.
    x = np.asarray(x, dtype=np.float64)
    return np.minimum.reduce(
        [np.full_like(x, 0.051), _fillet(x, 0.051, 0.002), _fillet(0.14 - x, 0.051, 0.002)]
    )


def _spray_profile(x: FloatArray) -> FloatArray:
    # 20 cm spray can: 66 mm body (flat base, 3 mm fillet), a 20 mm domed shoulder down to
    # 62 mm, then a 50 mm cap of 63 mm diameter (a 0.5 mm ledge) with a flat top.
    x = np.asarray(x, dtype=np.float64)
    body = np.minimum(0.033 - 0.002 * _smoothstep((x - 0.13) / 0.02), _fillet(x, 0.033, 0.003))
    cap = np.minimum(0.0315, _fillet(0.2 - x, 0.0315, 0.002))
    return np.where(x < 0.15, body, cap)


REVOLVED_SHAPES: dict[str, RevolvedShape] = {
    "bottle": RevolvedShape("bottle", 0.23, _bottle_profile),
    "can": RevolvedShape("can", 0.14, _can_profile),
    "spray_can": RevolvedShape("spray_can", 0.2, _spray_profile, breaks=(0.15,)),
}
"""Flat-ended procedural objects (not built-in env objects): see :func:`procedural_object`."""

PROCEDURAL_NAMES: tuple[str, ...] = (*REVOLVED_SHAPES, "box")


@dataclass
class ProceduralTruth:
    """Exact geometry of a procedural test object (metres).

    :param name: object name; ``axis_end`` the true axis end points (2, 3).
    :param vertices, triangles: fine watertight mesh of the exact surface.
    :param inside: ``inside(points) -> bool`` for points (..., 3).
    :param lateral_area: side-surface area without caps (square metres), 0 for the box.
    """

    name: str
    axis_end: FloatArray
    vertices: FloatArray
    triangles: NDArray[np.int64]
    inside: Callable[[FloatArray], NDArray[np.bool_]]
    lateral_area: float

    @property
    def length(self) -> float:
        """Length of the true axis (metres)."""
        return float(np.linalg.norm(self.axis_end[1] - self.axis_end[0]))

    def axis(self, n: int = 200) -> FloatArray:
        """``n`` points on the true axis, shape (n, 3)."""
        w = np.linspace(0.0, 1.0, n)[:, None]
        return (1.0 - w) * self.axis_end[0] + w * self.axis_end[1]

    def mesh(self) -> tuple[FloatArray, NDArray[np.int64]]:
        """The exact surface as a triangle mesh (vertices (V, 3), triangles (F, 3))."""
        return self.vertices, self.triangles

    def distance(self, points: FloatArray) -> FloatArray:
        """Unsigned distance (metres) from ``points`` (..., 3) to the exact surface."""
        return mesh_distance(points, self.vertices, self.triangles)


def _box_mesh(size: tuple[float, float, float]) -> tuple[FloatArray, NDArray[np.int64]]:
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    vertices = (corners - 0.5) * np.asarray(size)
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = [tri for a, b, c, d in faces for tri in ((a, b, c), (a, c, d))]
    return vertices, np.array(triangles, dtype=np.int64)


def procedural_object(
    name: str,
    seed: int = 0,
    n_points: int = 20_000,
    noise: float = 0.0005,
    outlier_fraction: float = 0.003,
    density_contrast: float = 3.0,
    missing_patch: bool = False,
) -> tuple[FloatArray, ProceduralTruth]:
    """A flat-ended or compact test object sampled as a scan, with exact ground truth.

    :param name: one of :data:`PROCEDURAL_NAMES` (``"bottle"``, ``"can"``, ``"spray_can"``,
        ``"box"``, a 72 x 67 x 89 mm box like the YCB gelatin box).
    :param seed: as :func:`builtin_object`, like ``n_points``, ``noise``,
        ``outlier_fraction``, ``density_contrast`` and ``missing_patch`` (the missing patch is
        a 35-degree hole over the middle 60 % of the length, facing away from the simulated
        sensor).
    :return: points (M, 3) in metres and the :class:`ProceduralTruth`.
    """
    check_scan_arguments(n_points, noise)
    rng = np.random.default_rng(seed)
    if name in REVOLVED_SHAPES:
        shape = REVOLVED_SHAPES[name]
        vertices, triangles = shape.mesh()
        truth = ProceduralTruth(
            name,
            np.array([[0.0, 0.0, 0.0], [shape.length, 0.0, 0.0]]),
            vertices,
            triangles,
            shape.inside,
            shape.lateral_area(),
        )
    elif name == "box":
        size = (0.072, 0.067, 0.089)
        vertices, triangles = _box_mesh(size)
        half = 0.5 * np.asarray(size)

        def inside(points: FloatArray) -> NDArray[np.bool_]:
            return np.all(np.abs(np.asarray(points)) < half, axis=-1)

        axis_end = np.array([[0.0, 0.0, -half[2]], [0.0, 0.0, half[2]]])
        truth = ProceduralTruth(name, axis_end, vertices, triangles, inside, 0.0)
    else:
        raise UnknownObjectError(
            f"unknown procedural object {name!r}; choose one of {', '.join(PROCEDURAL_NAMES)}"
        )
    tri = vertices[triangles]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    facing = 0.5 + 0.5 * normal @ _VIEW_DIRECTION
    points = sample_mesh(
        vertices, triangles, n_points, rng, 1.0 + (density_contrast - 1.0) * facing
    )
    if missing_patch:
        lo, hi = truth.axis_end
        axis = (hi - lo) / truth.length
        along = (points - lo) @ axis
        radial = points - lo - along[:, None] * axis
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-300)
        hidden = np.array([0.0, -0.6, -0.8])
        hidden -= (hidden @ axis) * axis
        hidden /= np.linalg.norm(hidden)
        middle = np.abs(along / truth.length - 0.5) < 0.3
        points = points[~(middle & (radial @ hidden > np.cos(np.radians(35.0))))]
    return add_scan_noise(points, rng, noise, outlier_fraction), truth
