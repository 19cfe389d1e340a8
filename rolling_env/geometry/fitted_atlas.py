"""The fitted object as one :class:`~rolling_env.atlas.Atlas`: the tube and blended caps.

:func:`atlas_from_fit` turns an :class:`~.caps.AtlasFit` into an atlas that is one C^2
surface: the tube chart (:class:`~rolling_env.atlas.TubeChart` over ``fit.tube``) and, at
each fitted end, a :class:`~.blended_cap.BlendedCapChart` whose radius is the fitted spline
near the axis and the tube itself beyond ``theta_b`` (:mod:`.blended_cap`). The angles, per
cap (from its centre ``c`` and axis ``t``; the tube's stop section is seen at about
``stop_angle_deg`` = 55 degrees, :data:`~.caps.CAP_OPTIONS`):

- ``theta_a`` = the stop section's largest angle + :data:`BLEND_START_DEG`: inside it the
  cap is the spline; the rays beyond it meet the tube within its trusted (trimmed) range;
- ``theta_b`` = ``theta_a`` + ``blend_deg``: beyond it the cap is the tube exactly;
- the tube is trusted up to the section whose smallest angle is ``theta_b`` +
  :data:`TUBE_END_DEG`, so the tube chart is never used where the two differ;
- the cap is trusted to ``cap_max_deg`` (default 80 degrees: beyond ``theta_b`` it is the
  tube seen along rays well away from grazing; less if the rays graze, checked as in
  :mod:`.caps`), defined to ``cap_max_deg`` + :data:`DOMAIN_PAD_DEG`.

Both charts are trusted and identical over the overlap band between the tube's trusted end
and the cap's cone; its width ``W`` (the smallest arc length across it along the tube's
``v`` lines, over both caps) sets the hysteresis: ``enter_margin = enter_fraction W``,
``leave_margin = leave_fraction W`` (defaults 0.5 and 0.2: a contact leaving one chart at
``leave_margin`` from its edge is ``W - leave_margin >= enter_margin`` inside the other,
with 30 % of ``W`` to spare for the cap margin's approximation of arc length). Every switch
therefore happens where the charts agree to the ray solve's rounding (~1e-15 m), and the
path does not depend on where in the band it happens.

An end whose cap was refused keeps the tube's boundary there (trusted to its end).
Units: metres, angles in degrees where the name says ``_deg``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from rolling_env.atlas import Atlas, Chart, TubeChart
from rolling_env.atlas.atlas import TRANSITION_TOLERANCE
from rolling_env.errors import AtlasError
from rolling_env.geometry.blended_cap import BlendedCapChart, BlendedRadius
from rolling_env.geometry.cap_spline import SplineRadius, fit_spline_radius
from rolling_env.geometry.caps import CAP_OPTIONS, AtlasFit, CapFit, _graze_limit, trimmed_tube
from rolling_env.geometry.fitted_surface import FittedSurface

BLEND_START_DEG = 1.0
"""Degrees between the tube's stop section (its largest angle) and the blend's start."""
TUBE_END_DEG = 1.0
"""Degrees between the blend's end and the tube's trusted end (its smallest angle)."""
DOMAIN_PAD_DEG = 4.0
"""Degrees beyond the cap's trusted cone where its radius is still defined."""
MAX_GRAZE_DEG = 84.0
"""Largest angle between a cap ray and the surface normal in the trusted cone (as caps)."""
TUBE_WEIGHT = 100.0
"""Weight of a tube sample against a cloud point in the spline's refit (:func:`refit_spline`).
With the smoothest-within-one-standard-error spline, 20 left the spline 0.1 mm off the tube
in the blend band of the banana's end, which the blend turned into a -160 1/m dent; 100
leaves -35 1/m (and the caps' distance to the truth a little smaller;
benchmarks/results/atlas_fit.md); 500 overrides the cloud inside the band."""


def _rows_in_front(fit: AtlasFit, cap: CapFit, v: np.ndarray) -> NDArray[np.bool_]:
    """Which sections at ``v`` (K,) may have points in front of the cap's centre.

    A section ``C + R e`` (``e`` a unit vector normal to the skeleton tangent ``T``) lies
    entirely behind the plane through the centre ``c`` normal to the cap's axis ``t``
    (every point more than 90 degrees from the axis) when ``(C - c) . t + R_max
    sqrt(1 - (T . t)^2) < 0``, ``R_max`` bounded by the Fourier coefficients' absolute sum
    (:func:`fourier_radius_bound`). Only the other sections need evaluating: the choice is
    conservative, so the points kept are exactly those a full grid would keep.
    """
    centre, axis = cap.chart.centre, cap.chart.frame[2]
    tangent = fit.tube.frame(v)[0]
    along = (fit.tube.axis_point(v) - centre) @ axis
    sideways = np.sqrt(np.clip(1.0 - (tangent @ axis) ** 2, 0.0, 1.0))
    return np.asarray(along + fourier_radius_bound(fit.tube, v) * sideways >= 0.0)


