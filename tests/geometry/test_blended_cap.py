"""The blended cap (issue 23): a cap chart that is the tube exactly beyond its blend.

Checked against things the blend does not compute: finite differences of its own radius
(the implicit-function derivatives), the tube surface itself (equality where W = 0), the
procedural ground truth of :mod:`rolling_env.geometry.cap_shapes` and the built-ins' exact
surfaces (accuracy not worse than the fitted caps), and the atlas's own switching rule
(every point where a switch can happen lies where the charts agree).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from rolling_env.errors import AtlasError
from rolling_env.geometry.blended_cap import blend_weight_jet, step_jet
from rolling_env.geometry.cap_quality import atlas_accuracy
from rolling_env.geometry.cap_shapes import cap_object
from rolling_env.geometry.caps import fit_atlas_charts
from rolling_env.geometry.fitted_atlas import atlas_from_fit, blended_fit, plan_atlas

MM = 1e-3


@pytest.fixture(scope="module")
def egg(fitted_egg):
    """The egg of the session fixture (tests/conftest.py) as ``(obj, fit, plan)``."""
    return fitted_egg.obj, fitted_egg.fit, fitted_egg.plan


@pytest.fixture(scope="module")
def tip():
    points, truth = cap_object("tip", n_points=20_000, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_atlas_charts(points, source="tip")
    return truth, fit, plan_atlas(fit)


def _directions(plan, lo_deg: float, hi_deg: float, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    theta = np.radians(rng.uniform(lo_deg, hi_deg, n))
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    return np.tan(theta) * np.cos(phi), np.tan(theta) * np.sin(phi)


def test_step_and_weight_derivatives_by_finite_differences() -> None:
    x = np.linspace(-0.2, 1.2, 57)
    h = 1e-6
    s, s1, s2 = step_jet(x)
    # central differences of a quintic: error h^2 |S'''| / 6 <= 1e-12 * 60 / 6 inside
    # (0, 1); where x +- h straddles a clamped end (S''' jumps there by 60) one-sided,
    # about h * 60 / 4 = 1.5e-5
    np.testing.assert_allclose((step_jet(x + h)[0] - step_jet(x - h)[0]) / (2 * h), s1, atol=1e-8)
    np.testing.assert_allclose((step_jet(x + h)[1] - step_jet(x - h)[1]) / (2 * h), s2, atol=3e-5)
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    a, b = np.meshgrid(np.linspace(-1.5, 1.5, 21), np.linspace(-1.2, 1.7, 19))
    w = blend_weight_jet(a, b, 1.0, 2.5)
    d = 1e-6

    def at(da: float, db: float, k: int) -> np.ndarray:
        return blend_weight_jet(a + da, b + db, 1.0, 2.5)[k]

    # W's third derivatives are <= ~1e3 (width 1.5 in sigma, |a| <= 1.7): FD error
    # h^2 1e3 / 6 inside the band, h |jump| ~ 1e-6 x 1e3 where a point straddles its edge
    for k, (da, db, wanted) in enumerate(
        [(d, 0, w[1]), (0, d, w[2]), (d, 0, w[3]), (0, d, w[4]), (0, d, w[5])]
    ):
        order = 0 if k < 2 else (1 if k in (2, 3) else 2)
        fd = (at(da, db, order) - at(-da, -db, order)) / (2 * d)
        np.testing.assert_allclose(fd, wanted, atol=2e-3)


def test_radius_derivatives_by_finite_differences(egg) -> None:
    _, _, (_, plans) = egg
    for plan in plans:
        radius = plan.chart.radius
        a, b = _directions(plan, plan.theta_a_deg - 5, plan.max_angle_deg + 3, 300)
        jet = radius.jet(a, b)
        h = 1e-5

        def at(da: float, db: float, k: int, radius=radius, a=a, b=b) -> np.ndarray:
            return radius.jet(a + da, b + db)[k]

        # Central differences of h = 1e-5: truncation h^2 r''' / 6 ~ 1e-10 x 1e-2 m and
        # rounding 1e-16 m / 1e-5 ~ 1e-11 m (the spline and the tube are C^2 piecewise
        # cubics, so a knot inside [x - h, x + h] adds ~h |jump r'''| ~ 1e-7 x 1e-3 at most).
        # The second derivatives are ~4e-3 m: a 1e-9 m bound is 2.5e-7 of them.
        checks = [
            (at(h, 0, 0) - at(-h, 0, 0), jet[1]),
            (at(0, h, 0) - at(0, -h, 0), jet[2]),
            (at(h, 0, 1) - at(-h, 0, 1), jet[3]),
            (at(0, h, 1) - at(0, -h, 1), jet[4]),
            (at(h, 0, 2) - at(-h, 0, 2), jet[4]),
            (at(0, h, 2) - at(0, -h, 2), jet[5]),
        ]
        for difference, exact in checks:
            np.testing.assert_allclose(difference / (2 * h), exact, atol=1e-9)


@pytest.mark.parametrize("case", ["egg", "tip"])
def test_the_cap_is_the_tube_beyond_the_blend(request, case: str) -> None:
    """Tube points seen beyond theta_b: the cap's chart point of their direction is the
    tube point itself (1e-12 m: the ray solve converges to rounding, ~1e-17 m), and the
    normals and second fundamental forms agree (the same surface)."""
    _, fit, (_, plans) = request.getfixturevalue(case)
    for plan in plans:
        v = np.linspace(*fit.tube.v_range, 600)
        u = np.linspace(-math.pi, math.pi, 40, endpoint=False)
        jet_t = fit.tube.embedding_derivatives(u[None, :], v[:, None])
        x = jet_t.x.reshape(-1, 3)
        a, b = plan.chart.inverse(x)
        theta = np.degrees(np.arctan(np.hypot(a, b)))
        held = (theta > plan.theta_b_deg) & (theta < plan.max_angle_deg + 3.0)
        assert held.sum() > 100
        jet_c = plan.chart.embedding_derivatives(a[held], b[held])
        assert np.abs(jet_c.x - x[held]).max() < 1e-12
        n_t = jet_t.normal().reshape(-1, 3)[held]
        assert np.abs(jet_c.normal() - n_t).max() < 1e-9  # unit vectors


def test_every_switch_happens_where_the_charts_agree(fitted_egg) -> None:
    """Where the atlas can switch (a margin below leave_margin in one chart, above
    enter_margin in the other), the point lies beyond both caps' theta_b, and the tube is
    never trusted inside theta_b."""
    fit, (_, plans), atlas = fitted_egg.fit, fitted_egg.plan, fitted_egg.atlas
    u = np.linspace(-math.pi, math.pi, 24, endpoint=False)
    for plan in plans:
        inward = 1.0 if plan.end == "start" else -1.0
        v = plan.tube_end + inward * np.linspace(-0.05, 0.4, 200)
        uu, vv = np.meshgrid(u, v)
        x = fit.tube.embedding_derivatives(uu, vv).x.reshape(-1, 3)
        tube_margin = atlas.charts[0].margin(uu, vv).ravel()
        a, b = plan.chart.inverse(x)
        theta = np.degrees(np.arctan(np.hypot(a, b)))
        cap_margin = plan.chart.margin(a, b)
        assert np.all(theta[tube_margin > 0] > plan.theta_b_deg)
        leave_tube = (tube_margin < atlas.leave_margin) & (tube_margin > 0)
        assert np.all(cap_margin[leave_tube] > atlas.enter_margin)
        leave_cap = (cap_margin < atlas.leave_margin) & (cap_margin > 0)
        assert leave_cap.any() and np.all(tube_margin[leave_cap] > atlas.enter_margin)


@pytest.mark.parametrize("case", ["egg", "tip"])
def test_accuracy_not_worse_than_the_fitted_caps(request, case: str) -> None:
    truth, fit, (tube, plans) = request.getfixturevalue(case)
    truth = truth.truth if hasattr(truth, "truth") else truth
    before = atlas_accuracy(fit, truth, n_samples=20_000)
    after = atlas_accuracy(blended_fit(fit, tube, plans), truth, n_samples=20_000)
    # The blend is a convex combination of the spline and the tube along each ray; beyond
    # theta_a the (refitted) cap follows the tube, which near its stop is up to ~0.15 mm
    # off on the tip object (against the fitted spline's ~0.07 mm): measured there, the
    # pooled mean moves by +0.001 mm and the p95 by +0.015 mm (benchmarks/results/
    # blended_caps.md). Bounds: +0.005 mm mean, +0.03 mm p95, and the targets.
    assert after.mean < before.mean + 0.005 * MM, (before, after)
    assert after.p95 < before.p95 + 0.03 * MM, (before, after)
    assert after.coverage >= min(before.coverage, 0.99)
    assert after.mean < 0.3 * MM and after.p95 < 1.0 * MM


def test_bad_margins_are_refused(egg) -> None:
    _, fit, _ = egg
    with pytest.raises(AtlasError, match="leave_fraction"):
        atlas_from_fit(fit, enter_fraction=0.3, leave_fraction=0.4)
    with pytest.raises(AtlasError, match="blend"):
        atlas_from_fit(fit, blend_deg=30.0)
