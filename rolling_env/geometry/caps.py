"""The whole object: the fitted tube plus one radial cap chart at each of its ends.

The paper's tube ``X(u, v) = C(v) + R(u, v) e(u, v)`` stops short of the object's ends (a
tip, a pole, a lid). Each end is star-shaped from a centre on the axis about one local
radius inside it, so it becomes one :class:`~rolling_env.atlas.radial.RadialChart`
``X = c + r(a, b) d(a, b)`` whose radius is fitted here (:class:`~.cap_spline.SplineRadius`).

Per end (``"start"`` at ``v_min``, ``"end"`` at ``v_max``) :func:`fit_cap`:

1. **Where the tube stops** (:func:`tube_stop`): walking from the middle of the tube towards
   the end, the tube is trusted while its side stays moderately sloped (``|dR/dt|`` at most
   ``tan(max_tube_slope_deg)`` around the whole section: beyond it the section is an end
   seen edge-on and the tube bends into it) and its slices pass the fit's per-slice error
   limit. The tube's trusted range ends there, a small ``stop_margin`` of the local radius
   before the first failing place.
2. **The cap's frame**: the axis ``t`` is the skeleton tangent at the stop, pointing out of
   the tube; the centre ``c`` lies on the axis ``rho_s / tan(stop_angle_deg)`` behind the
   stop plane (``rho_s`` the tube's mean radius there), so the tube's stop circle is seen at
   ``stop_angle_deg`` from the axis and everything beyond it at smaller angles.
3. **The data**: the cloud points seen from ``c`` within ``fit_angle_deg`` of the axis whose
   foot on the skeleton lies beyond the centre (the end's points plus the tube's last
   slices: the overlap), and points of the fitted tube over that overlap band, so that cap
   and tube agree where both are trusted.
4. **The radius**: a penalised tensor B-spline of the gnomonic coordinates
   (:func:`~.cap_spline.fit_spline_radius`), exact first and second derivatives.
5. **The trusted cone** ``max_angle``: ``max_angle_deg`` (the overlap then reaches
   ``rho_s (1/tan(stop) - 1/tan(max))`` down the tube), reduced where the fitted chart
   grazes its rays (a ray from ``c`` meeting the surface at more than ``max_graze_deg`` from
   its normal: not star-shaped there) or leaves the data.

:func:`fit_atlas_charts` runs the tube fit (:func:`~.fit.fit_surface`, unchanged), trims the
tube to its trusted range and fits both caps; :mod:`.cap_quality` judges each cap against
the estimated sensor noise and measures coverage.

Lengths in metres, angles in degrees where the name says ``_deg``.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.atlas.radial import RadialChart
from rolling_env.errors import FitQualityError, FitQualityWarning, GeometryError
from rolling_env.geometry.cap_quality import (
    check_cap,
    measure_cap,
    systematic_slice_error,
    trimmed_tube_problems,
)
from rolling_env.geometry.cap_spline import SplineRadius, fit_spline_radius
from rolling_env.geometry.fit import clean_cloud, fit_options, fit_surface
from rolling_env.geometry.fitted_surface import FittedSurface
from rolling_env.geometry.quality import local_limits

FloatArray = NDArray[np.float64]

CAP_OPTIONS: dict[str, Any] = {
    "max_tube_slope_deg": 40.0,
    "stop_margin": 0.1,
    "min_stop_noise": 5.0,
    "stop_angle_deg": 55.0,
    "max_angle_deg": 72.0,
    "fit_angle_deg": 77.0,
    "max_graze_deg": 84.0,
    "spline_bases": None,
    "cap_max_error_p95": 1e-3,
    "cap_max_noise_ratio": 2.0,
    "cap_min_support": 0.8,
    "min_cap_points": 40,
}
"""Options of the cap fit (see the module docstring); ``spline_bases`` None sizes the
spline from the number of cap points (:func:`spline_size`); the ``cap_*`` options are the
quality gate's (:func:`~.cap_quality.check_cap`)."""


END_ZONE = 0.2
"""Fraction of the tube's length at each end where a misfitting slice stops the tube."""


