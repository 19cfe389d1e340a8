"""Exact derivatives of the fitted embedding X(u, v) = C(v) + R(u, v) e(u, v).

Checked against central finite differences of ``FittedSurface.point`` itself on the built-in
objects (away from spline knots, where the third derivatives jump and a difference quotient
straddling a knot is off by O(h)), and against the analytic derivatives of a bent torus
segment (a circular skeleton).
"""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.geometry import FittedSurface, resolve_surface
from rolling_env.geometry.curve import SkeletonCurve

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


def torus_segment(rho: float, length: float, a0: float, b2: float, nodes: int) -> FittedSurface:
    """Section ``a0 + b2 cos 2u`` along the circular arc C(t) = rho (1 - cos, 0, sin)(t / rho)."""
    t = np.linspace(0.0, length, nodes)
    theta = t / rho
    positions = np.stack([rho * (1 - np.cos(theta)), 0 * t, rho * np.sin(theta)], axis=1)
    normals = np.stack([np.cos(theta), 0 * t, -np.sin(theta)], axis=1)  # towards the centre
    coefficients = np.zeros((4, 1, 5))
    coefficients[3, 0, 0], coefficients[3, 0, 4] = a0, b2
    curve = SkeletonCurve(t, positions, normals)
    return FittedSurface([0.0, np.pi], coefficients, length / np.pi, (0.05, 3.09), curve)


def torus_derivatives(rho, alpha, a0, b2, u, v):
    """Analytic X_u, X_v, X_uu, X_uv, X_vv of :func:`torus_segment` (ideal circle)."""
    lam = alpha / rho  # d theta / dv
    theta = lam * v
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    tangent = np.concatenate([s, 0 * s, c], axis=-1)
    normal = np.concatenate([c, 0 * c, -s], axis=-1)
    binormal = np.broadcast_to([0.0, 1.0, 0.0], tangent.shape)
    r = (a0 + b2 * np.cos(2 * u))[..., None]
    r_u = (-2 * b2 * np.sin(2 * u))[..., None]
    r_uu = (-4 * b2 * np.cos(2 * u))[..., None]
    cu, su = np.cos(u)[..., None], np.sin(u)[..., None]
    e, e_u = cu * normal + su * binormal, -su * normal + cu * binormal
    return (
        r_u * e + r * e_u,
        (alpha - lam * r * cu) * tangent,
        (r_uu - r) * e + 2 * r_u * e_u,
        -lam * (r_u * cu - r * su) * tangent,
        lam * (alpha - lam * r * cu) * normal,
    )


def test_torus_segment_matches_analytic_derivatives() -> None:
    rho, length, a0, b2 = 0.12, 0.2, 0.02, 0.004
    surface = torus_segment(rho, length, a0, b2, nodes=2001)
    rng = np.random.default_rng(4)
    u = rng.uniform(-np.pi, np.pi, 300)
    v = rng.uniform(*surface.v_range, 300)
    jet = surface.embedding_derivatives(u, v)
    analytic = torus_derivatives(rho, surface.alpha, a0, b2, u, v)
    # The skeleton is a cubic spline through exact circle nodes 0.1 mm apart, so it is not
    # exactly the circle: relative deviations measured 4e-12, 9e-9, 4e-12, 5e-8, 6e-5 (x_vv
    # carries the normal spline's second derivative, worst at the not-a-knot ends).
    tolerances = (5e-11, 5e-8, 5e-11, 3e-7, 3e-4)
    for k, (exact, expected) in enumerate(zip(jet[1:], analytic, strict=True)):
        scale = np.max(np.abs(expected))
        error = np.max(np.abs(exact - expected)) / scale
        assert error < tolerances[k], (k, error)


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
