"""The blended cap as a compiled chart kind (``atlas_charts.RADIAL_BLENDED``, issue 23).

The compiled radius evaluates the formulas of :mod:`rolling_env.geometry.blended_cap` at one
point (geometry does not import kinematics, so the numpy ``BlendedRadius`` is the
reference): checked here against it at thousands of directions over both caps of the fitted
egg (spline only, blend, tube, beyond the domain), and against finite differences of its
own values (which the numpy twin's agreement alone would not catch: a wrong term shared by
both). Rolling on the whole blended atlas is in test_fitted_atlas_rolling.py.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from rolling_env.atlas import ConstantRadius, RadialChart, capsule_atlas
from rolling_env.errors import KinematicsError
from rolling_env.geometry import blended_cap
from rolling_env.kinematics import atlas_charts
from rolling_env.kinematics.atlas_kernels import CompiledAtlasRoller

N_DIRECTIONS = 1500  # per cap


def _directions(plan, n: int, seed: int):
    """Directions from the axis to beyond the radius's domain (so every branch: spline,
    blend, tube, NaN), plus a band around each of theta_a and theta_b."""
    rng = np.random.default_rng(seed)
    hi = math.degrees(plan.chart.radius.theta_domain) + 2.0
    theta = np.concatenate(
        [
            rng.uniform(0.0, hi, n),
            plan.theta_a_deg + rng.uniform(-0.5, 0.5, n // 10),
            plan.theta_b_deg + rng.uniform(-0.5, 0.5, n // 10),
        ]
    )
    phi = rng.uniform(0.0, 2.0 * math.pi, theta.size)
    rho = np.tan(np.radians(theta))
    return rho * np.cos(phi), rho * np.sin(phi)


def _compiled(body, a, b) -> np.ndarray:
    """(6, N) compiled radius jets."""
    return np.array([atlas_charts.blended_radius(body, x, y) for x, y in zip(a, b, strict=True)]).T


@pytest.fixture(scope="module")
def packed(fitted_egg):
    """``[(plan, kind, table)]`` of the egg's two blended caps."""
    _, plans = fitted_egg.plan
    out = []
    for plan in plans:
        kind, table = atlas_charts.pack_chart(plan.chart)
        out.append((plan, kind, table))
    return out


def test_blended_caps_pack_as_their_kind(fitted_egg, packed) -> None:
    assert [kind for _, kind, _ in packed] == [atlas_charts.RADIAL_BLENDED] * 2
    kinds = {atlas_charts.pack_chart(chart)[0] for chart in fitted_egg.atlas.charts}
    assert kinds == {atlas_charts.TUBE_FOURIER, atlas_charts.RADIAL_BLENDED}


def test_compiled_radius_matches_the_numpy_blended_radius(packed) -> None:
    """Same formulas in the same order: the differences are rounding of the tube's jet
    (~1e-16 relative) carried through Cramer's rule on ``J = [X_u, X_v, -w]`` (whose
    condition number grows towards grazing rays, measured up to ~5e-13 relative on the
    second derivatives): bound 1e-10 of each quantity's largest magnitude over the caps.
    NaN (a ray beyond the domain) exactly where the numpy radius has it."""
    for i, (plan, _, table) in enumerate(packed):
        radius = plan.chart.radius
        a, b = _directions(plan, N_DIRECTIONS, seed=i)
        want = np.array(radius.jet(a, b))
        got = _compiled(table[atlas_charts.RADIAL_HEAD :], a, b)
        assert np.array_equal(np.isnan(got), np.isnan(want))
        finite = np.isfinite(want[0])
        sigma = a * a + b * b
        for branch in (sigma < radius.sigma_a, (sigma > radius.sigma_a) & (sigma < radius.sigma_b)):
            assert np.count_nonzero(branch & finite) > 100  # spline only, and blended
        assert np.count_nonzero((sigma > radius.sigma_b) & finite) > 100  # tube only
        assert np.count_nonzero(~finite) > 10  # beyond theta_domain
        for k in range(6):
            scale = np.abs(want[k, finite]).max()
            error = np.abs(got[k, finite] - want[k, finite]).max()
            assert error < 1e-10 * scale, (plan.end, k, error, scale)