def fourier_radius_bound(tube: FittedSurface, v: np.ndarray) -> np.ndarray:
    """An upper bound of ``R(u, v)`` over ``u`` at each ``v`` (K,), metres:
    ``a_0 + sum |a_k| + |b_k|`` (with 1 % and 1 um added for rounding)."""
    coefficients = tube.fourier_coefficients(v)
    bound = coefficients[..., 0] + np.sum(np.abs(coefficients[..., 1:]), axis=-1)
    return np.asarray(1.01 * bound + 1e-6)


SECTION_CHUNK = 64
"""Sections evaluated at a time by the walk of :func:`plan_cap` from the tube's stop."""


def refit_spline(fit: AtlasFit, cap: CapFit, theta_a: float) -> SplineRadius:
    """The cap's spline refitted to the cloud inside ``theta_a`` and to the tube beyond it.

    The fitted spline (:func:`~.caps.fit_cap`) meets the tube in the overlap only to fit
    accuracy (0.04-0.16 mm RMS on the built-ins, up to 0.9 mm near the carrot's tip), and
    the blend turns that mismatch ``d`` into a curvature error of about ``d W''`` (up to
    300 1/m on the carrot: a concave dent a 10 mm sphere cannot roll over). Refitted with
    the tube as heavily weighted data beyond ``theta_a`` (and the cloud's points only
    inside it), the spline follows the tube there to its own resolution, so the blend has
    little left to remove. Same bases and size as the fitted spline; smoothing chosen as in
    :func:`~.cap_spline.fit_spline_radius`, then the smoothest within one standard error of
    the best held-out error (``smoothest_within_error``): the atlas is rolled on, so its
    curvature matters, and the best held-out error alone left noise in the second
    derivatives (against the exact built-ins, benchmarks/results/atlas_fit.md: concave dents
    of -488 1/m on the banana's start where the truth has none, -16 1/m with the rule and
    :data:`TUBE_WEIGHT`; curvature errors on the egg 19-34 1/m, then 4-9 1/m).
    """
    chart = cap.chart
    spline = chart.radius
    if not isinstance(spline, SplineRadius):
        raise AtlasError(f"the cap at the {cap.end} has no spline radius to refit")
    a, b = chart.inverse(cap.points)
    keep = np.isfinite(a) & (np.arctan(np.hypot(a, b)) < theta_a)
    fit_angle = math.radians(float(CAP_OPTIONS["fit_angle_deg"]))
    v0, v1 = fit.tube.v_range
    v = np.linspace(v0, v1, 1201)
    u = np.linspace(-math.pi, math.pi, 144, endpoint=False)
    rows = v[_rows_in_front(fit, cap, v)]  # the others are all beyond 90 degrees
    x = fit.tube.embedding_derivatives(u[None, :], rows[:, None]).x.reshape(-1, 3)
    ta, tb = chart.inverse(x)
    theta = np.arctan(np.hypot(ta, tb))
    band = np.isfinite(theta) & (theta > theta_a - math.radians(2.0)) & (theta < fit_angle)
    points = np.concatenate([cap.points[keep], x[band]])
    weights = np.concatenate([np.ones(int(keep.sum())), np.full(int(band.sum()), TUBE_WEIGHT)])
    ra, rb = np.concatenate([a[keep], ta[band]]), np.concatenate([b[keep], tb[band]])
    r = np.linalg.norm(points - chart.centre, axis=1)
    refitted, _ = fit_spline_radius(
        ra, rb, r, spline.half_width, spline.n, weights, smoothest_within_error=True
    )
    return refitted


class CapPlan(NamedTuple):
    """The angles and overlap of one blended cap.

    :ivar end: ``"start"`` or ``"end"``.
    :ivar chart: the :class:`~.blended_cap.BlendedCapChart`.
    :ivar theta_a_deg: the blend's start (degrees).
    :ivar theta_b_deg: the blend's end (degrees).
    :ivar max_angle_deg: the cap's trusted cone (degrees).
    :ivar tube_end: ``v`` of the tube's trusted end on this side (radians).
    :ivar overlap: the smallest arc length across the overlap band (metres).
    """

    end: str
    chart: BlendedCapChart
    theta_a_deg: float
    theta_b_deg: float
    max_angle_deg: float
    tube_end: float
    overlap: float


