"""Seeded random elongated hand-held objects with exact ground truth (issue 14).

Each shape is a :class:`~rolling_env.geometry.objects.TubeShape`, like the built-in
carrot, banana and egg: a tube around a planar circular-arc centreline ``c(s)`` (arc length
``s`` in [0, L], metres) with a cross-section radius ``r(s, theta)`` in the centreline's
rotation-minimising frame. The radius is a product of three factors::

    r(s, theta) = r_max * body(x) * ends(x) * section(x, theta),        x = s / L
    body(x)     = (1 - taper * x) * (1 + bulge * sin(pi x)) / max_x(...)
    ends(x)     = cap(x / c_0, e_0) * cap((1 - x) / c_1, e_1)
    cap(d, e)   = (1 - (1 - d)^2)^e  for d < 1, else 1
    section     = 1 + sum_k a_k cos(k theta + phi_k + twist_k x),   k = 1..K

``cap`` closes each end, C^1 where it meets the body: ``e = 1/2`` gives a blunt, rounded
(elliptic) end, ``e = 1`` a pointed end with a finite cone angle. The section factor stays
in ``[1 - h, 1 + h]`` with ``h = sum_k a_k`` at most :attr:`ShapeDistribution.max_harmonic_sum`,
so every section is star-shaped about the centreline and the tube never self-intersects
(the centreline's bend radius is at least :attr:`ShapeDistribution.min_bend_to_radius`
times the largest radius).

:func:`random_shape` samples a scan-like cloud of a shape through
:func:`~rolling_env.geometry.objects.sample_shape` (the built-ins' sensor model: Gaussian
noise, view-dependent density, outliers, optional scan hole) and returns it with its
exact :class:`~rolling_env.geometry.objects.GroundTruth`; :func:`random_surface` fits it
through the real pipeline and the cache (:func:`~rolling_env.geometry.resolve_surface`).
Everything is deterministic in the seed. The distribution and its parameters are
documented in ``docs/geometry.md`` ("Random shapes").
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import GeometryError
from rolling_env.geometry.cache import resolve_surface
from rolling_env.geometry.fitted_surface import FittedSurface
from rolling_env.geometry.objects import BuiltinObject, GroundTruth, TubeShape, sample_shape

FloatArray = NDArray[np.float64]

Interval = tuple[float, float]


@dataclass(frozen=True)
class ShapeDistribution:
    """The distribution of :func:`draw_shape` (lengths in metres, angles in radians).

    Every ``(low, high)`` pair is drawn uniformly.

    :param length: centreline arc length ``L``.
    :param aspect: largest radius over length, ``r_max / L`` (before clipping to
        ``max_radius``); at most 0.25 keeps the object at least twice as long as thick.
    :param max_radius: clip range of the largest radius ``r_max`` (grip sizes).
    :param straight_probability: chance of a straight centreline.
    :param bend_angle: total turning angle ``L / R_bend`` of a bent centreline.
    :param min_bend_to_radius: smallest ratio of bend radius to ``r_max`` (the bend angle is
        reduced to respect it).
    :param taper: linear thinning of the body towards ``s = L`` (0: none).
    :param bulge: extra mid-body thickness (0: none).
    :param pointed_probability: chance, per end, of a pointed (else blunt) end.
    :param blunt_cap: length of a blunt end cap relative to the radius there.
    :param pointed_cap: length of a pointed end cap relative to ``L``.
    :param n_harmonics: section harmonics ``K`` (orders 1..K).
    :param harmonic_amplitude: ``a_k`` is drawn from ``[0, harmonic_amplitude / k]``.
    :param max_harmonic_sum: the ``a_k`` are scaled down so that ``sum_k a_k`` is at most this.
    :param twist: per-harmonic phase change ``twist_k`` from one end to the other.
    """

    length: Interval = (0.06, 0.22)
    aspect: Interval = (0.06, 0.22)
    max_radius: Interval = (0.006, 0.035)
    straight_probability: float = 0.3
    bend_angle: Interval = (0.2, 1.4)
    min_bend_to_radius: float = 4.0
    taper: Interval = (0.0, 0.6)
    bulge: Interval = (0.0, 0.15)
    pointed_probability: float = 0.5
    blunt_cap: Interval = (0.8, 1.5)
    pointed_cap: Interval = (0.12, 0.3)
    n_harmonics: int = 4
    harmonic_amplitude: float = 0.08
    max_harmonic_sum: float = 0.18
    twist: Interval = (-1.0, 1.0)

    def __post_init__(self) -> None:
        intervals = {
            "length": (self.length, 1e-3, 100.0),
            "aspect": (self.aspect, 1e-3, 0.25),
            "max_radius": (self.max_radius, 1e-4, 10.0),
            "bend_angle": (self.bend_angle, 0.0, np.pi),
            "taper": (self.taper, 0.0, 0.9),
            "bulge": (self.bulge, 0.0, 1.0),
            "blunt_cap": (self.blunt_cap, 0.1, 5.0),
            "pointed_cap": (self.pointed_cap, 0.01, 0.4),
            "twist": (self.twist, -2.0 * np.pi, 2.0 * np.pi),
        }
        for name, (pair, lowest, highest) in intervals.items():
            low, high = (float(x) for x in pair)
            if not (lowest <= low <= high <= highest):
                raise GeometryError(
                    f"ShapeDistribution.{name} must be (low, high) with {lowest:g} <= low <= "
                    f"high <= {highest:g}, got ({low:g}, {high:g})"
                )
        for name, value in (
            ("straight_probability", self.straight_probability),
            ("pointed_probability", self.pointed_probability),
        ):
            if not 0.0 <= value <= 1.0:
                raise GeometryError(f"ShapeDistribution.{name} must be in [0, 1], got {value:g}")
        if not (isinstance(self.n_harmonics, int) and 0 <= self.n_harmonics <= 16):
            raise GeometryError(
                f"ShapeDistribution.n_harmonics must be an integer in [0, 16], "
                f"got {self.n_harmonics!r}"
            )
        if not 0.0 <= self.harmonic_amplitude <= 0.5:
            raise GeometryError(
                "ShapeDistribution.harmonic_amplitude must be in [0, 0.5], "
                f"got {self.harmonic_amplitude:g}"
            )
        if not 0.0 <= self.max_harmonic_sum <= 0.5:
            raise GeometryError(
                "ShapeDistribution.max_harmonic_sum must be in [0, 0.5] (sections stay "
                f"star-shaped and at least half the body radius), got {self.max_harmonic_sum:g}"
            )
        if not self.min_bend_to_radius >= 2.0:
            raise GeometryError(
                "ShapeDistribution.min_bend_to_radius must be >= 2 (the inside of the bend "
                f"must not fold), got {self.min_bend_to_radius:g}"
            )


DEFAULT_DISTRIBUTION = ShapeDistribution()
"""The distribution used when none is given (documented in docs/geometry.md)."""


@dataclass(frozen=True)
class ShapeParameters:
    """One drawn shape (lengths in metres, angles in radians); see the module docstring.

    :param length: centreline arc length ``L``.
    :param max_radius: largest radius ``r_max`` of the body.
    :param bend_radius: centreline bend radius (``inf``: straight).
    :param taper, bulge: body profile factors.
    :param ends: ``("blunt" | "pointed", "blunt" | "pointed")`` at ``s = 0`` and ``s = L``.
    :param cap_fractions: end-cap lengths ``(c_0, c_1)`` as fractions of ``L``.
    :param amplitudes: section harmonic amplitudes ``a_1..a_K`` (relative to the radius).
    :param phases: phases ``phi_k``; ``twists`` the phase changes ``twist_k`` over ``L``.
    """

    length: float
    max_radius: float
    bend_radius: float
    taper: float
    bulge: float
    ends: tuple[str, str]
    cap_fractions: tuple[float, float]
    amplitudes: tuple[float, ...]
    phases: tuple[float, ...]
    twists: tuple[float, ...]

    def body(self, x: FloatArray) -> FloatArray:
        """Body profile in [0, 1] at ``x = s / L`` in [0, 1] (largest value 1)."""
        x = np.asarray(x, dtype=np.float64)
        return _body(x, self.taper, self.bulge) / _body_peak(self.taper, self.bulge)

    def ends_factor(self, x: FloatArray) -> FloatArray:
        """End-cap factor in [0, 1] at ``x = s / L``: 0 at both ends, 1 on the body."""
        x = np.asarray(x, dtype=np.float64)
        first = _cap(x / self.cap_fractions[0], _CAP_EXPONENT[self.ends[0]])
        last = _cap((1.0 - x) / self.cap_fractions[1], _CAP_EXPONENT[self.ends[1]])
        return first * last

    def section(self, x: FloatArray, theta: FloatArray) -> FloatArray:
        """Section factor ``1 + sum_k a_k cos(k theta + phi_k + twist_k x)``, any shape."""
        x, theta = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(theta, np.float64))
        factor = np.ones_like(x)
        for k, (a, phi, tw) in enumerate(zip(self.amplitudes, self.phases, self.twists), 1):
            factor = factor + a * np.cos(k * theta + phi + tw * x)
        return factor

    def radius(self, s: FloatArray, theta: FloatArray) -> FloatArray:
        """Exact section radius ``r(s, theta)`` (metres), 0 at ``s = 0`` and ``s = L``."""
        x = np.clip(np.asarray(s, dtype=np.float64) / self.length, 0.0, 1.0)
        return self.max_radius * self.body(x) * self.ends_factor(x) * self.section(x, theta)

    def shape(self, name: str = "random") -> TubeShape:
        """The :class:`TubeShape` of these parameters (for sampling and ground truth)."""
        return TubeShape(name, self.length, self.bend_radius, self.radius)


_CAP_EXPONENT = {"blunt": 0.5, "pointed": 1.0}


def _body(x: FloatArray, taper: float, bulge: float) -> FloatArray:
    return (1.0 - taper * x) * (1.0 + bulge * np.sin(np.pi * x))


def _body_peak(taper: float, bulge: float) -> float:
    """Largest value of :func:`_body` on [0, 1] (dense grid: the profile is smooth)."""
    return float(np.max(_body(np.linspace(0.0, 1.0, 1001), taper, bulge)))


def _cap(d: FloatArray, exponent: float) -> FloatArray:
    """``(1 - (1 - d)^2)^e`` for ``d`` in [0, 1), 1 beyond: C^1 where it meets the body."""
    d = np.clip(d, 0.0, 1.0)
    return (1.0 - (1.0 - d) ** 2) ** exponent


def draw_shape(
    rng: np.random.Generator, distribution: ShapeDistribution = DEFAULT_DISTRIBUTION
) -> ShapeParameters:
    """Draw one shape's parameters from ``distribution`` (see :class:`ShapeDistribution`)."""
    dist = distribution

    def uniform(pair: Interval) -> float:
        return float(rng.uniform(pair[0], pair[1]))

    length = uniform(dist.length)
    max_radius = float(np.clip(uniform(dist.aspect) * length, *dist.max_radius))
    bend_angle = uniform(dist.bend_angle)
    straight = rng.random() < dist.straight_probability
    bend_angle = min(bend_angle, length / (dist.min_bend_to_radius * max_radius))
    bend_radius = np.inf if straight or bend_angle <= 0.0 else length / bend_angle
    taper, bulge = uniform(dist.taper), uniform(dist.bulge)
    ends = tuple("pointed" if rng.random() < dist.pointed_probability else "blunt" for _ in "01")
    peak = _body_peak(taper, bulge)
    caps = []
    for end, x in zip(ends, (0.0, 1.0)):
        if end == "blunt":  # relative to the body radius at that end
            end_radius = max_radius * float(_body(np.array(x), taper, bulge)) / peak
            caps.append(uniform(dist.blunt_cap) * end_radius / length)
        else:
            caps.append(uniform(dist.pointed_cap))
    scale = min(1.0, 0.8 / (caps[0] + caps[1]))  # the caps leave a body between them
    amplitudes = rng.uniform(0.0, dist.harmonic_amplitude, dist.n_harmonics) / np.arange(
        1, dist.n_harmonics + 1
    )
    total = float(np.sum(amplitudes))
    if total > dist.max_harmonic_sum:
        amplitudes *= dist.max_harmonic_sum / total
    phases = rng.uniform(-np.pi, np.pi, dist.n_harmonics)
    twists = rng.uniform(dist.twist[0], dist.twist[1], dist.n_harmonics)
    return ShapeParameters(
        length=length,
        max_radius=max_radius,
        bend_radius=float(bend_radius),
        taper=taper,
        bulge=bulge,
        ends=(ends[0], ends[1]),
        cap_fractions=(caps[0] * scale, caps[1] * scale),
        amplitudes=tuple(float(a) for a in amplitudes),
        phases=tuple(float(p) for p in phases),
        twists=tuple(float(t) for t in twists),
    )