def cap_options(**options: Any) -> dict[str, Any]:
    """:data:`CAP_OPTIONS` updated with ``options``; unknown names or bad values raise
    :class:`GeometryError`."""
    unknown = sorted(set(options) - set(CAP_OPTIONS))
    if unknown:
        raise GeometryError(
            f"unknown cap option(s) {', '.join(map(repr, unknown))}; valid options: "
            f"{', '.join(sorted(CAP_OPTIONS))}"
        )
    merged = {**CAP_OPTIONS, **options}
    angles = [merged[k] for k in ("stop_angle_deg", "max_angle_deg", "fit_angle_deg")]
    if not all(isinstance(x, int | float) and math.isfinite(x) for x in angles) or not (
        10.0 <= angles[0] < angles[1] <= angles[2] < 89.0
    ):
        raise GeometryError(
            "cap angles must satisfy 10 <= stop_angle_deg < max_angle_deg <= fit_angle_deg "
            f"< 89 degrees, got {angles}"
        )
    if not 5.0 <= float(merged["max_tube_slope_deg"]) <= 85.0:
        raise GeometryError(
            f"max_tube_slope_deg must lie in [5, 85], got {merged['max_tube_slope_deg']!r}"
        )
    bases = merged["spline_bases"]
    if bases is not None and not (isinstance(bases, int) and 6 <= bases <= 120):
        raise GeometryError(f"spline_bases must be None or an integer in [6, 120], got {bases!r}")
    return merged


def spline_size(n_points: int) -> int:
    """Bases per axis of a cap spline for ``n_points`` cap points: about 2 points per
    basis, between 28 and 48. The penalty (its weight chosen on held-out points) keeps a
    fine grid from fitting noise, while a coarse one cannot follow a tip or a rim: on the
    carrot's tip (360 points) 16 bases leave a 2.1 mm neighbour-averaged error, 30 bases
    0.7 mm and 40 bases 0.45 mm."""
    return int(np.clip(round(math.sqrt(n_points / 2.0)), 28, 48))


@dataclass
class CapFit:
    """One fitted end of the object.

    :param end: ``"start"`` (at the tube's ``v_min``) or ``"end"`` (at ``v_max``).
    :param chart: the :class:`RadialChart` (trusted within ``chart.max_angle``).
    :param radius: its fitted :class:`SplineRadius`.
    :param t_stop: arc length (metres) along the skeleton where the tube stops.
    :param stop_radius: the tube's mean radius there (metres); ``stop_depth`` the
        distance from the centre forward to the stop plane (metres).
    :param points: (M, 3) the cloud points the cap was fitted to (the overlap included).
    :param smoothing: the relative spline smoothing chosen.
    :param notes: remarks (a reduced trusted cone, ...).
    :param quality: the gate's measurements (:class:`~.cap_quality.CapQuality`), set by
        :func:`fit_atlas_charts`.
    """

    end: str
    chart: RadialChart
    radius: SplineRadius
    t_stop: float
    stop_radius: float
    stop_depth: float
    points: FloatArray
    smoothing: float
    notes: list[str] = field(default_factory=list)
    quality: Any = None


@dataclass
class AtlasFit:
    """The tube and caps of one object.

    :param tube: the tube trimmed to its trusted range (same coefficients and skeleton as
        ``full_tube``, narrower ``v_range``).
    :param full_tube: the :func:`fit_surface` result, unchanged.
    :param caps: the fitted caps (an end whose cap was refused with ``strict=False`` is
        missing; its reason is in ``refused``).
    :param cloud: the cleaned cloud (N, 3) the charts were fitted to.
    :param noise: the tube fit's noise estimate (metres).
    :param refused: end -> the refusal message, for caps left out.
    :param timings: seconds per stage.
    """

    tube: FittedSurface
    full_tube: FittedSurface
    caps: list[CapFit]
    cloud: FloatArray
    noise: float
    refused: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def charts(self) -> list[Any]:
        """The charts: the tube (a :class:`FittedSurface`) then the caps' radial charts."""
        return [self.tube, *(cap.chart for cap in self.caps)]


def _slopes(surface: FittedSurface, v: FloatArray) -> FloatArray:
    """Largest ``|dR/dt|`` around each section at ``v`` (K,)."""
    u = np.linspace(-np.pi, np.pi, 48, endpoint=False)
    r_v = surface.radius(u[None, :], v[:, None], dv=1)
    return np.max(np.abs(r_v), axis=1) / surface.alpha


def _mean_radius(surface: FittedSurface, v: ArrayLike) -> FloatArray:
    return np.asarray(surface.fourier_coefficients(np.asarray(v, dtype=float))[..., 0])


