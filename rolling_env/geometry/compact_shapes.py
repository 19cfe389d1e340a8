"""Procedural compact test objects with exact ground truth (issue 24).

Each shape is centred at the origin and has an exact signed distance, closest point and
area sampling with exact normals:

- ``box``: a box of half-extents ``h`` whose edges and corners are rounded with radius
  ``rho`` (the offset by ``rho`` of the inner box of half-extents ``h - rho``; a gelatin
  or cereal box has 2-5 mm edges). Signed distance ``|max(q, 0)| + min(max_i q_i, 0) -
  rho`` with ``q = |p| - (h - rho)``, exact inside and out (an offset of a convex set).
- ``can``: a cylinder of radius ``R`` about z, ``|z| <= H``, whose rims are rounded with
  radius ``rho``: the same offset formula in the meridian half-plane ``(|p_xy|, z)``.
- ``fruit``: the ellipsoid ``sum x_i^2 / a_i^2 = 1``; closest point ``x_i = p_i a_i^2 /
  (a_i^2 + mu)`` with ``mu`` the largest root of ``sum a_i^2 p_i^2 / (a_i^2 + mu)^2 = 1``
  (vectorised bisection to machine precision, inside and outside).
- ``bowl`` (for refusals, not star-shaped): a hemispherical shell of mid radius ``m`` and
  thickness ``t`` below ``z = 0`` with a rounded rim: the points within ``t / 2`` of the
  quarter arc of radius ``m`` in the meridian half-plane, revolved.

:func:`compact_object` samples a scan: ``n_points`` by area (exact points and normals),
optional Gaussian noise and missing patches (two discs of the surface removed, one on a flat
or smooth region and one across an edge). Lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rolling_env.atlas.analytic import _positive  # one check of a positive length
from rolling_env.errors import GeometryError, UnknownObjectError
from rolling_env.geometry.objects import add_scan_noise, check_scan_arguments

FloatArray = NDArray[np.float64]


def _offset_distance(q: FloatArray) -> FloatArray:
    """``|max(q, 0)| + min(max_i q_i, 0)``: signed distance to the box ``q <= 0`` (..., k)."""
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


@dataclass(frozen=True)
class RoundedBox:
    """A box of half-extents ``half`` (3,) with edges and corners of radius ``edge``."""

    half: tuple[float, float, float]
    edge: float
    kind: str = "box"

    def __post_init__(self) -> None:
        for h in self.half:
            _positive(h, "a half-extent")
        if not 0.0 < _positive(self.edge, "the edge radius") < min(self.half):
            raise GeometryError(
                f"the edge radius must lie in (0, min half-extent), got {self.edge}"
            )

    @property
    def inner(self) -> FloatArray:
        """Half-extents of the inner box (metres)."""
        return np.asarray(self.half) - self.edge

    def signed_distance(self, points: FloatArray) -> FloatArray:
        """Signed distance (..., ) of ``points`` (..., 3): negative inside (metres)."""
        q = np.abs(np.asarray(points, dtype=float)) - self.inner
        return _offset_distance(q) - self.edge

    def closest(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Closest surface points and outward normals of points *outside* the inner box."""
        p = np.asarray(points, dtype=float)
        k = np.clip(p, -self.inner, self.inner)
        n = p - k
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return k + self.edge * n, n

    @property
    def area(self) -> float:
        """Surface area (m^2): inner faces, quarter cylinders on the edges, one sphere."""
        e, (a, b, c) = self.edge, 2.0 * self.inner
        return 2 * (a * b + b * c + a * c) + math.pi * e * (a + b + c) + 4 * math.pi * e * e

    def sample(self, n: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        """``n`` area samples: points (n, 3) and exact outward normals (n, 3)."""
        e, inner = self.edge, self.inner
        full = 2.0 * inner
        pieces = []  # (area, sampler)
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            pieces.append((2.0 * full[j] * full[k], ("face", i)))
            pieces.append((math.pi * e * full[i], ("edge", i)))
        pieces.append((4.0 * math.pi * e * e, ("corner", 0)))
        areas = np.array([a for a, _ in pieces])
        counts = rng.multinomial(n, areas / areas.sum())
        points, normals = [], []
        for (_, (what, i)), m in zip(pieces, counts, strict=True):
            base = rng.uniform(-inner, inner, size=(m, 3))
            signs = rng.choice([-1.0, 1.0], size=(m, 3))
            normal = np.zeros((m, 3))
            j, k = (i + 1) % 3, (i + 2) % 3
            if what == "face":
                base[:, i] = signs[:, i] * inner[i]
                normal[:, i] = signs[:, i]
            elif what == "edge":
                phi = rng.uniform(0.0, 0.5 * math.pi, m)
                base[:, j], base[:, k] = signs[:, j] * inner[j], signs[:, k] * inner[k]
                normal[:, j], normal[:, k] = signs[:, j] * np.cos(phi), signs[:, k] * np.sin(phi)
            else:
                base = signs * inner
                g = np.abs(rng.normal(size=(m, 3)))
                normal = signs * g / np.linalg.norm(g, axis=1, keepdims=True)
            points.append(base + e * normal)
            normals.append(normal)
        order = rng.permutation(n)
        return np.concatenate(points)[order], np.concatenate(normals)[order]


@dataclass(frozen=True)
class RoundedCan:
    """A cylinder of ``radius`` about z, ``|z| <= half_height``, rims of radius ``rim``."""

    radius: float
    half_height: float
    rim: float
    kind: str = "can"

    def __post_init__(self) -> None:
        _positive(self.radius, "the radius")
        _positive(self.half_height, "the half-height")
        if not 0.0 < _positive(self.rim, "the rim radius") < min(self.radius, self.half_height):
            raise GeometryError(f"the rim radius must lie in (0, min(R, H)), got {self.rim}")

    def _meridian(self, points: FloatArray) -> FloatArray:
        p = np.asarray(points, dtype=float)
        return np.stack([np.hypot(p[..., 0], p[..., 1]), p[..., 2]], axis=-1)

    def signed_distance(self, points: FloatArray) -> FloatArray:
        """Signed distance (...,) of ``points`` (..., 3): negative inside (metres)."""
        m = self._meridian(points)
        inner = np.array([self.radius - self.rim, self.half_height - self.rim])
        return _offset_distance(np.abs(m) - inner) - self.rim

    def closest(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Closest surface points and outward normals of points outside the inner cylinder."""
        p = np.asarray(points, dtype=float)
        m = self._meridian(p)
        inner = np.array([self.radius - self.rim, self.half_height - self.rim])
        k = np.stack([np.minimum(m[..., 0], inner[0]), np.clip(m[..., 1], -inner[1], inner[1])], -1)
        d = m - k
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        foot = k + self.rim * d
        rho = np.maximum(m[..., 0], 1e-300)
        cos, sin = p[..., 0] / rho, p[..., 1] / rho
        point = np.stack([foot[..., 0] * cos, foot[..., 0] * sin, foot[..., 1]], -1)
        normal = np.stack([d[..., 0] * cos, d[..., 0] * sin, d[..., 1]], -1)
        return point, normal

    @property
    def area(self) -> float:
        """Surface area (m^2): two lids, the side and the two rounded rims."""
        r, h, f = self.radius - self.rim, self.half_height - self.rim, self.rim
        return (
            2 * math.pi * r * r
            + 4 * math.pi * self.radius * h
            + 4 * math.pi * f * (0.5 * math.pi * r + f)
        )

    def sample(self, n: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        """``n`` area samples: points (n, 3) and exact outward normals (n, 3)."""
        r, h, f = self.radius - self.rim, self.half_height - self.rim, self.rim
        areas = np.array(
            [2 * math.pi * r * r, 4 * math.pi * self.radius * h,
             4 * math.pi * f * (0.5 * math.pi * r + f)]
        )  # fmt: skip
        counts = rng.multinomial(n, areas / areas.sum())
        merid, dirs = [], []
        lid = counts[0]
        sign = rng.choice([-1.0, 1.0], lid)
        merid.append(np.stack([r * np.sqrt(rng.random(lid)), sign * (h + f)], -1))
        dirs.append(np.stack([np.zeros(lid), sign], -1))
        side = counts[1]
        merid.append(np.stack([np.full(side, self.radius), rng.uniform(-h, h, side)], -1))
        dirs.append(np.stack([np.ones(side), np.zeros(side)], -1))
        rims = counts[2]
        phi = np.empty(0)
        while phi.size < rims:  # density of the rim angle ~ r + f cos(phi)
            trial = rng.uniform(0.0, 0.5 * math.pi, 2 * rims + 16)
            keep = rng.random(trial.size) * (r + f) < r + f * np.cos(trial)
            phi = np.concatenate([phi, trial[keep]])
        phi = phi[:rims]
        sign = rng.choice([-1.0, 1.0], rims)
        d = np.stack([np.cos(phi), sign * np.sin(phi)], -1)
        merid.append(np.stack([np.full(rims, r), sign * h], -1) + f * d)
        dirs.append(d)
        m, d = np.concatenate(merid), np.concatenate(dirs)
        theta = rng.uniform(0.0, 2.0 * math.pi, n)
        c, s = np.cos(theta), np.sin(theta)
        points = np.stack([m[:, 0] * c, m[:, 0] * s, m[:, 1]], -1)
        normals = np.stack([d[:, 0] * c, d[:, 0] * s, d[:, 1]], -1)
        order = rng.permutation(n)
        return points[order], normals[order]


@dataclass(frozen=True)
class Ellipsoid:
    """The ellipsoid of semi-axes ``axes`` (3,) along x, y, z (a fruit)."""

    axes: tuple[float, float, float]
    kind: str = "fruit"

    def __post_init__(self) -> None:
        for a in self.axes:
            _positive(a, "a semi-axis")

    def closest(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Exact closest points and outward normals of any points (..., 3)."""
        p = np.asarray(points, dtype=float)
        sq = np.asarray(self.axes) ** 2
        # g(mu) = sum sq p^2 / (sq + mu)^2 - 1 decreases on (-min sq, inf); its root there
        # is the closest point (the largest root). Bisection: 200 halvings reach rounding.
        lo = np.full(p.shape[:-1], -sq.min())
        hi = np.linalg.norm(p, axis=-1) * math.sqrt(sq.max()) + 1e-30
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            g = np.sum(sq * p**2 / (sq + mid[..., None]) ** 2, axis=-1) - 1.0
            lo, hi = np.where(g > 0, mid, lo), np.where(g > 0, hi, mid)
        mu = 0.5 * (lo + hi)
        x = p * sq / (sq + mu[..., None])
        n = x / sq
        return x, n / np.linalg.norm(n, axis=-1, keepdims=True)

    def signed_distance(self, points: FloatArray) -> FloatArray:
        """Signed distance (...,): negative inside (metres)."""
        p = np.asarray(points, dtype=float)
        x, _ = self.closest(p)
        inside = np.sum(p**2 / np.asarray(self.axes) ** 2, axis=-1) < 1.0
        d = np.linalg.norm(p - x, axis=-1)
        return np.where(inside, -d, d)

    def sample(self, n: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        """``n`` area samples (sphere samples mapped and accepted by the area factor)."""
        axes = np.asarray(self.axes)
        out = np.empty((0, 3))
        top = 1.0 / axes.min()
        while out.shape[0] < n:
            u = rng.normal(size=(2 * n + 16, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            factor = np.sqrt(np.sum((u / axes) ** 2, axis=1))  # area element / (abc)
            out = np.concatenate([out, u[rng.random(u.shape[0]) * top < factor]])
        x = out[:n] * axes
        normal = x / axes**2
        return x, normal / np.linalg.norm(normal, axis=1, keepdims=True)


@dataclass(frozen=True)
class Bowl:
    """A hemispherical bowl: shell of mid radius ``radius`` and ``thickness``, below z = 0."""

    radius: float
    thickness: float
    kind: str = "bowl"

    def signed_distance(self, points: FloatArray) -> FloatArray:
        """Signed distance (...,): negative inside the material (metres)."""
        p = np.asarray(points, dtype=float)
        rho, z = np.hypot(p[..., 0], p[..., 1]), p[..., 2]
        to_arc = np.where(
            z <= 0.0, np.abs(np.hypot(rho, z) - self.radius), np.hypot(rho - self.radius, z)
        )
        return to_arc - 0.5 * self.thickness

    def sample(self, n: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        """``n`` area samples: outer and inner hemispheres and the half-torus rim."""
        m, t = self.radius, 0.5 * self.thickness
        areas = np.array(
            [2 * math.pi * (m + t) ** 2, 2 * math.pi * (m - t) ** 2, math.pi**2 * m * t * 2]
        )
        counts = rng.multinomial(n, areas / areas.sum())
        points, normals = [], []
        for radius, sign, count in ((m + t, 1.0, counts[0]), (m - t, -1.0, counts[1])):
            u = rng.normal(size=(count, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            u[:, 2] = -np.abs(u[:, 2])
            points.append(radius * u)
            normals.append(sign * u)
        rims = counts[2]
        gamma = np.empty(0)
        while gamma.size < rims:  # density ~ m + t cos(gamma)
            trial = rng.uniform(0.0, math.pi, 2 * rims + 16)
            gamma = np.concatenate(
                [gamma, trial[rng.random(trial.size) * (m + t) < m + t * np.cos(trial)]]
            )
        gamma = gamma[:rims]
        theta = rng.uniform(0.0, 2.0 * math.pi, rims)
        d = np.stack([np.cos(gamma), np.sin(gamma)], -1)
        merid = np.stack([np.full(rims, m), np.zeros(rims)], -1) + t * d
        c, s = np.cos(theta), np.sin(theta)
        points.append(np.stack([merid[:, 0] * c, merid[:, 0] * s, merid[:, 1]], -1))
        normals.append(np.stack([d[:, 0] * c, d[:, 0] * s, d[:, 1]], -1))
        order = rng.permutation(n)
        return np.concatenate(points)[order], np.concatenate(normals)[order]


CompactShape = RoundedBox | RoundedCan | Ellipsoid | Bowl

COMPACT_SHAPES: dict[str, CompactShape] = {
    # the shared gelatin box's size (72 x 67 x 89 mm) with 2 mm and 5 mm edges
    "box_2mm": RoundedBox((0.036, 0.0335, 0.0445), 0.002),
    "box_5mm": RoundedBox((0.036, 0.0335, 0.0445), 0.005),
    "can": RoundedCan(0.035, 0.035, 0.003),  # height = diameter = 70 mm, 3 mm rims
    "fruit": Ellipsoid((0.042, 0.038, 0.033)),
    "bowl": Bowl(0.06, 0.004),
}
"""The procedural compact shapes by name (``bowl`` is not star-shaped: refused)."""


@dataclass(frozen=True)
class CompactSample:
    """A sampled compact object.

    :ivar name: the shape's name; ``shape`` its exact description (ground truth).
    :ivar points: (N, 3) the scan-like cloud (noise, patches removed), metres.
    :ivar normals: (N, 3) the exact outward normals at the noise-free points.
    :ivar clean: (N, 3) the noise-free points (``points`` has more rows, shuffled, when
        outliers were added).
    """

    name: str
    shape: CompactShape
    points: FloatArray
    normals: FloatArray
    clean: FloatArray


def missing_patch_mask(shape: CompactShape, points: FloatArray) -> NDArray[np.bool_]:
    """Points kept (N,) bool when two patches are cut out of the surface samples ``points``
    (N, 3): within 12 mm of the point where the +x axis leaves the object (a face or a smooth
    side) and within 10 mm of the sample furthest along (0, 1, 1) (an edge or a rim): a
    scan's occlusions."""
    extent = np.abs(points).max(axis=0)
    first = np.array([extent[0], 0.0, 0.0])
    edge_dir = np.array([0.0, 1.0, 1.0]) / math.sqrt(2.0)
    along = points @ edge_dir
    second = points[int(np.argmax(along))]
    keep = np.linalg.norm(points - first, axis=1) > 0.012
    return keep & (np.linalg.norm(points - second, axis=1) > 0.010)


def compact_object(
    name: str,
    n_points: int = 20_000,
    noise: float = 0.0,
    missing: bool = False,
    outlier_fraction: float = 0.0,
    seed: int = 0,
) -> CompactSample:
    """A scan of the compact shape ``name`` (:data:`COMPACT_SHAPES`).

    :param n_points: area samples before patches are cut (5k, 20k, 100k in the tests).
    :param noise: Gaussian noise std (metres).
    :param missing: cut out two patches (:func:`missing_patch_mask`).
    :param outlier_fraction: uniform outliers in the enlarged bounding box (as the
        built-ins' scan model, :func:`~rolling_env.geometry.objects.add_scan_noise`).
    :raises UnknownObjectError: an unknown name; ``GeometryError`` bad arguments.
    """
    if name not in COMPACT_SHAPES:
        raise UnknownObjectError(f"unknown compact shape {name!r}; known: {sorted(COMPACT_SHAPES)}")
    check_scan_arguments(n_points, noise)
    rng = np.random.default_rng(seed)
    shape = COMPACT_SHAPES[name]
    clean, normals = shape.sample(int(n_points), rng)
    if missing:
        keep = missing_patch_mask(shape, clean)
        clean, normals = clean[keep], normals[keep]
    points = clean + rng.normal(scale=noise, size=clean.shape) if noise > 0 else clean.copy()
    if outlier_fraction > 0:
        points = add_scan_noise(points, rng, 0.0, outlier_fraction)
    return CompactSample(name, shape, points, normals, clean)