def _section_angles(fit: AtlasFit, cap: CapFit, v: np.ndarray, n_u: int = 96) -> np.ndarray:
    """Angles (radians) from the cap's axis of the tube's sections at ``v`` (K,), (K, n_u)."""
    u = np.linspace(-math.pi, math.pi, n_u, endpoint=False)
    return _angles_of(cap, fit.tube.embedding_derivatives(u[None, :], v[:, None]).x)


def _angles_of(cap: CapFit, x: np.ndarray) -> np.ndarray:
    """Angles (radians) from the cap's axis of points ``x`` (..., 3) seen from its centre."""
    local = (x - cap.chart.centre) @ cap.chart.frame.T
    return np.arctan2(np.hypot(local[..., 0], local[..., 1]), local[..., 2])


def _walk_sections(
    fit: AtlasFit, cap: CapFit, v: np.ndarray, u: np.ndarray, end_angle: float, cone: float
) -> tuple[np.ndarray, np.ndarray]:
    """The tube's points (K', n_u, 3) and their angles (K', n_u) at the first ``K'`` of the
    sections ``v`` (walking in from the stop), :data:`SECTION_CHUNK` at a time, until a
    section lies wholly beyond ``end_angle`` and every ``u`` line has passed ``cone``
    (radians): the prefix :func:`plan_cap` reads of the whole grid (all of it if never)."""
    xs: list[np.ndarray] = []
    angles: list[np.ndarray] = []
    found_end = False
    passed = np.zeros(u.size, dtype=bool)
    for start in range(0, v.size, SECTION_CHUNK):
        rows = v[start : start + SECTION_CHUNK]
        x = fit.tube.embedding_derivatives(u[None, :], rows[:, None]).x
        theta = _angles_of(cap, x)
        xs.append(x)
        angles.append(theta)
        found_end = found_end or bool(np.any(theta.min(axis=1) >= end_angle))
        passed |= np.any(theta >= cone, axis=0)
        if found_end and passed.all():
            break
    return np.concatenate(xs), np.concatenate(angles)


def blended_cap_chart(radius: BlendedRadius, max_angle: float, name: str) -> BlendedCapChart:
    """The cap chart over a blended radius: centre, axis and reference of the radius's
    frame, trusted within ``max_angle`` (radians). The one constructor of the atlas's caps
    (:func:`plan_cap`, and :mod:`.atlas_cache` rebuilding a stored atlas)."""
    return BlendedCapChart(radius.centre, radius.frame[2], radius, max_angle, radius.frame[0], name)