def tube_stop(surface: FittedSurface, end: str, opts: dict[str, Any]) -> float:
    """Arc length (metres) where the tube's trusted range stops at ``end`` (see step 1).

    :raises GeometryError: the tube is nowhere regular (steep over its whole length).
    """
    v0, v1 = surface.v_range
    v = np.linspace(v0, v1, 401)
    ok = _slopes(surface, v) <= math.tan(math.radians(opts["max_tube_slope_deg"]))
    # A cap seen from a centre closer to its surface than a few noise deviations is noise.
    ok &= _mean_radius(surface, v) >= opts["min_stop_noise"] * float(surface.report.noise)
    report = surface.report
    slice_v = np.asarray(report.slice_v, dtype=float)
    slice_p95 = np.asarray(report.slice_error_p95, dtype=float)
    if slice_v.size and slice_p95.size == slice_v.size:
        limits = local_limits(
            _mean_radius(surface, np.clip(slice_v, v0, v1)),
            float(report.options.get("max_relative_error_p95", 0.03)),
            float(report.options.get("max_error_p95", 1e-3)),
            6e-4,
        )
        # Only misfits near an end stop the tube (it bends into the end there); one in
        # the middle is the tube gate's to judge (trimmed_tube_problems).
        position = (slice_v - v0) / max(v1 - v0, 1e-12)
        near_end = (position < END_ZONE) if end == "start" else (position > 1.0 - END_ZONE)
        # Over the limit and clearly worse than the tube's typical slice: with 1 mm noise
        # every slice reads about 0.6 mm, which is the noise, not an end.
        typical = 1.5 * float(np.nanmedian(slice_p95)) if np.any(np.isfinite(slice_p95)) else 0.0
        worse = np.nan_to_num(slice_p95, nan=0.0) > np.maximum(limits, typical)
        worse |= systematic_slice_error(report) > float(report.options.get("max_error_p95", 1e-3))
        bad = np.flatnonzero(worse & near_end)
        if bad.size:
            nearest = np.abs(v[:, None] - slice_v[bad][None, :]).min(axis=1)
            ok &= nearest > 0.5 * float(np.median(np.diff(slice_v)))
    middle = v.size // 2
    if not ok[middle]:
        good = np.flatnonzero(ok)
        if good.size == 0:
            raise GeometryError(
                "the tube is steep or misfitted over its whole length (|dR/dt| above "
                f"tan({opts['max_tube_slope_deg']:g} deg) everywhere): no place to join caps"
            )
        middle = int(good[np.argmin(np.abs(good - middle))])
    if end == "end":
        bad_after = np.flatnonzero(~ok[middle:])
        i = middle + (bad_after[0] - 1 if bad_after.size else v.size - 1 - middle)
    else:
        bad_before = np.flatnonzero(~ok[: middle + 1])
        i = bad_before[-1] + 1 if bad_before.size else 0
    t = float(v[i] * surface.alpha)
    margin = opts["stop_margin"] * float(_mean_radius(surface, v[i]))
    lo, hi = v0 * surface.alpha, v1 * surface.alpha
    if end == "end":
        return float(np.clip(t - margin if bad_after.size else t, lo, hi))
    return float(np.clip(t + margin if bad_before.size else t, lo, hi))


def _overlap_samples(surface: FittedSurface, t_from: float, t_to: float, n: int) -> FloatArray:
    """About ``n`` points of the fitted tube over arc lengths ``[t_from, t_to]`` (metres)."""
    n_v = max(2, int(math.sqrt(n / 6.0)))
    n_u = max(8, n // n_v)
    v = np.linspace(t_from, t_to, n_v) / surface.alpha
    u = np.linspace(-np.pi, np.pi, n_u, endpoint=False)
    return surface.point(u[None, :], v[:, None]).reshape(-1, 3)


def _graze_limit(chart: RadialChart, max_angle: float, max_graze: float) -> float:
    """Largest angle (radians, <= ``max_angle``) within which the chart's rays meet its
    surface at most ``max_graze`` (radians) from the normal (star-shaped there)."""
    theta = np.linspace(0.0, max_angle, 60)
    phi = np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False)
    rho = np.tan(theta)[:, None]
    a, b = rho * np.cos(phi)[None, :], rho * np.sin(phi)[None, :]
    jet = chart.embedding_derivatives(a, b)
    normal = np.cross(jet.x_u, jet.x_v)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    ray = jet.x - chart.centre
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    r = chart.radius.jet(a, b)[0]
    fine = (np.sum(normal * ray, axis=-1) >= math.cos(max_graze)) & (r > 0)
    row_ok = np.all(fine, axis=1)
    if row_ok.all():
        return max_angle
    first_bad = int(np.argmin(row_ok))
    return float(theta[max(first_bad - 1, 0)])


