"""Procedural test objects for the caps: solids of revolution with known ends (issue 23).

Each object is a cylinder of radius ``R`` along x, from 0 to ``L``, closed at both ends by
an *end profile* (a meridian curve from the axis to the cylinder), one per cap kind:

- ``lid``: a flat lid whose rim is rounded with radius ``f`` (a can; ``f`` = 1-3 mm);
- ``dome``: a hemisphere (a capsule);
- ``blunt``: a superellipse ``|x / (0.6 R)|^4 + |rho / R|^4 = 1`` (flat-nosed, smooth);
- ``tip``: a pointed taper ``rho = R (2 d - d^2)`` over ``d = x / 60 mm`` whose apex is
  rounded by a sphere of radius 1.5 mm tangent to it (carrot-like);
- ``cup`` (for refusals): a flat rim around a well 0.4 R deep, not star-shaped.

The exact surface is the meridian ``(x(s), rho(s))`` revolved about x; it is kept as a
dense polyline (:data:`MERIDIAN_SPACING` apart), so the distance of a point to the surface
is its 2-D distance in the meridian half-plane to that polyline (exact to micrometres: the
chord error of the polyline is below ``spacing^2 / (8 f)``). Points are sampled by area
(weight ``rho ds``) with the built-ins' scan model (Gaussian noise, view-dependent
density, outliers; :func:`~rolling_env.geometry.objects.add_scan_noise`) and optional
missing patches (one on the side, one on the first end). Lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from rolling_env.errors import GeometryError, UnknownObjectError
from rolling_env.geometry.objects import _VIEW_DIRECTION, add_scan_noise, check_scan_arguments

FloatArray = NDArray[np.float64]

MERIDIAN_SPACING = 2e-5


def _resample(x: FloatArray, rho: FloatArray, spacing: float) -> tuple[FloatArray, FloatArray]:
    """The polyline (x, rho) resampled at equal arc length ``spacing`` (metres)."""
    step = np.hypot(np.diff(x), np.diff(rho))
    s = np.concatenate([[0.0], np.cumsum(step)])
    keep = np.concatenate([[True], step > 0])
    s, x, rho = s[keep], x[keep], rho[keep]
    fine = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / spacing)) + 1))
    return np.interp(fine, s, x), np.interp(fine, s, rho)


def end_profile(kind: str, radius: float, fillet: float = 0.002) -> tuple[FloatArray, FloatArray]:
    """Meridian of one end, from the axis (x = 0 at the end's tip) to the cylinder ``rho = R``.

    :param kind: ``"lid"``, ``"dome"``, ``"blunt"`` or ``"tip"`` (module docstring).
    :param radius: ``R`` (metres); ``fillet`` the lid's rim radius (metres).
    :return: ``x`` (M,), ``rho`` (M,), from the axis to ``rho = R`` (at its largest ``x``).
    """
    phi = np.linspace(0.0, 0.5 * np.pi, 4000)
    if kind == "lid":
        if not 0.0 < fillet < radius:
            raise GeometryError(f"the rim radius must lie in (0, R), got {fillet!r}")
        arc = np.linspace(np.pi, 0.5 * np.pi, 2000)
        x = np.concatenate([[0.0], fillet + fillet * np.cos(arc)])
        rho = np.concatenate([[0.0], radius - fillet + fillet * np.sin(arc)])
        return x, rho
    if kind == "dome":
        return radius - radius * np.cos(phi), radius * np.sin(phi)
    if kind == "blunt":
        half = 0.6 * radius
        c, s = np.clip(np.cos(phi), 0.0, 1.0), np.clip(np.sin(phi), 0.0, 1.0)
        return half - half * c**0.5, radius * s**0.5
    if kind == "tip":
        length, rounding = 0.06, 0.0015
        xi = np.linspace(0.0, length, 20_000)
        d = xi / length
        rho = radius * (2.0 * d - d * d)
        slope = radius * (2.0 - 2.0 * d) / length
        reach = rho * np.sqrt(1.0 + slope * slope)  # from the point to the axis, normal line
        i = int(np.searchsorted(reach, rounding))
        centre = xi[i] + rho[i] * slope[i]
        start = np.arctan2(rho[i], xi[i] - centre)  # angle of the tangent point on the sphere
        arc = np.linspace(np.pi, start, 2000)
        x = np.concatenate([centre + rounding * np.cos(arc), xi[i + 1 :]])
        r = np.concatenate([rounding * np.sin(arc), rho[i + 1 :]])
        return x - x[0], r
    if kind == "cup":
        # A recessed lid: a well 0.4 R deep and 0.75 R wide inside a flat rim (not
        # star-shaped from any centre on the axis: rays cross the well's wall).
        depth, inner = 0.4 * radius, 0.75 * radius
        x = np.array([depth, depth, 0.0, 0.0])
        rho = np.array([0.0, inner, inner, radius])
        return x, rho
    raise GeometryError(f"unknown end kind {kind!r}; choose lid, dome, blunt, tip or cup")


@dataclass(frozen=True)
class RevolvedCapShape:
    """A cylinder with two end profiles, revolved about x (see the module docstring).

    :param name: object name; ``length`` ``L`` and ``radius`` ``R`` (metres).
    :param ends: the end kinds at x = 0 and at x = L; ``fillet`` the lids' rim radius.
    """

    name: str
    length: float
    radius: float
    ends: tuple[str, str]
    fillet: float = 0.002

    def meridian(self) -> tuple[FloatArray, FloatArray]:
        """The dense meridian polyline from (0, 0) to (L, 0), (M,) each, metres."""
        x0, r0 = end_profile(self.ends[0], self.radius, self.fillet)
        x1, r1 = end_profile(self.ends[1], self.radius, self.fillet)
        if x0.max() + x1.max() >= self.length:
            raise GeometryError(f"{self.name}: the ends are longer than the object")
        x = np.concatenate([x0, (self.length - x1)[::-1]])
        rho = np.concatenate([r0, r1[::-1]])
        return _resample(x, rho, MERIDIAN_SPACING)


@dataclass
class CapShapeTruth:
    """Exact geometry of a :class:`RevolvedCapShape` (metres): distance and area samples."""

    shape: RevolvedCapShape

    def __post_init__(self) -> None:
        x, rho = self.shape.meridian()
        self._x, self._rho = x, rho
        self._tree = cKDTree(np.stack([x, rho], axis=1))
        tangent = np.gradient(np.stack([x, rho], axis=1), axis=0)
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
        self._normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # outward (x, rho)

    @property
    def length(self) -> float:
        """Axis length (metres)."""
        return self.shape.length

    def distance(self, points: FloatArray) -> FloatArray:
        """Unsigned distance (metres) from ``points`` (..., 3) to the surface."""
        points = np.asarray(points, dtype=float)
        shape = points.shape[:-1]
        flat = points.reshape(-1, 3)
        query = np.stack([flat[:, 0], np.hypot(flat[:, 1], flat[:, 2])], axis=1)
        _, i = self._tree.query(query)
        best = np.full(len(query), np.inf)
        vertices = np.stack([self._x, self._rho], axis=1)
        for j0 in (i - 1, i):  # the two segments next to the nearest vertex
            j0 = np.clip(j0, 0, self._x.size - 2)
            p, q = vertices[j0], vertices[j0 + 1]
            edge = q - p
            w = np.clip(
                np.sum((query - p) * edge, axis=1)
                / np.maximum(np.sum(edge * edge, axis=1), 1e-300),
                0.0,
                1.0,
            )
            best = np.minimum(best, np.linalg.norm(query - p - w[:, None] * edge, axis=1))
        return best.reshape(shape)

    def sample(self, n: int, rng: np.random.Generator, density_contrast: float = 1.0) -> FloatArray:
        """``n`` points (n, 3) on the surface, by area (times a view-dependent density)."""
        x, rho = self._x, self._rho
        weight = 0.5 * (rho[1:] + rho[:-1]) * np.hypot(np.diff(x), np.diff(rho))
        out: list[FloatArray] = []
        while sum(len(o) for o in out) < n:
            m = 2 * n
            j = rng.choice(weight.size, size=m, p=weight / weight.sum())
            w = rng.random(m)
            px, pr = x[j] + w * (x[j + 1] - x[j]), rho[j] + w * (rho[j + 1] - rho[j])
            theta = rng.uniform(0.0, 2.0 * np.pi, m)
            points = np.stack([px, pr * np.cos(theta), pr * np.sin(theta)], axis=1)
            if density_contrast > 1.0:
                nx, nr = self._normal[j, 0], self._normal[j, 1]
                normal = np.stack([nx, nr * np.cos(theta), nr * np.sin(theta)], axis=1)
                facing = 0.5 + 0.5 * normal @ _VIEW_DIRECTION
                keep = rng.random(m) * density_contrast < 1.0 + (density_contrast - 1.0) * facing
                points = points[keep]
            out.append(points)
        return np.concatenate(out)[:n]

    def area(self) -> float:
        """Surface area (square metres)."""
        x, rho = self._x, self._rho
        return float(np.sum(np.pi * (rho[1:] + rho[:-1]) * np.hypot(np.diff(x), np.diff(rho))))


CAP_SHAPES: dict[str, RevolvedCapShape] = {
    "can_r1": RevolvedCapShape("can_r1", 0.12, 0.04, ("lid", "lid"), 0.001),
    "can_r2": RevolvedCapShape("can_r2", 0.12, 0.04, ("lid", "lid"), 0.002),
    "can_r3": RevolvedCapShape("can_r3", 0.12, 0.04, ("lid", "lid"), 0.003),
    "capsule": RevolvedCapShape("capsule", 0.14, 0.02, ("dome", "dome")),
    "blunt": RevolvedCapShape("blunt", 0.15, 0.025, ("blunt", "blunt")),
    "tip": RevolvedCapShape("tip", 0.16, 0.014, ("dome", "tip")),
}
"""The cap test objects by name (the cap kind: lid with a 1, 2 or 3 mm rim, dome, blunt,
tip)."""


def cap_object(
    name: str,
    seed: int = 0,
    n_points: int = 20_000,
    noise: float = 0.0005,
    outlier_fraction: float = 0.003,
    density_contrast: float = 3.0,
    missing_patch: bool = False,
) -> tuple[FloatArray, CapShapeTruth]:
    """A cap test object sampled as a scan, with its exact :class:`CapShapeTruth`.

    :param name: one of :data:`CAP_SHAPES`.
    :param seed: random seed (equal arguments give identical points).
    :param n_points: surface samples before outliers and patches.
    :param noise: Gaussian noise std (metres); ``outlier_fraction``, ``density_contrast``
        as :func:`~rolling_env.geometry.objects.builtin_object`.
    :param missing_patch: remove a 35-degree patch of the side (over the middle 60 %, facing
        away from the sensor) and a patch of the first end (the points within 0.3 R of the
        surface point 30 degrees off its axis), as left by an incomplete scan.
    :return: points (M, 3), metres, and the truth.
    """
    if name not in CAP_SHAPES:
        raise UnknownObjectError(
            f"unknown cap test object {name!r}; choose one of {', '.join(CAP_SHAPES)}"
        )
    check_scan_arguments(n_points, noise)
    shape = CAP_SHAPES[name]
    truth = CapShapeTruth(shape)
    rng = np.random.default_rng(seed)
    points = truth.sample(n_points, rng, density_contrast)
    if missing_patch:
        radial = points[:, 1:] / np.maximum(
            np.linalg.norm(points[:, 1:], axis=1, keepdims=True), 1e-300
        )
        hidden = np.array([-0.6, -0.8])
        middle = np.abs(points[:, 0] / shape.length - 0.5) < 0.3
        side = middle & (radial @ hidden > np.cos(np.radians(35.0)))
        # A spot on the first end seen 30 degrees off the axis from one radius inside it.
        centre = np.array([shape.radius, 0.0, 0.0])
        direction = np.array([-np.cos(np.radians(30.0)), 0.0, np.sin(np.radians(30.0))])
        ray = centre + direction[None, :] * np.linspace(0.0, 2.0 * shape.radius, 4000)[:, None]
        spot = ray[int(np.argmin(truth.distance(ray)))]
        end = np.linalg.norm(points - spot, axis=1) < 0.3 * shape.radius
        points = points[~(side | end)]
    return add_scan_noise(points, rng, noise, outlier_fraction), truth