def plan_cap(
    fit: AtlasFit, cap: CapFit, blend_deg: float, cap_max_deg: float, refit: bool = True
) -> CapPlan:
    """The blended cap of ``cap`` and the tube's trusted end on its side (module docstring).

    :param refit: blend a spline refitted to the tube beyond ``theta_a``
        (:func:`refit_spline`) instead of the fitted one.

    :raises AtlasError: the tube or the cap's star-shaped cone is too short for the blend
        and an overlap beyond it.
    """
    v0, v1 = fit.tube.v_range
    stop = v0 if cap.end == "start" else v1
    theta_stop = float(_section_angles(fit, cap, np.array([stop])).max())
    theta_a = theta_stop + math.radians(BLEND_START_DEG)
    theta_b = theta_a + math.radians(blend_deg)
    theta_max = math.radians(cap_max_deg)
    domain = theta_max + math.radians(DOMAIN_PAD_DEG)
    if not theta_b + math.radians(TUBE_END_DEG + 2.0) < theta_max < domain < 0.5 * math.pi:
        raise AtlasError(
            f"the cap at the {cap.end} cannot blend into the tube: stop at "
            f"{math.degrees(theta_stop):.1f} deg, blend to {math.degrees(theta_b):.1f} deg, "
            f"cap cone {cap_max_deg:g} deg (need blend end + {TUBE_END_DEG + 2.0:g} < cone < 86)"
        )
    spline = refit_spline(fit, cap, theta_a) if refit else cap.chart.radius
    radius = BlendedRadius(
        spline, fit.tube, cap.chart.centre, cap.chart.frame,
        theta_a, theta_b, domain, fit.tube.v_range,
    )  # fmt: skip
    name = cap.chart.name
    chart = blended_cap_chart(radius, theta_max, name)
    limit = _graze_limit(chart, theta_max, math.radians(MAX_GRAZE_DEG))
    if limit < theta_b + math.radians(TUBE_END_DEG + 2.0):
        raise AtlasError(
            f"the blended cap at the {cap.end} grazes its rays at {math.degrees(limit):.1f} "
            f"deg, before the blend's end at {math.degrees(theta_b):.1f} deg"
        )
    if limit < theta_max:
        theta_max = limit
        chart = blended_cap_chart(radius, theta_max, name)
    # The tube's trusted end: the first section, walking in from the stop, all of whose
    # points are seen beyond theta_b + TUBE_END_DEG; and the band up to the cap's cone.
    v = np.linspace(stop, 0.5 * (v0 + v1), 2001)
    u = np.linspace(-math.pi, math.pi, 96, endpoint=False)
    x, angles = _walk_sections(fit, cap, v, u, theta_b + math.radians(TUBE_END_DEG), theta_max)
    beyond = np.flatnonzero(angles.min(axis=1) >= theta_b + math.radians(TUBE_END_DEG))
    inside = np.flatnonzero(angles.max(axis=1) >= theta_max)
    if beyond.size == 0 or inside.size == 0:
        raise AtlasError(f"the tube is too short for the blend of the cap at the {cap.end}")
    i_end, i_cone = int(beyond[0]), int(inside[0])
    # arc length along each v line from the tube's trusted end to the cap's cone
    step = np.linalg.norm(np.diff(x, axis=0), axis=-1)  # (K - 1, n_u)
    arc = np.cumsum(np.vstack([np.zeros((1, u.size)), step]), axis=0)
    past_cone = angles >= theta_max
    first = np.argmax(past_cone, axis=0)  # per u: first v (walking in) beyond the cone
    overlap = float(np.min(arc[first, np.arange(u.size)] - arc[i_end]))
    if i_cone <= i_end or overlap <= 0.0:
        raise AtlasError(
            f"the cap at the {cap.end} (cone {math.degrees(theta_max):.1f} deg) does not "
            f"reach past the tube's trusted end (sections beyond "
            f"{math.degrees(theta_b) + TUBE_END_DEG:.1f} deg): no overlap"
        )
    return CapPlan(
        cap.end, chart, math.degrees(theta_a), math.degrees(theta_b),
        math.degrees(theta_max), float(v[i_end]), overlap,
    )  # fmt: skip


def plan_atlas(
    fit: AtlasFit, blend_deg: float = 12.0, cap_max_deg: float = 80.0, refit: bool = True
) -> tuple[TubeChart, list[CapPlan]]:
    """The tube chart (trusted between the caps' blends) and the blended caps of ``fit``.

    :param blend_deg: the blend's width ``theta_b - theta_a`` (degrees).
    :param cap_max_deg: the caps' trusted cone (degrees, before the graze check).
    :param refit: see :func:`plan_cap`.
    """
    plans = [plan_cap(fit, cap, blend_deg, cap_max_deg, refit) for cap in fit.caps]
    lo, hi = fit.tube.v_range
    for plan in plans:
        if plan.end == "start":
            lo = plan.tube_end
        else:
            hi = plan.tube_end
    return TubeChart(fit.tube, trusted=(lo, hi)), plans


def atlas_from_fit(
    fit: AtlasFit,
    enter_fraction: float = 0.5,
    leave_fraction: float = 0.2,
    blend_deg: float = 12.0,
    cap_max_deg: float = 80.0,
    refit: bool = True,
    plan: tuple[TubeChart, list[CapPlan]] | None = None,
) -> Atlas:
    """The fitted object's :class:`~rolling_env.atlas.Atlas` (module docstring).

    :param fit: a :func:`~.caps.fit_atlas_charts` result.
    :param enter_fraction: the enter margin as a fraction of the narrowest overlap band.
    :param leave_fraction: the leave margin as such a fraction (``0 <= leave < enter``,
        ``enter + leave < 1``).
    :param blend_deg: see :func:`plan_atlas`.
    :param cap_max_deg: see :func:`plan_atlas`.
    :param refit: see :func:`plan_atlas`.
    :param plan: a :func:`plan_atlas` result of ``fit`` to reuse (``blend_deg``,
        ``cap_max_deg`` and ``refit`` are then those it was made with).
    :raises AtlasError: bad fractions, or a cap that cannot blend into the tube.
    """
    if not (0.0 <= leave_fraction < enter_fraction and enter_fraction + leave_fraction < 1.0):
        raise AtlasError(
            "the margins need 0 <= leave_fraction < enter_fraction and enter + leave < 1, "
            f"got enter_fraction={enter_fraction!r}, leave_fraction={leave_fraction!r}"
        )
    tube, plans = plan_atlas(fit, blend_deg, cap_max_deg, refit) if plan is None else plan
    if not plans:  # no caps: a tube with two boundaries; margins as a tenth of its radius
        ends = fit.tube.fourier_coefficients(np.array(fit.tube.v_range))
        width = 0.1 * float(np.mean(ends[:, 0]))
    else:
        width = min(plan.overlap for plan in plans)
    charts: list[Chart] = [tube, *(plan.chart for plan in plans)]
    return Atlas(charts, enter_fraction * width, leave_fraction * width)