def fit_cap(surface: FittedSurface, cloud: FloatArray, end: str, **options: Any) -> CapFit:
    """Fit the radial cap chart of one end of a fitted tube (steps of the module docstring).

    :param surface: the tube (a :func:`fit_surface` result).
    :param cloud: the cleaned point cloud (N, 3), metres.
    :param end: ``"start"`` or ``"end"``.
    :param options: see :data:`CAP_OPTIONS`.
    :raises GeometryError: a bad ``end``; :class:`~rolling_env.errors.FitQualityError` no or
        too few points beyond the tube's end, or no star-shaped cap.
    """
    if end not in ("start", "end"):
        raise GeometryError(f"end must be 'start' or 'end', got {end!r}")
    opts = cap_options(**options)
    curve = surface.curve
    t_stop = tube_stop(surface, end, opts)
    sign = 1.0 if end == "end" else -1.0
    tangent = sign * curve.frame(np.array([t_stop]))[0][0]
    stop_point = curve.position(np.array([t_stop]))[0]
    rho_s = float(_mean_radius(surface, t_stop / surface.alpha))
    depth = rho_s / math.tan(math.radians(opts["stop_angle_deg"]))
    centre = stop_point - depth * tangent
    t_centre = t_stop - sign * depth
    fit_angle = math.radians(opts["fit_angle_deg"])

    foot = curve.project(cloud)[0]
    beyond = sign * (foot - t_centre) > 0.0
    offset = cloud - centre
    along = offset @ tangent
    distance = np.linalg.norm(offset, axis=1)
    seen = along > math.cos(fit_angle) * distance
    mine = cloud[beyond & seen]
    # The end's face: points seen well inside the stop circle (an open, cut-off tube has
    # points beyond the stop only along its wall, near the stop angle).
    face_angle = math.radians(opts["stop_angle_deg"] - 15.0)
    on_face = int(np.count_nonzero(beyond & (along > math.cos(face_angle) * distance)))
    where = f"the {end} of the tube (t = {t_stop * 1e3:.1f} mm of {curve.length * 1e3:.1f} mm)"
    if on_face < opts["min_cap_points"]:
        raise FitQualityError(
            f"only {on_face} points lie on the end beyond {where} (within "
            f"{math.degrees(face_angle):.0f} degrees of its axis; need "
            f"{opts['min_cap_points']}): the scan is open there (the end was cut off or not "
            "scanned), so there is no cap to fit; scan the end or leave it out (strict=False)",
            None,
            surface,
        )
    # The tube over the overlap band (from the centre's foot to the stop), as extra data
    # about as dense as the cloud's points there.
    band_lo, band_hi = sorted((max(0.0, min(curve.length, t_centre)), t_stop))
    in_band = int(np.count_nonzero(sign * (foot[beyond & seen] - t_stop) <= 0.0))
    tube_points = _overlap_samples(surface, band_lo, band_hi, max(in_band, 200))
    tube_offset = tube_points - centre
    tube_seen = tube_offset @ tangent > math.cos(fit_angle) * np.linalg.norm(tube_offset, axis=1)
    data = np.concatenate([mine, tube_points[tube_seen]])
    weights = np.concatenate([np.ones(len(mine)), np.full(np.count_nonzero(tube_seen), 0.5)])

    chart0 = RadialChart(centre, tangent, _Constant(1.0), 0.5 * math.pi - 1e-6, name="tmp")
    a, b = chart0.inverse(data)
    r = np.linalg.norm(data - centre, axis=1)
    half_width = fit_angle * 1.02
    n = opts["spline_bases"] or spline_size(len(data))
    radius, lam = fit_spline_radius(a, b, r, half_width, n, weights)
    max_angle = math.radians(opts["max_angle_deg"])
    chart = RadialChart(centre, tangent, radius, max_angle, reference=chart0.frame[0], name="tmp")
    notes: list[str] = []
    limit = _graze_limit(chart, max_angle, math.radians(opts["max_graze_deg"]))
    stop_angle = math.radians(opts["stop_angle_deg"])
    if limit < stop_angle + math.radians(5.0):
        raise FitQualityError(
            f"the cap at {where} is not star-shaped from its centre on the axis: rays from it "
            f"graze the fitted surface at {math.degrees(limit):.0f} degrees from the axis, "
            f"before the tube's stop at {opts['stop_angle_deg']:g} degrees (a recess, a "
            "fold or a second wall in the end); crop the scan before that end",
            None,
            surface,
        )
    if limit < max_angle:
        notes.append(
            f"trusted cone reduced from {opts['max_angle_deg']:g} to "
            f"{math.degrees(limit):.1f} degrees (rays graze the surface beyond)"
        )
    chart = RadialChart(
        centre, tangent, radius, limit, reference=chart0.frame[0], name=f"cap-{end}"
    )
    return CapFit(end, chart, radius, t_stop, rho_s, depth, mine, lam, notes)


