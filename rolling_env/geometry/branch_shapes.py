"""Procedural branched test objects with exact ground truth (issue 24).

Each object is the smooth union of a few *limbs*: tubes along straight axes whose radius
varies linearly along the limb, each free end closed either by a hemisphere (``dome``, a
blunt end) or by a flat lid with a rounded rim (``lid``, a capped end). The surface is the
zero level set of an implicit function

    f(p) = smin(f_1(p), f_2(p), ...),   f_i = the limb's signed distance,

where a limb with dome ends is Inigo Quilez's exact *round cone* distance (two spheres of
radii ``r_start``, ``r_end`` and the cone tangent to both) and a lid end intersects it with
the plane through the end (``smax``, so the rim is rounded over :data:`LID_FILLET`). The
blend ``smin(a, b) = min(a, b) - w h^3 / 6`` with ``h = max(w - |a - b|, 0) / w`` is C^2
and joins the limbs by a smooth fillet about ``w / 6`` deep (``w`` = :data:`BLEND_WIDTH`).
``f`` is 1-Lipschitz (a convex combination of the limbs' unit gradients) and is the exact
signed distance away from the blends and lid rims.

Ground truth (:class:`BranchTruth`):

- ``normal(p)``: ``grad f / |grad f|`` by central differences with a 1e-7 m step (``f`` is
  C^2 there, so the truncation error ~h^2 |f'''| ~ 1e-10 is below the rounding error
  ~1e-16 / h ~ 1e-9; normals are exact to about 1e-8);
- ``distance(q)``: the exact unsigned distance to the surface by closest-point iteration
  (project onto ``f = 0`` by Newton along the gradient, move to the foot of ``q`` on the
  tangent plane, repeat), converged to below 1e-9 m for points within a few millimetres;
- ``sample(n, rng)``: area-uniform surface points (uniform samples of the shell
  ``|f| < delta`` around the surface, accepted with probability ``|grad f|`` so that the
  shell's varying thickness ``2 delta / |grad f|`` in the blends does not bias them, then
  projected onto ``f = 0``; the remaining bias is the shell's curvature term
  ``delta^2 K / 3``, below 0.1 % for ``delta`` = 0.3 mm and radii above 5 mm);
- the skeleton: the junctions (the points where limb axes meet), the leaves (free ends)
  and the branches between them, for the decomposition tests.

Scan model: Gaussian noise, view-dependent density and uniform outliers as the built-ins
(:func:`~rolling_env.geometry.objects.add_scan_noise`), optional missing patches (one on a
limb's side, one next to a junction). Lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import GeometryError, UnknownObjectError
from rolling_env.geometry.objects import (
    _VIEW_DIRECTION,
    add_scan_noise,
    check_scan_arguments,
    check_scan_options,
)

FloatArray = NDArray[np.float64]

BLEND_WIDTH = 0.006
"""``w`` of the smooth union (metres): the limbs blend where their distances differ by
less than this, leaving a fillet ``w / 6`` = 1 mm deep in the crease."""

LID_FILLET = 0.012
"""``w`` of the smooth intersection that cuts a lid (metres): a rim fillet ~2 mm deep."""

GRADIENT_STEP = 1e-7
SHELL = 3e-4
END_KINDS = ("dome", "lid")


def smin(a: FloatArray, b: FloatArray, width: float) -> FloatArray:
    """C^2 smooth minimum ``min(a, b) - width h^3 / 6``, ``h = max(width - |a-b|, 0)/width``."""
    h = np.maximum(width - np.abs(a - b), 0.0) / width
    return np.minimum(a, b) - width * h**3 / 6.0


def round_cone(p: FloatArray, a: FloatArray, b: FloatArray, r_a: float, r_b: float) -> FloatArray:
    """Exact signed distance (metres) of ``p`` (N, 3) to the round cone a-b (radii r_a, r_b).

    Inigo Quilez's formula: the hull of the spheres (a, r_a) and (b, r_b).
    """
    ba = b - a
    l2 = float(ba @ ba)
    rr = r_a - r_b
    a2 = l2 - rr * rr
    pa = p - a
    y = pa @ ba
    z = y - l2
    x2 = np.sum((pa * l2 - y[:, None] * ba) ** 2, axis=1)
    y2 = y * y * l2
    z2 = z * z * l2
    k = np.sign(rr) * rr * rr * x2
    side = (np.sqrt(x2 * a2 / l2) + y * rr) / l2 - r_a
    top = np.sqrt(x2 + z2) / l2 - r_b
    bottom = np.sqrt(x2 + y2) / l2 - r_a
    return np.where(np.sign(z) * a2 * z2 > k, top, np.where(np.sign(y) * a2 * y2 < k, bottom, side))


@dataclass(frozen=True)
class Limb:
    """One tube of a branched shape.

    :param start: axis start (metres); ``end`` axis end.
    :param r_start: radius at ``start``; ``r_end`` at ``end`` (metres).
    :param start_kind: ``"dome"`` (a hemisphere, or buried in the hub) or ``"lid"``;
        ``end_kind`` likewise at ``end``. A lid lies in the plane through the end point,
        normal to the axis.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    r_start: float
    r_end: float
    start_kind: str = "dome"
    end_kind: str = "dome"

    def distance(self, p: FloatArray) -> FloatArray:
        """The limb's signed distance (N,) at ``p`` (N, 3) (exact away from a lid rim)."""
        a, b = np.asarray(self.start, float), np.asarray(self.end, float)
        axis = (b - a) / np.linalg.norm(b - a)
        # A lid end: extend the cone past the end (same taper) and cut it by the plane.
        slope = (self.r_end - self.r_start) / np.linalg.norm(b - a)
        a2, ra = a, self.r_start
        b2, rb = b, self.r_end
        if self.start_kind == "lid":
            a2, ra = a - 2.0 * self.r_start * axis, self.r_start - 2.0 * self.r_start * slope
        if self.end_kind == "lid":
            b2, rb = b + 2.0 * self.r_end * axis, self.r_end + 2.0 * self.r_end * slope
        f = round_cone(p, a2, b2, ra, rb)
        if self.end_kind == "lid":
            f = -smin(-f, -((p - b) @ axis), LID_FILLET)
        if self.start_kind == "lid":
            f = -smin(-f, (p - a) @ axis, LID_FILLET)
        return f