def test_compiled_pieces_match_the_numpy_pieces(packed) -> None:
    """The blend weight and step, the guess table and the ray solve, one by one."""
    x = np.linspace(-0.2, 1.2, 141)
    want = np.array(blended_cap.step_jet(x))
    got = np.array([atlas_charts.step_jet(t) for t in x]).T
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)  # polynomials of O(1)
    plan, _, table = packed[0]
    radius = plan.chart.radius
    body = table[atlas_charts.RADIAL_HEAD :]
    a, b = _directions(plan, 400, seed=7)
    want = np.array(blended_cap.blend_weight_jet(a, b, radius.sigma_a, radius.sigma_b))
    got = np.array([atlas_charts.blend_weight_jet(p, q, radius.sigma_a, radius.sigma_b)
                    for p, q in zip(a, b, strict=True)]).T  # fmt: skip
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)  # W'' ~ 10-100
    guesses = np.array(blended_cap.table_guess(radius.table, a, b))
    got = np.array([atlas_charts.ray_guess(body, p, q) for p, q in zip(a, b, strict=True)]).T
    np.testing.assert_array_equal(got, guesses)  # the same node, read from the same table
    u, v, s = radius.tube_ray(a, b)
    for k in np.flatnonzero(np.isfinite(u)):
        ok, cu, cv, cs, _ = atlas_charts.ray_solve(body, a[k], b[k], *guesses[:, k])
        assert ok
        # Newton converged to 1e-14 in both: the same root to rounding
        np.testing.assert_allclose([cu, cv, cs], [u[k], v[k], s[k]], rtol=0, atol=1e-13)


def test_compiled_derivatives_by_finite_differences(packed) -> None:
    """Central differences of the compiled radius and of the chart's embedding ``X`` (the
    compiled chart_jet) against their compiled derivatives. h = 1e-5: truncation h^2 f'''/6
    ~ 1e-10 x 1e-2 m, rounding 1e-17 m / 1e-5 = 1e-12 m; a knot of the C^2 cubic splines
    (tube, cap) within h adds ~h |jump f'''| ~ 1e-7 x 1e-3 m; bound 1e-9 m (the second
    derivatives are ~1e-2 m)."""
    h = 1e-5
    for i, (plan, kind, table) in enumerate(packed):
        body = table[atlas_charts.RADIAL_HEAD :]
        a, b = _directions(plan, 200, seed=10 + i)
        inside = np.arctan(np.hypot(a, b)) < plan.chart.radius.theta_domain - 1e-3
        a, b = a[inside], b[inside]
        jet = _compiled(body, a, b)

        def r(da: float, db: float, k: int, a=a, b=b, body=body) -> np.ndarray:
            return _compiled(body, a + da, b + db)[k]

        checks = [
            (r(h, 0, 0) - r(-h, 0, 0), jet[1]), (r(0, h, 0) - r(0, -h, 0), jet[2]),
            (r(h, 0, 1) - r(-h, 0, 1), jet[3]), (r(0, h, 1) - r(0, -h, 1), jet[4]),
            (r(h, 0, 2) - r(-h, 0, 2), jet[4]), (r(0, h, 2) - r(0, -h, 2), jet[5]),
        ]  # fmt: skip
        for difference, exact in checks:
            np.testing.assert_allclose(difference / (2 * h), exact, rtol=0, atol=1e-9)
        for p, q in zip(a[::5], b[::5], strict=True):
            x = [np.array(atlas_charts.chart_jet(kind, table, p + da, q + db))
                 for da, db in ((h, 0), (-h, 0), (0, h), (0, -h))]  # fmt: skip
            exact = np.array(atlas_charts.chart_jet(kind, table, p, q))
            np.testing.assert_allclose((x[0][0] - x[1][0]) / (2 * h), exact[1], atol=1e-9)
            np.testing.assert_allclose((x[2][0] - x[3][0]) / (2 * h), exact[2], atol=1e-9)
            np.testing.assert_allclose((x[0][1] - x[1][1]) / (2 * h), exact[3], atol=1e-9)
            np.testing.assert_allclose((x[2][1] - x[3][1]) / (2 * h), exact[4], atol=1e-9)
            np.testing.assert_allclose((x[2][2] - x[3][2]) / (2 * h), exact[5], atol=1e-9)