@dataclass(frozen=True)
class _Constant:
    """``r = value``: a placeholder radius for the frame and inverse of a chart."""

    value: float

    def jet(
        self, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        zero = np.zeros(np.broadcast(a, b).shape)
        return zero + self.value, zero, zero, zero, zero, zero


def trimmed_tube(surface: FittedSurface, t_range: tuple[float, float]) -> FittedSurface:
    """The same tube over the arc lengths ``t_range`` (metres) only (a narrower v_range)."""
    v_range = (t_range[0] / surface.alpha, t_range[1] / surface.alpha)
    tube = FittedSurface(
        surface.breaks, surface.coefficients, surface.alpha, v_range, surface.curve, surface.report
    )
    return tube


def fit_end_caps(
    full: FittedSurface,
    cloud: FloatArray,
    ends: tuple[str, ...],
    cap_opts: dict[str, Any],
    strict: bool,
    source: str,
) -> tuple[list[CapFit], dict[str, str], FittedSurface]:
    """The gated caps of a fitted tube at ``ends`` and the tube trimmed to their stops.

    Each end gets a :func:`fit_cap` judged by :func:`~.cap_quality.check_cap`; a refused
    cap raises (``strict``) or is left out with its reason (and a warning). Used by
    :func:`fit_atlas_charts` (both ends) and by the branched atlas (the leaf ends).

    :param full: the tube (a :func:`fit_surface` or branch tube fit).
    :param cloud: the cleaned points (N, 3) the caps are fitted to (metres).
    :param ends: some of ``"start"``, ``"end"``.
    :param cap_opts: :func:`cap_options` output.
    :return: the caps, end -> refusal message, and the tube trimmed at the caps' stops.
    """
    caps: list[CapFit] = []
    refused: dict[str, str] = {}
    stops: dict[str, float] = {}
    for end in ends:
        try:
            fitted = fit_cap(full, cloud, end, **cap_opts)
            fitted.quality = measure_cap(fitted, cloud, full.report.noise)
            problems = check_cap(fitted.quality, cap_opts)
            if problems:
                raise FitQualityError(
                    f"the cap at the {end} of {source} is not trustworthy: {problems}",
                    fitted.quality,
                    full,
                )
            caps.append(fitted)
            stops[end] = fitted.t_stop
        except FitQualityError as error:
            if strict:
                raise
            refused[end] = str(error)
            warnings.warn(str(error), FitQualityWarning, stacklevel=2)
    t0, t1 = (v * full.alpha for v in full.v_range)
    return caps, refused, trimmed_tube(full, (stops.get("start", t0), stops.get("end", t1)))


def fit_atlas_charts(
    points: ArrayLike,
    *,
    strict: bool = True,
    cap: dict[str, Any] | None = None,
    **options: Any,
) -> AtlasFit:
    """The whole object's charts: the tube of :func:`fit_surface` plus a cap at each end.

    :func:`fit_surface` runs unchanged (its options pass through; ``strict`` is applied to
    the tube after trimming it to its trusted range, so an end the tube alone bends into
    no longer refuses the fit), then each end gets a :func:`fit_cap` judged by
    :func:`~.cap_quality.check_cap`.

    :param points: (N, 3) metres.
    :param strict: raise :class:`~rolling_env.errors.FitQualityError` for a tube or a cap
        below its quality thresholds (else warn and leave that cap out).
    :param cap: cap options (:data:`CAP_OPTIONS`).
    :param options: :func:`fit_surface` options.
    :return: the :class:`AtlasFit`.
    """
    cap_opts = cap_options(**(cap or {}))
    timings: dict[str, float] = {}
    start = time.perf_counter()
    options = dict(options)
    source = str(options.get("source", "array"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitQualityWarning)
        full = fit_surface(points, **{**options, "strict": False})
    timings["tube"] = time.perf_counter() - start
    opts = fit_options(**{k: v for k, v in options.items() if k not in ("progress", "source")})
    cloud, _ = clean_cloud(points, opts)
    stage = time.perf_counter()
    caps, refused, tube = fit_end_caps(full, cloud, ("start", "end"), cap_opts, strict, source)
    timings["caps"] = time.perf_counter() - stage
    problems = trimmed_tube_problems(full, tube)
    if problems:
        message = f"the tube of {source} is not trustworthy over its trusted range: {problems}"
        if strict:
            raise FitQualityError(message, None, full)
        warnings.warn(message, FitQualityWarning, stacklevel=2)
    timings["total"] = time.perf_counter() - start
    return AtlasFit(tube, full, caps, cloud, float(full.report.noise), refused, timings)
