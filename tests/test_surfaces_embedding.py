"""Exact derivatives of the straight-skeleton embedding of FourierSurface (a cone, FD)."""

from __future__ import annotations

import numpy as np

from rolling_env.surfaces import FourierSurface


def tapered(a: float, b: float, length: float) -> FourierSurface:
    """Cone: ``R = a + b v`` (metres), circular sections, skeleton length ``length``."""
    coefficients = np.zeros((4, 1, 1))
    coefficients[2, 0, 0], coefficients[3, 0, 0] = b, a
    return FourierSurface([0.0, np.pi], coefficients, length / np.pi, (0.1, 3.0))


def test_cone_matches_analytic_derivatives() -> None:
    a, b, length = 0.01, 0.006, 0.15
    surface = tapered(a, b, length)
    alpha = surface.alpha
    rng = np.random.default_rng(5)
    u, v = rng.uniform(-np.pi, np.pi, 100), rng.uniform(0.1, 3.0, 100)
    jet = surface.embedding_derivatives(u, v)
    r = a + b * v
    cu, su, zero = np.cos(u), np.sin(u), np.zeros_like(u)
    expected = [
        np.stack([r * cu, r * su, alpha * v], -1),
        np.stack([-r * su, r * cu, zero], -1),
        np.stack([b * cu, b * su, alpha + zero], -1),
        np.stack([-r * cu, -r * su, zero], -1),
        np.stack([-b * su, b * cu, zero], -1),
        np.zeros((100, 3)),
    ]
    for exact, analytic in zip(jet, expected, strict=True):
        np.testing.assert_allclose(exact, analytic, rtol=0, atol=1e-15)
    # The normal is the surface's own (which includes R_v).
    np.testing.assert_allclose(jet.normal(), surface.normal(u, v), rtol=0, atol=1e-15)


def test_fourier_embedding_matches_finite_differences() -> None:
    """A tapering, twisting Fourier section (cubic in v): X derivatives vs central FD."""
    rng = np.random.default_rng(6)
    coefficients = np.zeros((4, 1, 7))
    coefficients[3, 0, 0] = 0.02
    coefficients[:, 0, 1:] = rng.uniform(-0.0001, 0.0001, (4, 6))  # R stays positive
    coefficients[:3, 0, 0] = [0.0005, -0.002, 0.003]
    surface = FourierSurface([0.0, np.pi], coefficients, 0.05)
    u, v, h = rng.uniform(-np.pi, np.pi, 200), rng.uniform(0.1, 3.0, 200), 1e-5
    jet = surface.embedding_derivatives(u, v)
    np.testing.assert_array_equal(jet.x, surface.point(u, v))

    def at(name, du, dv):
        return getattr(surface.embedding_derivatives(u + du, v + dv), name)

    checks = [
        ((surface.point(u + h, v) - surface.point(u - h, v)) / (2 * h), jet.x_u),
        ((surface.point(u, v + h) - surface.point(u, v - h)) / (2 * h), jet.x_v),
        ((at("x_u", h, 0) - at("x_u", -h, 0)) / (2 * h), jet.x_uu),
        ((at("x_u", 0, h) - at("x_u", 0, -h)) / (2 * h), jet.x_uv),
        ((at("x_v", h, 0) - at("x_v", -h, 0)) / (2 * h), jet.x_uv),
        ((at("x_v", 0, h) - at("x_v", 0, -h)) / (2 * h), jet.x_vv),
    ]
    for difference, exact in checks:
        np.testing.assert_allclose(difference, exact, rtol=0, atol=1e-10)  # FD: O(h^2), eps/h
