"""Controllability (corrected Eq. 13), Lie-bracket rank and the singularity map."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env import kinematics as kin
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