@dataclass(frozen=True)
class RandomObject(BuiltinObject):
    """A sampled random shape: ``points``, exact ``truth`` and the drawn ``parameters``."""

    parameters: ShapeParameters | None = None


def random_shape(
    seed: int,
    distribution: ShapeDistribution = DEFAULT_DISTRIBUTION,
    n_points: int = 20_000,
    noise: float = 0.0005,
    outlier_fraction: float = 0.003,
    density_contrast: float = 3.0,
    missing_patch: bool = False,
) -> RandomObject:
    """Random shape number ``seed``, sampled as a simulated scan, with its ground truth.

    The shape depends only on ``seed`` and ``distribution``; the scan sampling (arguments
    as :func:`~rolling_env.geometry.objects.builtin_object`) uses an independent stream of
    the same seed, so changing ``n_points`` or ``noise`` does not change the shape.

    :param seed: non-negative integer.
    :return: :class:`RandomObject` named ``"random-<seed>"``; ``points`` (M, 3) in metres.
    """
    if not (isinstance(seed, int | np.integer) and not isinstance(seed, bool) and seed >= 0):
        shown = seed if isinstance(seed, int | np.integer) else repr(seed)
        raise GeometryError(f"seed must be a non-negative integer, got {shown}")
    shape_stream, scan_stream = np.random.SeedSequence(int(seed)).spawn(2)
    parameters = draw_shape(np.random.default_rng(shape_stream), distribution)
    name = f"random-{int(seed)}"
    shape = parameters.shape(name)
    scan_seed = int(scan_stream.generate_state(1)[0])
    points = sample_shape(
        shape, scan_seed, n_points, noise, outlier_fraction, density_contrast, missing_patch
    )
    return RandomObject(name, points, GroundTruth(shape), int(seed), noise, parameters)


SAMPLING_OPTIONS = ("n_points", "noise", "outlier_fraction", "density_contrast", "missing_patch")
"""Keyword options of :func:`random_shape` that :func:`random_surface` passes on."""


def random_surface(
    seed: int,
    distribution: ShapeDistribution = DEFAULT_DISTRIBUTION,
    cache_dir: str | os.PathLike[str] | None = None,
    **options: Any,
) -> FittedSurface:
    """The fitted surface of random shape ``seed``, through the real pipeline and the cache.

    Samples :func:`random_shape` and fits the cloud with
    :func:`~rolling_env.geometry.resolve_surface`; the report's source is ``"random-<seed>"``.

    :param options: :data:`SAMPLING_OPTIONS` for :func:`random_shape`; the others are fit
        options.
    """
    sample_opts = {k: v for k, v in options.items() if k in SAMPLING_OPTIONS}
    fit_opts = {k: v for k, v in options.items() if k not in SAMPLING_OPTIONS}
    obj = random_shape(seed, distribution, **sample_opts)
    return resolve_surface(obj.points, cache_dir=cache_dir, source=obj.name, **fit_opts)
