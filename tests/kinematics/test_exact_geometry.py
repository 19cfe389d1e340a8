"""Local geometry of the exact model: embedding of a bent torus, frame, metric, shape
operator, connection, principal curvatures, the singular set and det Q (controllability)."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env import kinematics as kin
from rolling_env.geometry import resolve_surface
from rolling_env.kinematics import exact

from .cases import CONVEX, PEANUT
from .exact_surfaces import cone, torus_derivatives, torus_segment

RHO, A0 = 0.12, 0.02


def test_torus_segment_matches_analytic_derivatives() -> None:
    b2 = 0.004
    surface = torus_segment(RHO, 0.2, A0, b2)
    rng = np.random.default_rng(4)
    u = rng.uniform(-np.pi, np.pi, 300)
    v = rng.uniform(*surface.v_range, 300)
    jet = surface.embedding_derivatives(u, v)
    analytic = torus_derivatives(surface, RHO, A0, b2, u, v)
    # The skeleton is a cubic spline through exact circle nodes 0.1 mm apart, so it is not
    # exactly the circle: relative deviations measured 4e-12, 9e-9, 4e-12, 5e-8, 6e-5 (x_vv
    # carries the normal spline's second derivative, worst at the not-a-knot ends).
    tolerances = (5e-11, 5e-8, 5e-11, 3e-7, 3e-4)
    for k, (computed, expected) in enumerate(zip(jet[1:], analytic, strict=True)):
        error = np.max(np.abs(computed - expected)) / np.max(np.abs(expected))
        assert error < tolerances[k], (k, error)


def test_torus_principal_curvatures() -> None:
    """Circular section r on a bend of radius rho: k = 1/r and -cos u / (rho - r cos u)."""
    surface = torus_segment(RHO, 0.2, A0)
    u = np.linspace(-np.pi, np.pi, 41)
    v = np.full_like(u, 1.6)
    k = exact.principal_curvatures(surface, u, v)
    expected = np.sort(np.stack([np.full_like(u, 1 / A0), -np.cos(u) / (RHO - A0 * np.cos(u))]), 0)
    np.testing.assert_allclose(k, expected.T, rtol=1e-6, atol=1e-6)  # 1/m


@pytest.fixture(scope="module", params=["banana", "torus", "cone"])
def surface(request):
    if request.param == "torus":
        return torus_segment(0.05, 0.12, 0.015, 0.003)
    if request.param == "cone":
        return cone()
    return resolve_surface(request.param)


def test_contact_geometry_is_consistent_with_the_embedding(surface) -> None:
    """Frame orthonormal, J = [x_g, y_g] M, K from finite differences of the unit normal, and
    the connection from finite differences of x_g."""
    rng = np.random.default_rng(8)
    u = rng.uniform(-np.pi, np.pi, 50)
    v = rng.uniform(surface.v_range[0] + 0.05, surface.v_range[1] - 0.05, 50)
    g = exact.contact_geometry(surface, u, v)
    jet = surface.embedding_derivatives(u, v)
    frame = g.frame
    np.testing.assert_allclose(
        frame @ np.swapaxes(frame, -1, -2), np.broadcast_to(np.eye(3), frame.shape), atol=1e-14
    )
    np.testing.assert_allclose(np.cross(frame[:, 0], frame[:, 1]), frame[:, 2], atol=1e-14)
    np.testing.assert_allclose(frame[:, 2], jet.normal(), atol=1e-14)
    m11, m12, m22 = g.metric.T
    np.testing.assert_allclose(jet.x_u, m11[:, None] * frame[:, 0], atol=1e-16)
    np.testing.assert_allclose(
        jet.x_v, m12[:, None] * frame[:, 0] + m22[:, None] * frame[:, 1], atol=1e-15
    )
    h = 1e-6

    def at(du, dv):
        return exact.contact_geometry(surface, u + du, v + dv).frame

    # Chart velocity q_dot = (1, 0) and (0, 1): contact velocity a = M q_dot, and the normal
    # moves at [x_g, y_g] K a; x_g turns about z_g at c . q_dot.
    k_matrix = np.stack([g.shape[:, [0, 1]], g.shape[:, [1, 2]]], axis=1)
    for i, (du, dv) in enumerate([(h, 0.0), (0.0, h)]):
        d_frame = (at(du, dv) - at(-du, -dv)) / (2 * h)
        a = np.stack([m11, 0 * m11], -1) if i == 0 else np.stack([m12, m22], -1)
        ka = np.einsum("nij,nj->ni", k_matrix, a)
        expected_dn = ka[:, :1] * frame[:, 0] + ka[:, 1:] * frame[:, 1]
        scale = np.max(np.abs(expected_dn))
        assert np.max(np.abs(d_frame[:, 2] - expected_dn)) < 1e-6 * scale
        spin = np.sum(frame[:, 1] * d_frame[:, 0], axis=-1)
        assert np.max(np.abs(spin - g.connection[:, i])) < 1e-6 * max(1.0, np.max(np.abs(spin)))


def test_singular_set_on_the_inner_side_of_a_torus() -> None:
    """On the torus 1 + R_s k_parallel = 0 where cos u = rho / (R_s + r): the margin finds it."""
    rho, r, rs = 0.03, 0.01, 0.025
    surface = torus_segment(rho, 0.06, r, nodes=1001)
    u = np.linspace(0.0, 1.0, 2001)
    states = np.column_stack([u, np.full_like(u, 1.5), 0 * u, 0 * u, 0 * u])
    margin = exact.singularity_margin(states, surface, rs)
    crossing = u[np.argmax(margin.curvature > 0)]
    assert crossing == pytest.approx(np.arccos(rho / (rs + r)), abs=1e-3)
    np.testing.assert_allclose(margin.determinant, np.prod(margin.factors, -1))
    np.testing.assert_allclose(margin.factors[:, 1], 1 + rs / r, rtol=1e-6)  # the meridian


def lie_bracket_det(states, surface, rs, step=1e-6):
    """det [g1, g2, g3, [g1, g3], [g2, g3]] with brackets by central differences."""

    def field(x, i):
        omega = np.zeros(3)
        omega[i] = 1.0
        return exact.state_derivative(x, omega, surface, rs)

    def bracket(x, i, j):  # [g_i, g_j] = Dg_j g_i - Dg_i g_j
        gi, gj = field(x, i), field(x, j)
        dgj = (field(x + step * gi, j) - field(x - step * gi, j)) / (2 * step)
        dgi = (field(x + step * gj, i) - field(x - step * gj, i)) / (2 * step)
        return dgj - dgi

    return np.array(
        [
            np.linalg.det(
                np.column_stack(
                    [field(x, 0), field(x, 1), field(x, 2), bracket(x, 0, 2), bracket(x, 1, 2)]
                )
            )
            for x in states
        ]
    )


def test_det_q_matches_numerical_lie_brackets(surface) -> None:
    rng = np.random.default_rng(9)
    n = 12
    states = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(surface.v_range[0] + 0.1, surface.v_range[1] - 0.1, n),
            rng.uniform(-1.2, 1.2, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )
    rs = 0.01
    np.testing.assert_allclose(
        exact.det_q(states, surface, rs), lie_bracket_det(states, surface, rs), rtol=1e-6
    )


def test_connection_round_a_cone_is_two_pi_sin_beta() -> None:
    """x_g turns about the normal by 2 pi sin(beta) round a section of a cone of half-angle beta
    (the geodesic curvature of a parallel: 0 on a cylinder, 2 pi on a flat disc)."""
    surface = cone(a=0.012, b=0.004, ellipticity=0.0)
    beta = np.arctan(0.004 / surface.alpha)  # dR/dt = b / alpha
    u = np.linspace(0.0, 2 * np.pi, 4001)
    c_u = exact.contact_geometry(surface, u, np.full_like(u, 1.5)).connection[:, 0]
    turn = np.sum(0.5 * (c_u[1:] + c_u[:-1]) * np.diff(u))
    assert abs(turn) == pytest.approx(2 * np.pi * np.sin(beta), rel=1e-9)
    cylinder = cone(a=0.012, b=0.0, ellipticity=0.0)
    assert np.max(np.abs(exact.contact_geometry(cylinder, u, 1.5 + 0 * u).connection)) < 1e-15


def test_singularity_map_critical_radius() -> None:
    """Torus: the most concave direction is the inner equator's parallel, radius rho - r;
    prisms: the paper model's map (k_1 = min(k_nu, 0))."""
    torus = torus_segment(0.03, 0.06, 0.01, nodes=1001)
    found = exact.singularity_map(torus, 0.01, n_u=361, n_v=31)
    assert found.critical_sphere_radius == pytest.approx(0.02, rel=1e-4)
    assert not found.singular.any()
    assert exact.singularity_map(torus, 0.021, n_u=361, n_v=31).singular.any()
    peanut = PEANUT.surface
    paper = kin.singularity_map(peanut, 0.004)
    exact_map = exact.singularity_map(peanut, 0.004)
    assert exact_map.critical_sphere_radius == pytest.approx(
        paper.critical_sphere_radius, rel=1e-12
    )
    np.testing.assert_allclose(
        exact_map.curvature_margin, np.minimum(paper.curvature_margin, 1.0), rtol=1e-12
    )
    assert exact.singularity_map(CONVEX.surface, 0.01).critical_sphere_radius == np.inf
