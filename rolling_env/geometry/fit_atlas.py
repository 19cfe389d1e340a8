"""The :class:`~rolling_env.atlas.Atlas` of a fitted object (:class:`~.caps.AtlasFit`).

:func:`atlas_from_fit` wraps the fit's charts for rolling: the tube as a
:class:`~rolling_env.atlas.TubeChart` over the *untrimmed* tube (``fit.full_tube``, the same
coefficients and skeleton) trusted on the trimmed tube's ``v_range`` (so a substep that
ends just past the trusted end is still inside the chart's domain and is switched, not
refused), and each cap's :class:`~rolling_env.atlas.RadialChart` as fitted.

The tube and the caps are fitted separately, so in their overlap they are two nearby
surfaces (a fraction of a millimetre apart), not one: a transition reproduces the point
only to that distance, and the atlas's ``tolerance`` must be at least as large (the
contact then moves by it at a switch) until the charts are blended into each other.
Lengths in metres.
"""

from __future__ import annotations

from rolling_env.atlas import Atlas, Chart, TubeChart
from rolling_env.atlas.atlas import TRANSITION_TOLERANCE
from rolling_env.errors import AtlasError
from rolling_env.geometry.caps import AtlasFit

ENTER_FRACTION, LEAVE_FRACTION = 0.1, 0.03
"""Default hysteresis margins as fractions of the smallest cap's stop radius (as the
analytic atlases'); the tube-cap overlap along the axis is ``rho_s (1/tan(stop_angle) -
1/tan(max_angle))``, 0.37 ``rho_s`` at the default cap angles (55 and 72 degrees)."""


def atlas_from_fit(
    fit: AtlasFit,
    enter_margin: float | None = None,
    leave_margin: float | None = None,
    tolerance: float = TRANSITION_TOLERANCE,
) -> Atlas:
    """The atlas ``[tube, caps...]`` of ``fit`` (module docstring).

    :param enter_margin, leave_margin: hysteresis (metres); by default
        :data:`ENTER_FRACTION` and :data:`LEAVE_FRACTION` of the smallest cap's stop radius
        (of the tube's mean radius at its middle if no cap was fitted).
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
    enter = ENTER_FRACTION * scale if enter_margin is None else enter_margin
    leave = LEAVE_FRACTION * scale if leave_margin is None else leave_margin
    return Atlas(charts, enter, leave, tolerance)
