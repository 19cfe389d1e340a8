"""TubeChart over the package's FourierSurface: margins, inverse, periodicity, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.atlas import Chart, HasWrap, TubeChart
from rolling_env.errors import SurfaceError
from rolling_env.surfaces import FourierSurface

LENGTH = 0.12  # m; alpha = LENGTH / pi


def _wavy() -> FourierSurface:
    """A prism of non-circular section ``R(u) = 0.02 + 0.003 sin u + 0.002 cos 2u`` (m)."""
    return FourierSurface.extrusion(0.02, a=[0.003, 0.0], b=[0.0, 0.002], length=LENGTH)


def test_is_a_chart_with_the_surfaces_embedding() -> None:
    surface = _wavy()
    chart = TubeChart(surface, trusted=(0.5, 2.5))
    assert isinstance(chart, Chart) and isinstance(chart, HasWrap)
    u, v = np.array([0.3, -2.0]), np.array([1.0, 2.0])
    for mine, theirs in zip(
        chart.embedding_derivatives(u, v), surface.embedding_derivatives(u, v), strict=True
    ):
        np.testing.assert_array_equal(mine, theirs)


def test_margin_is_the_arc_length_to_the_trusted_ends() -> None:
    # on a prism |X_v| = alpha everywhere, so the margin is alpha * distance in v (exact)
    chart = TubeChart(FourierSurface.cylinder(0.02, LENGTH), trusted=(0.5, 2.5))
    alpha = LENGTH / math.pi
    v = np.array([0.2, 0.5, 1.0, 1.5, 2.4, 2.9])
    expected = alpha * np.minimum(v - 0.5, 2.5 - v)
    np.testing.assert_allclose(chart.margin(np.zeros_like(v), v), expected, rtol=1e-13, atol=1e-16)
    # outside the surface's v_range (0, pi) or non-finite: no chart point
    assert np.all(chart.margin([0.0, 0.0, np.nan], [-0.1, 3.2, 1.0]) == -np.inf)


def test_margin_on_a_varying_speed_surface_matches_quadrature() -> None:
    from rolling_env.atlas import capsule_atlas

    # the capsule tube's |X_v| = r (arc length / r): the margin is r * distance in v, across
    # the rim where the profile changes from hemisphere to cylinder
    tube = capsule_atlas(0.02, 0.05).charts[0]
    v = np.array([-0.9, -0.3, 0.2, 1.0])
    lo, hi = tube.trusted
    np.testing.assert_allclose(tube.margin(0 * v, v), 0.02 * np.minimum(v - lo, hi - v), rtol=1e-12)


def test_inverse_round_trips_and_finds_the_closest_point() -> None:
    chart = TubeChart(_wavy())
    rng = np.random.default_rng(0)
    u, v = rng.uniform(-math.pi, math.pi, 200), rng.uniform(0.05, math.pi - 0.05, 200)
    points = chart.embedding_derivatives(u, v).x
    u2, v2 = chart.inverse(points)
    np.testing.assert_allclose(u2, u, atol=1e-12)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    # a point off the surface along the normal maps back to its foot point (the surface is
    # convex-ish here and the offset small against the curvature radii)
    normal = chart.embedding_derivatives(u, v).normal()
    u3, v3 = chart.inverse(points + 0.002 * normal)
    np.testing.assert_allclose(np.stack([u3, v3]), np.stack([u, v]), atol=1e-10)
    # from a given guess as well
    u4, v4 = chart.inverse(points[:5], guess=(u[:5] + 0.05, v[:5] - 0.05))
    np.testing.assert_allclose(np.stack([u4, v4]), np.stack([u[:5], v[:5]]), atol=1e-12)


def test_periodic_v_wraps_and_is_trusted_everywhere() -> None:
    from rolling_env.atlas import TorusTube
    from rolling_env.atlas.analytic import placement

    chart = TubeChart(TorusTube(0.05, 0.015, (-math.pi, math.pi), placement()), periodic_v=True)
    assert np.all(chart.margin([0.0, 1.0], [3.0, -3.1]) == np.inf)
    u, v = chart.wrap([3.5, -3.5], [3.5, -7.0])
    np.testing.assert_allclose(u, [3.5 - 2 * math.pi, -3.5 + 2 * math.pi])
    np.testing.assert_allclose(v, [3.5 - 2 * math.pi, -7.0 + 2 * math.pi])
    # the inverse of a point across the seam v = +-pi lands on it
    p = chart.embedding_derivatives(0.4, math.pi - 1e-3).x
    np.testing.assert_allclose(chart.embedding_derivatives(*chart.inverse(p)).x, p, atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"trusted": (-0.1, 1.0)}, "trusted"),
        ({"trusted": (2.0, 1.0)}, "trusted"),
        ({"trusted": (0.5, 2.5), "periodic_v": True}, "periodic"),
        ({"grid": (2, 10)}, "grid"),
    ],
)
def test_bad_arguments_are_named(kwargs, match) -> None:
    with pytest.raises(SurfaceError, match=match):
        TubeChart(_wavy(), **kwargs)


def test_not_a_tube_is_named() -> None:
    with pytest.raises(SurfaceError, match="embedding_derivatives"):
        TubeChart(object())  # type: ignore[arg-type]
    with pytest.raises(SurfaceError, match="points"):
        TubeChart(_wavy()).inverse([0.0, np.nan, 0.0])


def test_a_fitted_banana_is_a_tube_chart() -> None:
    """Over a FittedSurface (bent skeleton): inverse round trips, margins along the skeleton."""
    from rolling_env.geometry import resolve_surface

    surface = resolve_surface("banana")  # shipped fit, loaded from the package data
    v_min, v_max = surface.v_range
    lo, hi = v_min + 0.2 * (v_max - v_min), v_max - 0.2 * (v_max - v_min)
    chart = TubeChart(surface, trusted=(lo, hi))
    rng = np.random.default_rng(1)
    u, v = rng.uniform(-math.pi, math.pi, 50), rng.uniform(lo, hi, 50)
    points = chart.embedding_derivatives(u, v).x
    u2, v2 = chart.inverse(points)
    np.testing.assert_allclose(chart.embedding_derivatives(u2, v2).x, points, atol=1e-13)
    np.testing.assert_allclose(v2, v, atol=1e-10)
    # the margin is at most the skeleton-parameter distance times the largest |X_v| on the
    # line, at least times the smallest (mean value theorem), and vanishes at the ends
    grid = np.linspace(v_min, v_max, 400)
    speed = np.linalg.norm(surface.embedding_derivatives(u[:, None], grid).x_v, axis=-1)
    distance = np.minimum(v - lo, hi - v)
    margin = chart.margin(u, v)
    assert np.all(margin <= distance * speed.max(axis=1) + 1e-12)
    assert np.all(margin >= distance * speed.min(axis=1) - 1e-12)
    np.testing.assert_allclose(chart.margin(u, np.full_like(u, lo)), 0.0, atol=1e-15)