@dataclass(frozen=True)
class BranchedShape:
    """A smooth union of limbs with its skeleton's ground truth.

    :param name: object name.
    :param limbs: the tubes.
    :param junctions: points (metres) where limb axes meet (J, 3).
    :param leaves: free ends of the skeleton (axis end points of the free ends), (K, 3).
    :param n_branches: edges of the true skeleton graph (leaf-junction and junction-junction
        segments).
    """

    name: str
    limbs: tuple[Limb, ...]
    junctions: tuple[tuple[float, float, float], ...]
    leaves: tuple[tuple[float, float, float], ...]
    n_branches: int

    def f(self, p: FloatArray) -> FloatArray:
        """The implicit function (N,) at ``p`` (N, 3): < 0 inside, 0 on the surface."""
        value = self.limbs[0].distance(p)
        for limb in self.limbs[1:]:
            value = smin(value, limb.distance(p), BLEND_WIDTH)
        return value

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """An axis-aligned box containing the object (metres), with a 5 mm margin."""
        ends = []
        for limb in self.limbs:
            r = max(limb.r_start, limb.r_end) + 0.005
            for q in (limb.start, limb.end):
                ends += [np.asarray(q) - r, np.asarray(q) + r]
        stacked = np.array(ends)
        return stacked.min(axis=0), stacked.max(axis=0)


def _limbs_with_ends(limbs: list[Limb], free: list[tuple[int, str]], ends: str) -> tuple[Limb, ...]:
    """Set the kind of each free end (``(limb, "start" | "end")``) from ``ends``: ``dome``,
    ``lid``, or ``mixed`` (lid and dome alternating over the free ends)."""
    if ends not in ("dome", "lid", "mixed"):
        raise GeometryError(f"ends must be 'dome', 'lid' or 'mixed', got {ends!r}")
    out = list(limbs)
    for k, (i, which) in enumerate(free):
        kind = ends if ends != "mixed" else END_KINDS[(k + 1) % 2]
        limb = out[i]
        out[i] = Limb(
            limb.start,
            limb.end,
            limb.r_start,
            limb.r_end,
            kind if which == "start" else limb.start_kind,
            kind if which == "end" else limb.end_kind,
        )
    return tuple(out)


