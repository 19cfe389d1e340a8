"""Exact derivatives of the fitted embedding X(u, v) = C(v) + R(u, v) e(u, v).

Checked against central finite differences of ``FittedSurface.point`` itself on the built-in
objects (away from spline knots, where the third derivatives jump and a difference quotient
straddling a knot is off by O(h)). The analytic bent torus segment is in
tests/kinematics/test_exact_geometry.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.geometry import FittedSurface, resolve_surface

H = 1e-5  # finite-difference step in u and v (radians)


def away_from_knots(surface: FittedSurface, v: np.ndarray, margin: float) -> np.ndarray:
    """Mask of ``v`` at least ``margin`` from every curve and radius spline break."""
    knots = np.concatenate([surface.curve.t / surface.alpha, surface.breaks])
    return np.min(np.abs(v[:, None] - knots[None, :]), axis=1) > margin


def central(f, u: np.ndarray, v: np.ndarray, du: float, dv: float) -> np.ndarray:
    return (f(u + du, v + dv) - f(u - du, v - dv)) / (2.0 * max(du, dv))


@pytest.fixture(scope="module", params=["carrot", "banana", "egg"])
def fitted(request) -> FittedSurface:
    return resolve_surface(request.param)


def test_embedding_derivatives_match_finite_differences(fitted: FittedSurface) -> None:
    rng = np.random.default_rng(3)
    u = rng.uniform(-np.pi, np.pi, 400)
    v = rng.uniform(*fitted.v_range, 400)
    keep = away_from_knots(fitted, v, 5 * H)
    u, v = u[keep], v[keep]
    jet = fitted.embedding_derivatives(u, v)
    np.testing.assert_array_equal(jet.x, fitted.point(u, v))
    scale = np.max(np.linalg.norm(jet.x_u, axis=-1))  # ~ the section radius (m/rad)

    def first(name):
        return lambda uu, vv: getattr(fitted.embedding_derivatives(uu, vv), name)

    pairs = [
        (central(fitted.point, u, v, H, 0), jet.x_u),
        (central(fitted.point, u, v, 0, H), jet.x_v),
        (central(first("x_u"), u, v, H, 0), jet.x_uu),
        (central(first("x_u"), u, v, 0, H), jet.x_uv),
        (central(first("x_v"), u, v, H, 0), jet.x_uv),
        (central(first("x_v"), u, v, 0, H), jet.x_vv),
    ]
    for k, (difference, exact) in enumerate(pairs):
        error = np.max(np.abs(difference - exact)) / scale
        assert error < 1e-7, (k, error)
    # The normal agrees with FittedSurface.normal (which assumes an ideal RMF: N' = -(k.N)T).
    cosine = np.sum(jet.normal() * fitted.normal(u, v), axis=-1)
    assert np.all(cosine > 1.0 - 1e-12)


def test_skeleton_tables_reproduce_the_curve(fitted: FittedSurface) -> None:
    """The v-unit tables for compiled code evaluate to the curve's position and normal spline."""
    breaks, table = fitted.skeleton_tables()
    v = np.linspace(breaks[0], breaks[-1], 777)
    k = np.clip(np.searchsorted(breaks, v, side="right") - 1, 0, breaks.size - 2)
    x = (v - breaks[k])[:, None]
    c = table[k]  # (N, 4, 6)
    values = ((c[:, 0] * x + c[:, 1]) * x + c[:, 2]) * x + c[:, 3]
    np.testing.assert_allclose(values[:, :3], fitted.axis_point(v), rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        values[:, 3:], fitted.curve._normal(fitted.alpha * v), rtol=0, atol=1e-13
    )
