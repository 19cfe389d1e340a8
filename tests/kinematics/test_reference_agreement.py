"""Corrected Eq. 11-12 against the independent 3-D rigid-body model (rigid_body_reference).

Issue 4 requires agreement to better than 1e-6 over 5 s on a cylinder, an extruded convex
Fourier section and a semi-convex (peanut) section, with constant and time-varying omega and
with slip, and the printed g2 to disagree.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rolling_env import kinematics as kin

from .cases import CASES, CYLINDER, PEANUT, Case
from .rigid_body_reference import simulate_reference

T_EVAL = np.linspace(0.0, 5.0, 26)
STATE0 = np.array([1.0, np.pi / 2, 0.1, 0.1, np.pi / 2])


def omega_constant(t: float) -> np.ndarray:
    return np.array([0.8, -2.5, 0.6])


def omega_varying(t: float) -> np.ndarray:
    return np.array([0.8 * np.cos(1.3 * t), -2.5 + np.sin(0.7 * t), 0.6 * np.sin(2.0 * t)])


def slip_varying(t: float) -> np.ndarray:
    return np.array([0.004 * np.sin(t), -0.003 * np.cos(0.5 * t)])


INPUTS = {
    "constant": (omega_constant, None),
    "time-varying": (omega_varying, None),
    "slip": (omega_varying, slip_varying),
}


@functools.cache
def reference(case: Case, inputs: str) -> np.ndarray:
    omega, slip = INPUTS[inputs]
    return simulate_reference(case.reference, STATE0, case.sphere_radius, T_EVAL, omega, slip)


def chart_error(a: np.ndarray, b: np.ndarray) -> float:
    """Max abs difference of chart states, with v_s and psi compared modulo 2 pi."""
    diff = np.asarray(a) - np.asarray(b)
    diff[..., 3:] = kin.wrap_angle(diff[..., 3:])
    return float(np.max(np.abs(diff)))


@pytest.mark.parametrize("inputs", list(INPUTS))
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_corrected_model_matches_rigid_body_reference(case: Case, inputs: str) -> None:
    omega, slip = INPUTS[inputs]
    expected = reference(case, inputs)
    trajectory = kin.integrate_adaptive(
        STATE0, case.surface, case.sphere_radius, 5.0, omega, slip,
        method="DOP853", rtol=1e-12, atol=1e-13, t_eval=T_EVAL,
    )  # fmt: skip
    assert trajectory.event is None
    assert chart_error(trajectory.states, expected) < 1e-6
    # the motion is substantial, so the agreement is not trivial
    assert np.ptp(expected[:, 0]) > 1.5 and np.ptp(expected[:, 2]) > 0.5


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_quaternion_pose_matches_rigid_body_reference(case: Case) -> None:
    expected = reference(case, "slip")
    trajectory = kin.integrate_adaptive(
        STATE0, case.surface, case.sphere_radius, 5.0, omega_varying, slip_varying,
        method="DOP853", rtol=1e-12, atol=1e-13, t_eval=T_EVAL, orientation=True,
    )  # fmt: skip
    assert chart_error(trajectory.states, expected) < 1e-6


def test_rk45_at_tight_tolerance_matches_reference() -> None:
    trajectory = kin.integrate_adaptive(
        STATE0, PEANUT.surface, PEANUT.sphere_radius, 5.0, omega_varying, slip_varying,
        method="RK45", rtol=1e-10, atol=1e-12, t_eval=T_EVAL,
    )  # fmt: skip
    assert chart_error(trajectory.states, reference(PEANUT, "slip")) < 1e-6


def test_fixed_step_rk4_matches_reference() -> None:
    """Zero-order-hold RK4 with constant inputs is exact up to O(dt^4)."""
    expected = reference(PEANUT, "constant")
    state = STATE0.copy()
    omega = omega_constant(0.0)
    steps_per_sample = 40  # dt = 5 ms
    got = [state.copy()]
    for _ in range(len(T_EVAL) - 1):
        for _ in range(steps_per_sample):
            kin.rk4_step(state, omega, PEANUT.surface, PEANUT.sphere_radius, 0.2 / 40, out=state)
        got.append(state.copy())
    assert chart_error(np.array(got), expected) < 1e-6


def test_printed_g2_disagrees_with_reference() -> None:
    """Erratum Eq. 12: the printed fifth component of g2 gives a visibly wrong psi."""
    case = CASES[1]
    surface, r_s = case.surface, case.sphere_radius

    def printed_rhs(t: float, x: np.ndarray) -> np.ndarray:
        return kin.vector_fields(x, surface, r_s, printed=True) @ omega_varying(t)

    def corrected_rhs(t: float, x: np.ndarray) -> np.ndarray:
        return kin.vector_fields(x, surface, r_s) @ omega_varying(t)

    # One second suffices (later the printed model wanders towards a sphere pole).
    t_eval = T_EVAL[:6]
    expected = reference(case, "time-varying")[:6]
    runs = {}
    for name, rhs in (("printed", printed_rhs), ("corrected", corrected_rhs)):
        sol = solve_ivp(rhs, (0.0, 1.0), STATE0, "DOP853", t_eval, rtol=1e-12, atol=1e-13)
        assert sol.success
        runs[name] = chart_error(sol.y.T, expected)
    assert runs["corrected"] < 1e-6
    assert runs["printed"] > 0.1


def test_cylinder_closed_form() -> None:
    """On a cylinder of radius r: u_g_dot = -R_s w_y / (R_s + r), v_g_dot = R_s w_x / alpha."""
    rng = np.random.default_rng(0)
    surface, r_s = CYLINDER.surface, CYLINDER.sphere_radius
    r = CYLINDER.a0
    states = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, 50),
            rng.uniform(0.2, 2.9, 50),
            rng.uniform(-1.3, 1.3, 50),
            rng.uniform(-np.pi, np.pi, 50),
            rng.uniform(-np.pi, np.pi, 50),
        ]
    )
    omega = rng.normal(size=(50, 3))
    x_dot = kin.state_derivative(states, omega, surface, r_s)
    np.testing.assert_allclose(x_dot[:, 0], -r_s * omega[:, 1] / (r_s + r), rtol=1e-13)
    np.testing.assert_allclose(x_dot[:, 1], r_s * omega[:, 0] / surface.alpha, rtol=1e-13)
    # and integrated over 5 s with constant omega, u_g and v_g are linear in t
    trajectory = kin.integrate_adaptive(
        STATE0, surface, r_s, 5.0, omega_constant, rtol=1e-10, atol=1e-12, t_eval=T_EVAL
    )
    w = omega_constant(0.0)
    np.testing.assert_allclose(
        trajectory.states[:, 0], STATE0[0] - r_s * w[1] / (r_s + r) * T_EVAL, atol=1e-9
    )
    np.testing.assert_allclose(
        trajectory.states[:, 1], STATE0[1] + r_s * w[0] / surface.alpha * T_EVAL, atol=1e-9
    )
