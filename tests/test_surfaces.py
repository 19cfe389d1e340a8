"""FourierSurface: the corrected Eq. 5 derivatives, normals and curvature against finite
differences and closed forms."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rolling_env.errors import GeometryError, SurfaceError
from rolling_env.surfaces import FourierSurface


def _varying_surface() -> FourierSurface:
    """Coefficients that change with v (cubic in v on two intervals, C^2 at the joint)."""
    from scipy.interpolate import CubicSpline

    v = np.linspace(0.0, np.pi, 7)
    table = np.stack(
        [
            0.02 + 0.004 * np.sin(v),  # a0
            0.001 * np.cos(v),  # a1
            0.0005 * v,  # a2
            0.0015 * np.ones_like(v),  # b1
            -0.0004 * np.sin(2 * v),  # b2
        ],
        axis=-1,
    )
    spline = CubicSpline(v, table, axis=0)
    return FourierSurface(spline.x, spline.c, alpha=0.17 / np.pi)


def test_cylinder_has_constant_radius_and_zero_derivatives() -> None:
    surface = FourierSurface.cylinder(0.015, length=0.2)
    u, v = np.meshgrid(np.linspace(-np.pi, np.pi, 9), np.linspace(0.1, 3.0, 5))
    r, r_u, r_uu = surface.radius_derivatives(u, v)
    np.testing.assert_allclose(r, 0.015)
    np.testing.assert_allclose(r_u, 0.0, atol=1e-18)
    np.testing.assert_allclose(r_uu, 0.0, atol=1e-18)
    np.testing.assert_allclose(surface.curvature(u, v), 1 / 0.015)
    assert surface.alpha == pytest.approx(0.2 / np.pi)


def test_coefficient_convention_a_pairs_with_sine() -> None:
    surface = FourierSurface.extrusion(0.02, a=[0.003], b=[0.001])
    u = 0.7
    assert surface.radius(u, 1.0) == pytest.approx(0.02 + 0.003 * np.sin(u) + 0.001 * np.cos(u))
    # The corrected Eq. 5 (the printed one swaps a_i and b_i).
    assert surface.radius(u, 1.0, du=1) == pytest.approx(0.003 * np.cos(u) - 0.001 * np.sin(u))
    assert surface.radius(u, 1.0, du=2) == pytest.approx(-(0.003 * np.sin(u) + 0.001 * np.cos(u)))


def test_u_and_v_derivatives_match_finite_differences() -> None:
    surface = _varying_surface()
    rng = np.random.default_rng(0)
    u = rng.uniform(-np.pi, np.pi, 50)
    v = rng.uniform(0.2, 2.9, 50)
    h = 1e-5
    r, r_u, r_uu = surface.radius_derivatives(u, v)
    fd_u = (surface.radius(u + h, v) - surface.radius(u - h, v)) / (2 * h)
    fd_uu = (surface.radius(u + h, v) - 2 * r + surface.radius(u - h, v)) / h**2
    fd_v = (surface.radius(u, v + h) - surface.radius(u, v - h)) / (2 * h)
    np.testing.assert_allclose(r_u, fd_u, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(r_uu, fd_uu, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(surface.radius(u, v, dv=1), fd_v, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(surface.radius(u, v, du=1), r_u)


def test_coefficients_are_c2_across_break_points() -> None:
    surface = _varying_surface()
    joints = surface.breaks[1:-1]
    for dv in (0, 1, 2):
        left = surface.fourier_coefficients(joints - 1e-12, dv=dv)
        right = surface.fourier_coefficients(joints + 1e-12, dv=dv)
        np.testing.assert_allclose(left, right, atol=1e-9)


def test_normal_is_unit_outward_and_orthogonal_to_both_tangents() -> None:
    surface = _varying_surface()
    rng = np.random.default_rng(1)
    u = rng.uniform(-np.pi, np.pi, 40)
    v = rng.uniform(0.2, 2.9, 40)
    h = 1e-6
    f_u = (surface.point(u + h, v) - surface.point(u - h, v)) / (2 * h)
    f_v = (surface.point(u, v + h) - surface.point(u, v - h)) / (2 * h)
    n = surface.normal(u, v)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0)
    cos_u = np.einsum("...i,...i->...", n, f_u) / np.linalg.norm(f_u, axis=-1)
    cos_v = np.einsum("...i,...i->...", n, f_v) / np.linalg.norm(f_v, axis=-1)
    np.testing.assert_allclose(cos_u, 0.0, atol=1e-7)
    np.testing.assert_allclose(cos_v, 0.0, atol=1e-7)
    radial = surface.point(u, v) * np.array([1.0, 1.0, 0.0])
    assert np.all(np.einsum("...i,...i->...", n, radial) > 0)


@settings(max_examples=40, deadline=None)
@given(
    a0=st.floats(0.01, 0.05),
    a=st.lists(st.floats(-0.002, 0.002), min_size=1, max_size=4),
    b=st.lists(st.floats(-0.002, 0.002), min_size=1, max_size=4),
    u=st.floats(-np.pi, np.pi),
)
def test_section_curvature_matches_planar_curve_curvature(
    a0: float, a: list[float], b: list[float], u: float
) -> None:
    """S2 / S1^1.5 equals the signed curvature of the section drawn in the plane."""
    surface = FourierSurface.extrusion(a0, a=a, b=b, length=0.1)
    h = 1e-4
    xy = surface.point(np.array([u - h, u, u + h]), 1.0)[:, :2]
    d1 = (xy[2] - xy[0]) / (2 * h)
    d2 = (xy[2] - 2 * xy[1] + xy[0]) / h**2
    planar = (d1[0] * d2[1] - d1[1] * d2[0]) / np.hypot(*d1) ** 3
    assert surface.curvature(u, 1.0) == pytest.approx(planar, rel=1e-5, abs=1e-3)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"breaks": [0.0, 0.0], "coefficients": np.zeros((4, 1, 1))}, "strictly increasing"),
        ({"breaks": [0.0, 1.0], "coefficients": np.zeros((3, 1, 1))}, "shape"),
        ({"breaks": [0.0, 1.0], "coefficients": np.full((4, 1, 1), np.nan)}, "finite"),
        ({"breaks": [0.0, 1.0], "coefficients": np.zeros((4, 1, 1)), "alpha": -1.0}, "alpha"),
        (
            {"breaks": [0.0, 1.0], "coefficients": np.zeros((4, 1, 1)), "v_range": (0.0, 4.0)},
            "v_range",
        ),
    ],
)
def test_invalid_construction_names_the_problem(kwargs: dict, message: str) -> None:
    kwargs.setdefault("alpha", 0.05)
    with pytest.raises(GeometryError, match=message):
        FourierSurface(**kwargs)


def test_invalid_derivative_order() -> None:
    surface = FourierSurface.cylinder(0.01)
    with pytest.raises(GeometryError, match="du must be"):
        surface.radius(0.0, 1.0, du=3)


# ------------------------------------------------- construction-time validation (issue 16)
def test_non_positive_radius_is_refused_with_the_value() -> None:
    with pytest.raises(SurfaceError, match=r"not positive.*R = -0\.01 m"):
        FourierSurface.cylinder(-0.01)
    with pytest.raises(SurfaceError, match="R = 0 m"):
        FourierSurface.extrusion(0.0)
    assert issubclass(SurfaceError, GeometryError)


def test_a_section_whose_radius_crosses_zero_is_refused_where_it_does() -> None:
    with pytest.raises(SurfaceError, match="crosses zero") as caught:
        FourierSurface.extrusion(0.01, b=[-0.012], length=0.1)  # R(0) = -2 mm, R(pi) = 22 mm
    message = str(caught.value)
    assert "R = -0.002 m" in message and "u = 0.0000 rad" in message
    assert "np.float64" not in message


def _dipping_surface(v_range: tuple[float, float]) -> FourierSurface:
    """R = a0(v) + a1 sin u with a0 = 0.02 - 0.002 v^3: negative only past v ~ 2.13."""
    coefficients = np.zeros((4, 1, 3))
    coefficients[0, 0, 0] = -0.002
    coefficients[3, 0, 0] = 0.02
    coefficients[3, 0, 1] = 0.001  # a1: an off-centre section, R = a0 + a1 sin u
    return FourierSurface([0.0, np.pi], coefficients, alpha=0.05, v_range=v_range)


def test_radius_is_checked_only_over_v_range_and_located_by_the_true_radius() -> None:
    inside = _dipping_surface((0.1, 2.0))  # a0 > 0.0037 there: accepted
    u = np.linspace(-np.pi, np.pi, 721)
    v = np.linspace(0.1, 2.0, 400)
    assert inside.radius(u[None, :], v[:, None]).min() > 0.0  # independent dense check
    with pytest.raises(SurfaceError, match="crosses zero") as caught:
        _dipping_surface((0.1, 3.0))
    found = {k: float(x) for k, x in re.findall(r"(u|v) = (-?[\d.]+) rad", str(caught.value))}
    # The reported place has a negative radius by FourierSurface.radius itself ...
    assert _dipping_surface((0.1, 2.0)).radius(found["u"], found["v"]) < 0.0
    # ... and is the minimum: v_max and the bottom of the sine (u = -pi/2).
    assert found["v"] == pytest.approx(3.0)
    assert found["u"] == pytest.approx(-np.pi / 2, abs=0.05)


def test_non_finite_coefficients_are_named_with_their_index() -> None:
    coefficients = FourierSurface.extrusion(0.02, a=[0.001]).coefficients.copy()
    coefficients[2, 0, 1] = np.inf
    with pytest.raises(SurfaceError, match=r"coefficients\[2, 0, 1\] = inf"):
        FourierSurface([0.0, np.pi], coefficients, alpha=0.05)
