"""Controllability (corrected Eq. 13), Lie-bracket rank and the singularity map."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env import kinematics as kin
from rolling_env.errors import KinematicsError
from rolling_env.kinematics import exact
from rolling_env.surfaces import FourierSurface

from .cases import CASES, PEANUT, Case


def grid_states(n: int = 7) -> np.ndarray:
    u_g, v_g, u_s, psi = np.meshgrid(
        np.linspace(-np.pi, np.pi, n, endpoint=False),
        np.linspace(0.3, 2.8, 3),
        np.linspace(-1.2, 1.2, 4),
        np.linspace(-3.0, 3.0, 4),
        indexing="ij",
    )
    return np.stack([u_g, v_g, u_s, 0.7 * np.ones_like(u_g), psi], axis=-1).reshape(-1, 5)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_closed_form_det_q_matches_numerical_lie_brackets(case: Case) -> None:
    states = grid_states()
    q = kin.lie_bracket_matrix(states, case.surface, case.sphere_radius)
    numerical = np.linalg.det(q)
    closed = kin.det_q(states, case.surface, case.sphere_radius)
    np.testing.assert_allclose(numerical, closed, rtol=1e-6)
    assert np.all(kin.lie_bracket_rank(states, case.surface, case.sphere_radius) == 5)


def test_erratum_eq13_printed_numerator_is_wrong() -> None:
    states = grid_states(4)
    numerical = np.linalg.det(kin.lie_bracket_matrix(states, PEANUT.surface, 0.004))
    printed = kin.det_q_printed(states, PEANUT.surface, 0.004)
    assert np.min(np.abs(printed / numerical - 1.0)) > 0.5


def test_rank_drops_where_a_field_vanishes() -> None:
    """The rank check can fail: with R_s -> tiny the u_g direction collapses numerically."""
    states = grid_states(3)
    assert np.all(kin.lie_bracket_rank(states, PEANUT.surface, 1e-12) < 5)


def test_singularity_map_finds_d_zero_curve() -> None:
    # R = 0.02 + 0.007 cos 2u is concave around u = +-pi/2
    surface = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    u = np.linspace(-np.pi, np.pi, 721)
    critical = 1.0 / -np.min(surface.curvature(u, 1.0))  # from surfaces.py, not kinematics
    small = kin.singularity_map(surface, 0.9 * critical, n_u=721, n_v=5)
    assert small.singular_fraction == 0.0 and not small.crossings.any()
    np.testing.assert_allclose(small.critical_sphere_radius, critical, rtol=1e-9)
    large = kin.singularity_map(surface, 2.0 * critical, n_u=721, n_v=5)
    assert 0.0 < large.singular_fraction < 0.2
    assert large.crossings.any()
    u_singular = np.abs(large.u[large.singular[0]])
    assert np.all(np.abs(u_singular - np.pi / 2) < 0.5)
    convex = kin.singularity_map(FourierSurface.cylinder(0.02), 1.0, n_u=61, n_v=3)
    assert convex.singular_fraction == 0.0 and convex.critical_sphere_radius == np.inf


def test_singularity_margin_and_flags() -> None:
    surface = FourierSurface.cylinder(0.02)
    states = np.array([[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 1.0, np.pi / 2 - 1e-5, 0.0, 0.0]])
    margin = kin.singularity_margin(states, surface, 0.01)
    np.testing.assert_allclose(margin.curvature, 1.0 + 0.01 / 0.02)
    np.testing.assert_allclose(margin.chart, np.cos(states[:, 2]))
    flags = kin.singularity_flags(states, surface, 0.01)
    np.testing.assert_array_equal(flags, [[False, False], [False, True]])
    poses = kin.states_to_poses(states)
    np.testing.assert_array_equal(kin.singularity_margin(poses, surface, 0.01).chart, 1.0)
    # concave point of the peanut with a sphere larger than its curvature radius
    peanut = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    at_waist = np.array([np.pi / 2, 1.0, 0.0, 0.0, 0.0])
    # there R = 0.013, R_u = 0, R_uu = 0.028: curvature radius R^3 / (R R_uu - R^2)
    waist_radius = 0.013**3 / (0.013 * 0.028 - 0.013**2)
    np.testing.assert_allclose(
        kin.singularity_margin(at_waist, peanut, waist_radius).curvature, 0.0, atol=1e-12
    )
    assert kin.singularity_margin(at_waist, peanut, 1.5 * waist_radius).curvature < 0
    assert kin.singularity_flags(at_waist, peanut, 1.5 * waist_radius)[0]
    assert not kin.singularity_flags(at_waist, peanut, 0.5 * waist_radius)[0]


# ----------------------------------------------------------------- the exact model's D
# A bent torus segment: circular section r on an arc of radius rho (u = 0 faces the arc's
# centre). Principal curvatures 1/r (meridian) and -cos u / (rho - r cos u) (parallel), so
# with R_s > rho - r the exact D = (1 + R_s k_1)(1 + R_s k_2) vanishes on the two curves
# cos u = rho / (r + R_s), for every v; the paper model treats the skeleton as straight
# and sees no singularity at all there.
RHO, SECTION, RS_TORUS = 0.03, 0.01, 0.025
U_STAR = float(np.arccos(RHO / (SECTION + RS_TORUS)))  # 0.5411 rad


def _torus_margin(u: np.ndarray) -> np.ndarray:
    """Closed-form exact margin min_i (1 + R_s k_i) on the torus."""
    parallel = -np.cos(u) / (RHO - SECTION * np.cos(u))
    return 1.0 + RS_TORUS * np.minimum(1.0 / SECTION, parallel)


@pytest.fixture(scope="module")
def torus():
    from .exact_surfaces import torus_segment

    return torus_segment(RHO, 0.06, SECTION, nodes=1001)


def test_exact_margin_finds_the_torus_singular_curves(torus) -> None:
    u = np.linspace(-np.pi, np.pi, 361)
    for v in (0.3, 1.5, 2.8):
        margin = kin.curvature_margin(torus, u, np.full_like(u, v), RS_TORUS, model="exact")
        # the skeleton is a spline through exact circle nodes: 3e-7 measured
        np.testing.assert_allclose(margin, _torus_margin(u), atol=2e-6)
    found = kin.singularity_map(torus, RS_TORUS, n_u=721, n_v=7, model="exact")
    # the D = 0 curves: sign changes in u at |u| = U_STAR (grid step 2 pi / 720), every row
    for row in range(found.v.size):
        crossing = np.abs(found.u[:-1][found.crossings[row, :-1]])
        assert crossing.size == 2
        np.testing.assert_allclose(crossing, U_STAR, atol=2 * np.pi / 720)
    np.testing.assert_allclose(
        found.singular_fraction, 2 * U_STAR / (2 * np.pi), atol=2 / 720 + 1e-12
    )
    assert found.critical_sphere_radius == pytest.approx(RHO - SECTION, rel=1e-4)
    np.testing.assert_array_equal(
        found.curvature_margin, exact.singularity_map(torus, RS_TORUS, 721, 7).curvature_margin
    )
    # the paper model sees a straight tube of radius r: convex, no singular set
    assert kin.singularity_map(torus, RS_TORUS, n_u=181, n_v=7).singular_fraction == 0.0
    inside = np.array([[0.3, 1.5, 0.2, 0.1, 0.4], [1.0, 1.5, 0.2, 0.1, 0.4]])
    np.testing.assert_array_equal(
        kin.singularity_flags(inside, torus, RS_TORUS, model="exact")[:, 0], [True, False]
    )
    np.testing.assert_array_equal(kin.singularity_flags(inside, torus, RS_TORUS)[:, 0], False)
    np.testing.assert_allclose(
        kin.singularity_margin(inside, torus, RS_TORUS, model="exact").curvature,
        exact.singularity_margin(inside, torus, RS_TORUS).curvature,
        rtol=1e-14,
    )


def test_exact_det_q_and_rank_on_the_torus(torus) -> None:
    """det Q from numerical Lie brackets of the exact fields = exact.det_q; it grows like
    1 / D^2 towards the D = 0 curve and the rank stays 5 off it."""
    u = U_STAR + np.array([0.6, 0.2, 0.05, 0.01])
    states = np.column_stack([u, np.full_like(u, 1.5), 0.3 + 0 * u, 0.2 + 0 * u, 0.7 + 0 * u])
    q = kin.lie_bracket_matrix(states, torus, RS_TORUS, model="exact")
    closed = kin.det_q(states, torus, RS_TORUS, model="exact")
    np.testing.assert_allclose(np.linalg.det(q), closed, rtol=1e-5)
    assert np.all(kin.lie_bracket_rank(states, torus, RS_TORUS, model="exact") == 5)
    d = _torus_margin(u) * (1.0 + RS_TORUS / SECTION)  # D = product of both factors
    # det M = |X_u| |X_v| (orthogonal chart) = r alpha (1 - r cos u / rho)
    area = SECTION * torus.alpha * (1.0 - SECTION * np.cos(u) / RHO)
    expected = -(RS_TORUS**2) / (np.cos(states[:, 2]) * area * d**2)
    # the spline skeleton's 3e-7 margin error is amplified by 2 / margin near D = 0
    np.testing.assert_allclose(closed, expected, rtol=2e-4)
    assert np.all(np.diff(np.abs(closed)) > 0)
    with pytest.raises(KinematicsError, match="model must be one of"):
        kin.det_q(states, torus, RS_TORUS, model="nonsense")


def test_adaptive_integrator_stops_at_the_exact_singular_curve(torus) -> None:
    """Rolling along the meridian (w_y only) the contact moves at u_dot = -R_s w_y /
    (r (1 + R_s / r)) towards u = 0 and the run stops where the exact margin reaches
    singularity_tol: at cos u = (1 - tol) rho / (R_s + r (1 - tol)), a known time."""
    tol = 1e-3
    start = np.array([1.2, 1.5, 0.1, 0.1, 0.2])
    omega = np.array([0.0, 3.0, 0.0])
    run = kin.integrate_adaptive(
        start, torus, RS_TORUS, 10.0, omega, singularity_tol=tol, model="exact",
        rtol=1e-9, atol=1e-11,
    )  # fmt: skip
    assert run.event == "curvature_singularity"
    u_end = np.arccos((1 - tol) * RHO / (RS_TORUS + SECTION * (1 - tol)))
    speed = RS_TORUS * omega[1] / (SECTION + RS_TORUS)
    assert run.t_event == pytest.approx((start[0] - u_end) / speed, rel=1e-5)
    assert run.states[-1, 0] == pytest.approx(u_end, abs=1e-5)
    posed = kin.integrate_adaptive(
        start, torus, RS_TORUS, 10.0, omega, singularity_tol=tol, model="exact",
        orientation=True, rtol=1e-9, atol=1e-11,
    )  # fmt: skip
    assert posed.event == "curvature_singularity"
    assert posed.t_event == pytest.approx(run.t_event, rel=1e-7)
    # the paper model's margin there is 1 + R_s / r: it rolls on past the singular curve
    assert kin.integrate_adaptive(start, torus, RS_TORUS, 1.0, omega, model="paper").event is None


def test_models_agree_on_the_singular_set_of_a_prism() -> None:
    """On a prism the exact margin is min(1 + R_s k_nu, 1): the same D = 0 set, the same
    stop of the adaptive integrator (both models are exact on prisms)."""
    peanut = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    rs = 0.02
    paper = kin.singularity_map(peanut, rs, n_u=361, n_v=5)
    exact_map = kin.singularity_map(peanut, rs, n_u=361, n_v=5, model="exact")
    assert 0.0 < paper.singular_fraction < 0.5
    np.testing.assert_array_equal(exact_map.singular, paper.singular)
    np.testing.assert_array_equal(exact_map.crossings, paper.crossings)
    np.testing.assert_allclose(
        exact_map.curvature_margin, np.minimum(paper.curvature_margin, 1.0), atol=1e-12
    )
    start = np.array([0.2, 1.5, 0.1, 0.1, 0.2])
    omega = np.array([0.4, -3.0, 0.5])
    runs = [
        kin.integrate_adaptive(
            start,
            peanut,
            rs,
            10.0,
            omega,
            singularity_tol=1e-3,
            model=model,
            rtol=1e-10,
            atol=1e-12,
        )
        for model in ("paper", "exact")
    ]
    assert [run.event for run in runs] == ["curvature_singularity"] * 2
    assert runs[1].t_event == pytest.approx(runs[0].t_event, rel=1e-8)
    np.testing.assert_allclose(runs[1].states[-1], runs[0].states[-1], atol=1e-8)
    states = grid_states(4)
    np.testing.assert_allclose(
        kin.model_vector_fields(states, peanut, 0.004, model="exact"),
        kin.vector_fields(states, peanut, 0.004),
        rtol=1e-10,
        atol=1e-14,
    )
    np.testing.assert_allclose(
        kin.det_q(states, peanut, 0.004, model="exact"), kin.det_q(states, peanut, 0.004),
        rtol=1e-10,
    )  # fmt: skip
    np.testing.assert_allclose(
        np.linalg.det(kin.lie_bracket_matrix(states, peanut, 0.004, model="exact")),
        kin.det_q(states, peanut, 0.004),
        rtol=1e-6,
    )