def _unit(x: float, y: float, z: float) -> FloatArray:
    v = np.array([x, y, z], dtype=float)
    return v / np.linalg.norm(v)


def _point(v: ArrayLike) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in np.asarray(v, dtype=float))
    return (x, y, z)


def make_shape(name: str, ends: str = "dome") -> BranchedShape:
    """One of the branched test shapes (see :data:`BRANCH_SHAPE_NAMES`).

    - ``y``: a stem (100 mm, radius 16 -> 14 mm) and two arms (95 mm at +-40 degrees,
      12 -> 10 mm) from one junction;
    - ``t``: a bar (180 mm, 14 -> 12 mm) with a stem (100 mm, 12 -> 9 mm) from its middle;
    - ``fork``: a main tube (220 mm, 18 -> 13 mm) with two side branches (85 mm at 60
      degrees, 10 -> 8 mm; 70 mm out of plane, 9 -> 7 mm): two junctions;
    - ``nozzle``: a tube (180 mm, radius 22 mm) with a short side branch (radius 6 -> 5
      mm) that stands 25 mm out of its side: a small real branch (the mustard bottle's).

    :param ends: the free ends' kind: ``"dome"``, ``"lid"`` or ``"mixed"``.
    :raises UnknownObjectError: an unknown name; :class:`GeometryError` a bad ``ends``.
    """
    origin = np.zeros(3)
    if name == "y":
        stem_end = np.array([-0.10, 0.0, 0.0])
        arm1 = 0.095 * _unit(np.cos(np.radians(40)), np.sin(np.radians(40)), 0.0)
        arm2 = 0.095 * _unit(np.cos(np.radians(40)), -np.sin(np.radians(40)), 0.0)
        limbs = [
            Limb(_point(origin), _point(stem_end), 0.016, 0.014),
            Limb(_point(origin), _point(arm1), 0.012, 0.010),
            Limb(_point(origin), _point(arm2), 0.012, 0.010),
        ]
        free = [(0, "end"), (1, "end"), (2, "end")]
        return BranchedShape(
            name,
            _limbs_with_ends(limbs, free, ends),
            (_point(origin),),
            (_point(stem_end), _point(arm1), _point(arm2)),
            3,
        )
    if name == "t":
        left, right, foot = (-0.09, 0.0, 0.0), (0.09, 0.0, 0.0), (0.0, -0.10, 0.0)
        limbs = [Limb(left, right, 0.014, 0.012), Limb(_point(origin), foot, 0.012, 0.009)]
        free = [(0, "start"), (0, "end"), (1, "end")]
        return BranchedShape(
            name, _limbs_with_ends(limbs, free, ends), (_point(origin),), (left, right, foot), 3
        )
    if name == "fork":
        start, stop = (-0.12, 0.0, 0.0), (0.10, 0.0, 0.0)
        j1, j2 = np.array([-0.04, 0.0, 0.0]), np.array([0.05, 0.0, 0.0])
        tip1 = j1 + 0.085 * _unit(0.5, np.sqrt(3) / 2, 0.0)
        tip2 = j2 + 0.07 * _unit(0.3, -0.6, 0.74)
        limbs = [
            Limb(start, stop, 0.018, 0.013),
            Limb(_point(j1), _point(tip1), 0.010, 0.008),
            Limb(_point(j2), _point(tip2), 0.009, 0.007),
        ]
        free = [(0, "start"), (0, "end"), (1, "end"), (2, "end")]
        return BranchedShape(
            name,
            _limbs_with_ends(limbs, free, ends),
            (_point(j1), _point(j2)),
            (start, stop, _point(tip1), _point(tip2)),
            5,
        )
    if name == "nozzle":
        left, right = (-0.09, 0.0, 0.0), (0.09, 0.0, 0.0)
        base = (0.02, 0.0, 0.0)
        tip = (0.02, 0.0, 0.022 + 0.025 - 0.005)
        limbs = [Limb(left, right, 0.022, 0.022), Limb(base, tip, 0.006, 0.005)]
        free = [(0, "start"), (0, "end"), (1, "end")]
        return BranchedShape(
            name, _limbs_with_ends(limbs, free, ends), (base,), (left, right, tip), 3
        )
    raise UnknownObjectError(
        f"unknown branched test object {name!r}; choose one of {', '.join(BRANCH_SHAPE_NAMES)}"
    )