def test_compiled_chart_matches_the_numpy_chart(packed) -> None:
    """Embedding, margin and inverse of the packed chart against the BlendedCapChart (same
    tolerances as the other kinds in test_atlas_kernels.py: rounding, 1e-12 m), including
    the margin's -inf beyond the domain."""
    for i, (plan, kind, table) in enumerate(packed):
        chart = plan.chart
        a, b = _directions(plan, 300, seed=20 + i)
        ref = chart.embedding_derivatives(a, b)
        margins = chart.margin(a, b)
        for k in range(a.size):
            jet = atlas_charts.chart_jet(kind, table, a[k], b[k])
            margin = atlas_charts.chart_margin(kind, table, a[k], b[k])
            if not np.isfinite(margins[k]):
                assert margin == margins[k] == -math.inf or np.isnan(margin) == np.isnan(margins[k])
                continue
            for got, want in zip(jet, ref, strict=True):
                np.testing.assert_allclose(got, want[k], rtol=0, atol=1e-12)
            np.testing.assert_allclose(margin, margins[k], rtol=1e-12, atol=1e-15)
            if margins[k] > 0:
                back = atlas_charts.chart_inverse(kind, table, tuple(ref.x[k]))
                np.testing.assert_allclose(back, [a[k], b[k]], rtol=0, atol=1e-11)
        assert np.count_nonzero(margins == -np.inf) > 0


def test_blended_charts_without_a_compiled_kind_are_named(fitted_egg) -> None:
    """A blended radius over a non-Fourier tube, with a non-spline inner radius, or not
    bound to its chart's frame: refused with the reason, also by the roller."""
    _, plans = fitted_egg.plan
    chart = plans[0].chart
    cases = []
    other_tube = copy.copy(chart.radius)
    other_tube.tube = capsule_atlas(0.02, 0.05).charts[0].surface  # analytic
    cases.append((other_tube, chart.frame, "FourierSurface"))
    other_inner = copy.copy(chart.radius)
    other_inner.spline = ConstantRadius(0.02)
    cases.append((other_inner, chart.frame, "inner radius"))
    cases.append((chart.radius, np.roll(chart.frame, 1, axis=0), "frame"))
    for radius, frame, match in cases:
        odd = RadialChart(chart.centre, frame[2], radius, chart.max_angle, frame[0], "odd")
        with pytest.raises(KinematicsError, match=match):
            atlas_charts.pack_chart(odd)
    atlas = fitted_egg.atlas
    odd = RadialChart(chart.centre, chart.frame[2], other_tube, chart.max_angle, chart.frame[0])
    bad = type(atlas)([atlas.charts[0], odd], atlas.enter_margin, atlas.leave_margin)
    with pytest.raises(KinematicsError, match="FourierSurface"):
        CompiledAtlasRoller(bad, 0.01, 0.01)


def test_the_margin_bound_decides_as_the_margin(packed, fitted_egg) -> None:
    """stays() skips a blended cap's ray solve where ``r_min (max_angle - theta)`` already
    exceeds the leave margin: its decision must be the exact margin's everywhere (also at
    the atlas's own margins, and beyond the cone and the domain)."""
    atlas = fitted_egg.atlas
    rng = np.random.default_rng(3)
    for plan, kind, table in packed:
        a, b = _directions(plan, 400, seed=30)
        margins = plan.chart.margin(a, b)
        skipped = 0
        for k in range(a.size):
            leave = rng.choice([atlas.leave_margin, atlas.enter_margin, 0.0, 0.01])
            stay, margin = atlas_charts.stays(kind, table, a[k], b[k], leave)
            assert stay == (margins[k] > leave)
            skipped += int(np.isnan(margin))
        assert skipped > 100  # the bound decided most of the cone
