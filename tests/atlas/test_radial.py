"""RadialChart against finite differences, a sphere's closed-form geometry and its inverse."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.atlas import Chart, RadialChart
from rolling_env.errors import SurfaceError
from rolling_env.kinematics.exact import contact_geometry


class Polynomial:
    """``r = r0 (1 + 0.3 a - 0.2 b + 0.25 a^2 + 0.1 a b - 0.15 b^2 + 0.05 a^3)`` (metres)."""

    def __init__(self, r0: float) -> None:
        self.r0 = r0

    def jet(self, a, b):
        r0 = self.r0
        r = r0 * (1 + 0.3 * a - 0.2 * b + 0.25 * a * a + 0.1 * a * b - 0.15 * b * b + 0.05 * a**3)
        r_a = r0 * (0.3 + 0.5 * a + 0.1 * b + 0.15 * a * a)
        r_b = r0 * (-0.2 + 0.1 * a - 0.3 * b)
        r_aa = r0 * (0.5 + 0.3 * a)
        r_ab = r0 * (0.1 + 0 * a)
        r_bb = r0 * (-0.3 + 0 * a)
        return r, r_a, r_b, r_aa, r_ab, r_bb


class Constant:
    def __init__(self, r0: float) -> None:
        self.r0 = r0

    def jet(self, a, b):
        z = np.zeros(np.broadcast_shapes(np.shape(a), np.shape(b)))
        return z + self.r0, z, z, z, z, z


def _chart(radius, **kwargs) -> RadialChart:
    return RadialChart([0.01, -0.02, 0.03], [0.3, -1.0, 0.4], radius, max_angle=1.0, **kwargs)


def test_is_a_chart() -> None:
    assert isinstance(_chart(Constant(0.02)), Chart)


def test_derivatives_match_finite_differences() -> None:
    chart = _chart(Polynomial(0.02))
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-0.8, 0.8, (2, 20))
    jet = chart.embedding_derivatives(a, b)
    h = 1e-5  # central differences: error ~ h^2 |X'''| ~ 1e-12 m against values ~ 0.02 m

    def x(a, b):
        return chart.embedding_derivatives(a, b).x

    def first(f, a, b):
        return (f(a + h, b) - f(a - h, b)) / (2 * h), (f(a, b + h) - f(a, b - h)) / (2 * h)

    x_a, x_b = first(x, a, b)
    np.testing.assert_allclose(jet.x_u, x_a, atol=1e-9)
    np.testing.assert_allclose(jet.x_v, x_b, atol=1e-9)
    x_aa, x_ab = first(lambda a, b: chart.embedding_derivatives(a, b).x_u, a, b)
    _, x_bb = first(lambda a, b: chart.embedding_derivatives(a, b).x_v, a, b)
    np.testing.assert_allclose(jet.x_uu, x_aa, atol=1e-8)
    np.testing.assert_allclose(jet.x_uv, x_ab, atol=1e-8)
    np.testing.assert_allclose(jet.x_vv, x_bb, atol=1e-8)


def test_sphere_about_the_centre() -> None:
    radius = 0.025
    chart = _chart(Constant(radius))
    rng = np.random.default_rng(1)
    a, b = rng.uniform(-1.0, 1.0, (2, 50))
    geometry = contact_geometry(chart, a, b)
    offset = geometry.point - chart.centre
    np.testing.assert_allclose(np.linalg.norm(offset, axis=-1), radius, rtol=1e-13)
    # outward normal is the radial direction; shape operator is I / radius (convex).
    np.testing.assert_allclose(geometry.frame[..., 2, :], offset / radius, atol=1e-12)
    np.testing.assert_allclose(geometry.shape[..., 0], 1 / radius, rtol=1e-10)
    np.testing.assert_allclose(geometry.shape[..., 1], 0.0, atol=1e-8)
    np.testing.assert_allclose(geometry.shape[..., 2], 1 / radius, rtol=1e-10)
    # the margin is the great-circle arc to the cone's edge.
    theta = np.arctan(np.hypot(a, b))
    np.testing.assert_allclose(chart.margin(a, b), radius * (1.0 - theta), rtol=1e-13)


def test_inverse_is_exact_on_the_surface() -> None:
    chart = _chart(Polynomial(0.02))
    rng = np.random.default_rng(2)
    a, b = rng.uniform(-1.2, 1.2, (2, 100))
    a2, b2 = chart.inverse(chart.embedding_derivatives(a, b).x)
    np.testing.assert_allclose(a2, a, atol=1e-12)
    np.testing.assert_allclose(b2, b, atol=1e-12)


def test_points_behind_the_centre_are_outside() -> None:
    chart = _chart(Constant(0.02))
    behind = chart.centre - 0.02 * chart.frame[2]
    a, b = chart.inverse(behind[None])
    assert not np.isfinite(a[0]) and not np.isfinite(b[0])
    assert chart.margin(a, b)[0] == -np.inf


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_angle": 0.0}, "max_angle"),
        ({"max_angle": math.pi / 2}, "max_angle"),
        ({"axis": [0.0, 0.0, 0.0]}, "axis"),
        ({"axis": [np.nan, 0.0, 1.0]}, "axis"),
        ({"centre": [0.0, 1.0]}, "centre"),
        ({"reference": [0.0, 0.0, 2.0]}, "parallel"),
    ],
)
def test_bad_arguments_are_named(kwargs, match) -> None:
    args = {"centre": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "max_angle": 1.0}
    args.update(kwargs)
    with pytest.raises(SurfaceError, match=match):
        RadialChart(args.pop("centre"), args.pop("axis"), Constant(0.02), **args)