def blended_fit(fit: AtlasFit, tube: TubeChart, plans: list[CapPlan]) -> AtlasFit:
    """``fit`` with the atlas's charts (for :func:`~.cap_quality.atlas_accuracy`): the tube
    trimmed to the tube chart's trusted range, each cap's chart its blended chart."""
    lo, hi = (v * fit.tube.alpha for v in tube.trusted)
    by_end = {plan.end: plan.chart for plan in plans}
    caps = [dataclasses.replace(cap, chart=by_end[cap.end]) for cap in fit.caps]
    return dataclasses.replace(fit, tube=trimmed_tube(fit.full_tube, (lo, hi)), caps=caps)


UNBLENDED_ENTER_FRACTION, UNBLENDED_LEAVE_FRACTION = 0.1, 0.03
"""Default hysteresis margins as fractions of the smallest cap's stop radius (as the
analytic atlases'); the tube-cap overlap along the axis is ``rho_s (1/tan(stop_angle) -
1/tan(max_angle))``, 0.37 ``rho_s`` at the default cap angles (55 and 72 degrees)."""


def unblended_atlas(
    fit: AtlasFit,
    enter_margin: float | None = None,
    leave_margin: float | None = None,
    tolerance: float = TRANSITION_TOLERANCE,
) -> Atlas:
    """The atlas ``[tube, caps...]`` of ``fit`` with the charts as fitted, not blended.

    The tube is a :class:`~rolling_env.atlas.TubeChart` over the *untrimmed* tube
    (``fit.full_tube``: same coefficients and skeleton) trusted on the trimmed tube's
    ``v_range`` (a substep that ends just past the trusted end is switched, not refused),
    each cap its :class:`~rolling_env.atlas.RadialChart` as fitted. The tube and caps are
    then two nearby surfaces in their overlap (a fraction of a millimetre apart): a
    transition reproduces the point only to that distance, ``tolerance`` must be at least
    as large, and the contact moves by it at a switch. It is what the compiled engine
    (:mod:`rolling_env.kinematics.atlas_kernels`) rolls on until the blended cap is one of
    its chart kinds; :func:`atlas_from_fit` is the one surface.

    :param enter_margin: hysteresis (metres); by default :data:`UNBLENDED_ENTER_FRACTION`
        of the smallest cap's stop radius (of the tube's mean radius at its middle if no
        cap was fitted).
    :param leave_margin: likewise, :data:`UNBLENDED_LEAVE_FRACTION` of it by default.
    :param tolerance: the atlas's transition tolerance (metres; see the module docstring).
    :raises AtlasError: a fit that is not an :class:`~.caps.AtlasFit`, or bad margins.
    """
    if not isinstance(fit, AtlasFit):
        raise AtlasError(f"fit must be an AtlasFit (fit_atlas_charts), got {type(fit).__name__}")
    lo, hi = fit.tube.v_range
    if fit.caps:
        scale = min(cap.stop_radius for cap in fit.caps)
    else:
        scale = float(fit.tube.fourier_coefficients(0.5 * (lo + hi))[..., 0])
    tube = TubeChart(fit.full_tube, trusted=(lo, hi), name="tube")
    charts: list[Chart] = [tube, *(cap.chart for cap in fit.caps)]
    enter = UNBLENDED_ENTER_FRACTION * scale if enter_margin is None else enter_margin
    leave = UNBLENDED_LEAVE_FRACTION * scale if leave_margin is None else leave_margin
    return Atlas(charts, enter, leave, tolerance)