BRANCH_SHAPE_NAMES = ("y", "t", "fork", "nozzle")
"""The branched test shapes of :func:`make_shape`."""


@dataclass
class BranchTruth:
    """Exact geometry of a :class:`BranchedShape`: normals, distance, area samples."""

    shape: BranchedShape
    _area: float | None = field(default=None, init=False, repr=False)

    def gradient(self, p: FloatArray) -> FloatArray:
        """``grad f`` (N, 3) at ``p`` (N, 3), central differences (module docstring)."""
        h = GRADIENT_STEP
        out = np.empty_like(p)
        for k in range(3):
            step = np.zeros(3)
            step[k] = h
            out[:, k] = (self.shape.f(p + step) - self.shape.f(p - step)) / (2.0 * h)
        return out

    def normal(self, p: ArrayLike) -> FloatArray:
        """Outward unit normals (N, 3) of the level sets at ``p`` (N, 3)."""
        g = self.gradient(np.asarray(p, dtype=float).reshape(-1, 3))
        return g / np.linalg.norm(g, axis=1, keepdims=True)

    def project(self, p: FloatArray, iterations: int = 8) -> FloatArray:
        """Points of ``f = 0`` reached from ``p`` (N, 3) by Newton steps along the gradient."""
        x = np.array(p, dtype=float)
        for _ in range(iterations):
            value = self.shape.f(x)
            g = self.gradient(x)
            x = x - (value / np.maximum(np.sum(g * g, axis=1), 1e-12))[:, None] * g
        return x

    def closest(self, q: ArrayLike, iterations: int = 12) -> FloatArray:
        """Closest surface points (N, 3) to ``q`` (N, 3) (closest-point iteration)."""
        q = np.asarray(q, dtype=float).reshape(-1, 3)
        x = self.project(q)
        for _ in range(iterations):
            n = self.normal(x)
            foot = q - np.sum((q - x) * n, axis=1)[:, None] * n
            x = self.project(foot, iterations=4)
        return x

    def distance(self, points: ArrayLike) -> FloatArray:
        """Unsigned distance (metres) from ``points`` (..., 3) to the surface."""
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 3)
        out = np.empty(len(flat))
        for lo in range(0, len(flat), 50_000):
            chunk = flat[lo : lo + 50_000]
            out[lo : lo + 50_000] = np.linalg.norm(chunk - self.closest(chunk), axis=1)
        return out.reshape(points.shape[:-1])

    def sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        """``n`` area-uniform surface points (n, 3) (module docstring)."""
        low, high = self.shape.bounds()
        voxel = 0.002
        axes = [np.arange(lo + 0.5 * voxel, hi, voxel) for lo, hi in zip(low, high, strict=True)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        # f is 1-Lipschitz: a voxel whose centre is farther than its half-diagonal plus the
        # shell from the surface holds no shell point.
        near = centres[np.abs(self.shape.f(centres)) < SHELL + 0.5 * np.sqrt(3) * voxel]
        out: list[FloatArray] = []
        count = 0
        while count < n:
            m = 200_000
            p = near[rng.integers(0, len(near), m)] + rng.uniform(-0.5, 0.5, (m, 3)) * voxel
            value = self.shape.f(p)
            p = p[np.abs(value) < SHELL]
            g = np.linalg.norm(self.gradient(p), axis=1)
            p = p[rng.random(len(p)) < np.clip(g, 0.0, 1.0)]
            out.append(self.project(p))
            count += len(p)
        return np.concatenate(out)[:n]

    def area(self, n: int = 400_000) -> float:
        """Surface area (square metres): shell volume / (2 * shell), by Monte Carlo over the
        voxels next to the surface (about 0.5 % standard error at the default ``n``)."""
        if self._area is None:
            rng = np.random.default_rng(12345)
            low, high = self.shape.bounds()
            voxel = 0.002
            axes = [
                np.arange(lo + 0.5 * voxel, hi, voxel) for lo, hi in zip(low, high, strict=True)
            ]
            centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            near = centres[np.abs(self.shape.f(centres)) < 1e-3 + 0.5 * np.sqrt(3) * voxel]
            p = near[rng.integers(0, len(near), n)] + rng.uniform(-0.5, 0.5, (n, 3)) * voxel
            value = np.abs(self.shape.f(p))
            g = np.linalg.norm(self.gradient(p), axis=1)
            inside = np.sum((value < 1e-3) * g)
            self._area = float(inside / n * len(near) * voxel**3 / 2e-3)
        return self._area


@dataclass(frozen=True)
class BranchedObject:
    """A sampled branched test object.

    :param name: shape name and end kind (``"y/lid"``).
    :param points: the scan (M, 3): noisy surface samples plus outliers, shuffled.
    :param surface_points: the noise-free samples (S, 3) before noise and outliers, on the
        surface to about 1e-12 m; ``normals`` their exact outward normals (S, 3).
    :param truth: the :class:`BranchTruth`.
    """

    name: str
    points: FloatArray
    surface_points: FloatArray
    normals: FloatArray
    truth: BranchTruth


def branched_object(
    name: str,
    ends: str = "dome",
    seed: int = 0,
    n_points: int = 20_000,
    noise: float = 0.0005,
    outlier_fraction: float = 0.003,
    density_contrast: float = 3.0,
    missing_patch: bool = False,
) -> BranchedObject:
    """A branched test object sampled as a scan.

    :param name: one of :data:`BRANCH_SHAPE_NAMES`; ``ends`` as :func:`make_shape`.
    :param seed: random seed (equal arguments give identical points).
    :param n_points: surface samples before patches and outliers (5k, 20k, 100k, ...).
    :param noise: Gaussian noise std (metres); ``outlier_fraction``, ``density_contrast``
        as :func:`~rolling_env.geometry.objects.builtin_object`.
    :param missing_patch: remove two patches (a disc of 0.8 radii on the side of the first
        limb's middle, facing away from the sensor, and a disc of 0.6 radii next to the
        first junction), as an incomplete scan leaves.
    """
    check_scan_arguments(n_points, noise)
    check_scan_options(outlier_fraction, density_contrast)
    shape = make_shape(name, ends)
    truth = BranchTruth(shape)
    rng = np.random.default_rng(seed)
    pool = truth.sample(int(n_points * (1 + density_contrast)), rng)
    normals = truth.normal(pool)
    if density_contrast > 1.0:
        facing = 0.5 + 0.5 * normals @ _VIEW_DIRECTION
        keep = rng.random(len(pool)) * density_contrast < 1.0 + (density_contrast - 1.0) * facing
        pool, normals = pool[keep], normals[keep]
    pool, normals = pool[:n_points], normals[:n_points]
    if missing_patch:
        limb = shape.limbs[0]
        a, b = np.asarray(limb.start), np.asarray(limb.end)
        mid = 0.5 * (a + b)
        axis = (b - a) / np.linalg.norm(b - a)
        away = -_VIEW_DIRECTION - (-_VIEW_DIRECTION @ axis) * axis
        away /= np.linalg.norm(away)
        radius = 0.5 * (limb.r_start + limb.r_end)
        spot = truth.closest((mid + 2.0 * radius * away)[None])[0]
        hole = np.linalg.norm(pool - spot, axis=1) < 0.8 * radius
        j = np.asarray(shape.junctions[0])
        up = np.cross(axis, _VIEW_DIRECTION)
        up /= np.linalg.norm(up)
        spot2 = truth.closest((j + 0.05 * up)[None])[0]
        hole |= np.linalg.norm(pool - spot2, axis=1) < 0.6 * radius
        pool, normals = pool[~hole], normals[~hole]
    points = add_scan_noise(pool, rng, noise, outlier_fraction)
    return BranchedObject(f"{name}/{ends}", points, pool, normals, truth)
