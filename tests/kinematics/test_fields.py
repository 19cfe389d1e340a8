"""Vector fields, backends and the errata of Eq. 5, 7, torsion form, 11 and 12."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env import kinematics as kin
from rolling_env.surfaces import FourierSurface

from .cases import CASES, CONVEX, PEANUT, Case


class AnalyticSurface:
    """Only ``radius(u, v, du)`` and ``alpha``: R = r0 + c cos(2u) + e sin(u) v (varies in v)."""

    alpha = 0.05
    v_range = (0.0, np.pi)

    def radius(self, u, v, du=0):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        terms = (
            0.02 + 0.004 * np.cos(2 * u) + 0.001 * np.sin(u) * v,
            -0.008 * np.sin(2 * u) + 0.001 * np.cos(u) * v,
            -0.016 * np.cos(2 * u) - 0.001 * np.sin(u) * v,
        )
        return terms[du]


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(0.1, 3.0, n),
            rng.uniform(-1.4, 1.4, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_compiled_and_numpy_backends_agree(case: Case) -> None:
    rng = np.random.default_rng(1)
    states = random_states(rng, 200)
    omega, slip = rng.normal(size=(200, 3)), 0.01 * rng.normal(size=(200, 2))
    surface, r_s = case.surface, case.sphere_radius
    for s in (None, slip):
        fast = kin.state_derivative(states, omega, surface, r_s, s, backend="compiled")
        slow = kin.state_derivative(states, omega, surface, r_s, s, backend="numpy")
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)
        fast = kin.rk4_step(states, omega, surface, r_s, 0.02, 3, s, backend="compiled")
        slow = kin.rk4_step(states, omega, surface, r_s, 0.02, 3, s, backend="numpy")
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)
        poses = kin.states_to_poses(states)
        fast = kin.rk4_step_pose(poses, omega, surface, r_s, 0.02, 3, s, backend="compiled")
        slow = kin.rk4_step_pose(poses, omega, surface, r_s, 0.02, 3, s, backend="numpy")
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("uniform", [True, False], ids=["uniform-breaks", "uneven-breaks"])
def test_compiled_path_reads_multi_interval_tables(uniform: bool) -> None:
    """Many cubic v-intervals (like a fitted surface), including v beyond the break range."""
    rng = np.random.default_rng(8)
    n_intervals, n = 40, 6
    if uniform:
        breaks = np.linspace(0.1, 3.0, n_intervals + 1)
    else:
        breaks = np.sort(np.concatenate([[0.1, 3.0], rng.uniform(0.1, 3.0, n_intervals - 1)]))
    coefficients = 1e-3 * rng.normal(size=(4, n_intervals, 2 * n + 1))
    coefficients[3, :, 0] += 0.02
    surface = FourierSurface(breaks, coefficients, alpha=0.05, v_range=(0.1, 3.0))
    states = random_states(rng, 500)
    states[:, 1] = rng.uniform(-0.2, 3.3, 500)
    states[:3, 1] = breaks[[0, 7, -1]]  # exactly on break points
    omega = rng.normal(size=(500, 3))
    kwargs = {"check_range": False}
    fast = kin.state_derivative(states, omega, surface, 0.01, backend="compiled", **kwargs)
    slow = kin.state_derivative(states, omega, surface, 0.01, backend="numpy", **kwargs)
    np.testing.assert_allclose(fast, slow, rtol=1e-11, atol=1e-11)


def test_single_state_path_equals_batched_path() -> None:
    rng = np.random.default_rng(2)
    states = random_states(rng, 4)
    omega, slip = rng.normal(size=(4, 3)), 0.01 * rng.normal(size=(4, 2))
    batched = kin.rk4_step(states, omega, CONVEX.surface, 0.01, 0.05, 4, slip)
    for k in range(4):
        single = kin.rk4_step(states[k], omega[k], CONVEX.surface, 0.01, 0.05, 4, slip[k])
        np.testing.assert_array_equal(single, batched[k])
    poses = kin.states_to_poses(states)
    batched = kin.rk4_step_pose(poses, omega, CONVEX.surface, 0.01, 0.05, 4, slip)
    single = kin.rk4_step_pose(poses[1], omega[1], CONVEX.surface, 0.01, 0.05, 4, slip[1])
    np.testing.assert_array_equal(single, batched[1])


def test_state_derivative_is_fields_times_inputs() -> None:
    rng = np.random.default_rng(3)
    states = random_states(rng, 50)
    omega, slip = rng.normal(size=(50, 3)), 0.01 * rng.normal(size=(50, 2))
    surface, r_s = PEANUT.surface, PEANUT.sphere_radius
    expected = np.einsum("bij,bj->bi", kin.vector_fields(states, surface, r_s), omega)
    expected += np.einsum("bij,bj->bi", kin.slip_fields(states, surface, r_s), slip)
    got = kin.state_derivative(states, omega, surface, r_s, slip)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_generic_surface_with_only_radius_method() -> None:
    """Any object with radius(u, v, du) and alpha works (numpy path), batch shapes broadcast."""
    rng = np.random.default_rng(4)
    states = random_states(rng, 6).reshape(2, 3, 5)
    omega = np.array([0.3, -0.2, 0.1])  # shared by the whole batch
    surface = AnalyticSurface()
    x_dot = kin.state_derivative(states, omega, surface, 0.01)
    assert x_dot.shape == (2, 3, 5)
    r, r_u, r_uu = (surface.radius(states[..., 0], states[..., 1], k) for k in range(3))
    s1, s2 = r**2 + r_u**2, r**2 - r * r_uu + 2 * r_u**2
    d = 0.01 * s2 + s1**1.5
    np.testing.assert_allclose(x_dot[..., 0], -0.01 * s1 * omega[1] / d, rtol=1e-13)
    stepped = kin.rk4_step(states, omega, surface, 0.01, 0.01)
    assert stepped.shape == (2, 3, 5) and np.all(np.isfinite(stepped))


def test_fourier_surface_subclass_opting_out_of_tables_takes_numpy_path() -> None:
    """The compiled path is a declared capability (coefficient_tables), not method sniffing."""
    from rolling_env.kinematics.compiled_surface import surface_data

    class Scaled(FourierSurface):
        def radius_derivatives(self, u, v):
            return tuple(2.0 * x for x in super().radius_derivatives(u, v))

        def radius(self, u, v, du=0, dv=0):
            return 2.0 * super().radius(u, v, du, dv)

        def coefficient_tables(self):
            return None  # the tables would not describe the doubled radius

    base = CONVEX.surface
    scaled = Scaled(base.breaks, 2.0 * base.coefficients, base.alpha)
    assert not surface_data(scaled).has_tables and surface_data(base).has_tables
    doubled = FourierSurface(base.breaks, 4.0 * base.coefficients, base.alpha)
    state, omega = np.array([0.3, 1.0, 0.2, 0.1, 0.4]), np.array([0.1, 0.5, 0.2])
    np.testing.assert_allclose(
        kin.state_derivative(state, omega, scaled, 0.01),
        kin.state_derivative(state, omega, doubled, 0.01),
        rtol=1e-13,
    )


# ------------------------------------------------------------------------------ errata


def test_erratum_eq5_derivatives_are_not_swapped() -> None:
    """R_u = sum i (a_i cos iu - b_i sin iu); the printed form swaps a_i and b_i."""
    surface = CONVEX.surface
    u, h = np.linspace(-3, 3, 13), 1e-6
    fd = (surface.radius(u + h, 1.0) - surface.radius(u - h, 1.0)) / (2 * h)
    _r, r_u, _ = kin.radius_terms(surface, u, 1.0)
    np.testing.assert_allclose(r_u, fd, atol=1e-9)
    a, b = np.array(CONVEX.a), np.array(CONVEX.b)
    i = np.arange(1, 3)[:, None]
    printed = np.sum(i * (b[:, None] * np.cos(i * u) - a[:, None] * np.sin(i * u)), axis=0)
    assert np.max(np.abs(printed - fd)) > 1e-3


def test_erratum_eq7_normal_is_orthogonal_and_outward() -> None:
    surface = PEANUT.surface
    u = np.linspace(-np.pi, np.pi, 37)
    r, r_u, _ = kin.radius_terms(surface, u, 1.0)
    frame = kin.contact_frame(u, r, r_u)
    gram = np.einsum("...ik,...jk->...ij", frame, frame)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=1e-14)
    np.testing.assert_allclose(np.cross(frame[:, 0], frame[:, 1]), frame[:, 2], atol=1e-14)
    np.testing.assert_allclose(frame[:, 2], surface.normal(u, 1.0), atol=1e-14)
    # printed z_g: second component R_u cos u - R sin u (not orthogonal to x_g)
    printed = np.stack([r_u * np.sin(u) + r * np.cos(u), r_u * np.cos(u) - r * np.sin(u)], -1)
    printed /= np.sqrt(r**2 + r_u**2)[:, None]
    assert np.max(np.abs(np.sum(printed * frame[:, 0, :2], axis=-1))) > 0.5


def _sphere_forms(u_s: float, v_s: float, r_s: float, h: float = 1e-6):
    """Montana's torsion form and the paper's printed definition, by finite differences."""

    def frame(u, v):
        return kin.sphere_frame(u, v)

    x_u = (frame(u_s + h, v_s)[0] - frame(u_s - h, v_s)[0]) / (2 * h)
    x_v = (frame(u_s, v_s + h)[0] - frame(u_s, v_s - h)[0]) / (2 * h)
    z_u = (frame(u_s + h, v_s)[2] - frame(u_s - h, v_s)[2]) / (2 * h)
    z_v = (frame(u_s, v_s + h)[2] - frame(u_s, v_s - h)[2]) / (2 * h)
    y = frame(u_s, v_s)[1]
    metric = np.array([r_s, r_s * np.cos(u_s)])
    montana = np.array([y @ x_u, y @ x_v]) / metric
    printed = np.array([y @ z_u, y @ z_v]) / metric
    return montana, printed


def test_erratum_torsion_form_definition() -> None:
    """T = y^T [x_u/|f_u|, x_v/|f_v|] gives the printed T_s = [0, -tan u_s / R_s]."""
    r_s = 0.01
    for u_s, v_s in [(0.3, 0.2), (-0.9, 2.0), (1.2, -1.0)]:
        montana, printed = _sphere_forms(u_s, v_s, r_s)
        np.testing.assert_allclose(montana, [0.0, -np.tan(u_s) / r_s], atol=1e-6)
        assert np.max(np.abs(printed - [0.0, -np.tan(u_s) / r_s])) > 1.0


def test_erratum_eq11_slip_row_has_one_over_cos_us() -> None:
    """Eq. 11's v_s row must carry 1/cos(u_s): it then reproduces g1 (and the reference)."""
    rng = np.random.default_rng(5)
    states = random_states(rng, 30)
    surface, r_s = CONVEX.surface, 0.01
    r, r_u, r_uu = kin.radius_terms(surface, states[:, 0], states[:, 1])
    _s1, s2, d = kin.shape_terms(r, r_u, r_uu, r_s)
    psi, u_s = states[:, 4], states[:, 2]
    # Eq. 11 as printed, omega_x column of the v_s row: -cos(psi) (missing 1/cos u_s)
    printed_vs_wx = -np.cos(psi)
    g1 = kin.vector_fields(states, surface, r_s)[:, :, 0]
    np.testing.assert_allclose(g1[:, 3], printed_vs_wx / np.cos(u_s), rtol=1e-13)
    assert np.max(np.abs(g1[:, 3] - printed_vs_wx)) > 0.1
    # slip column: h_x v_s component = -S2 sin(psi) / (D cos u_s)
    h_x = kin.slip_fields(states, surface, r_s)[:, :, 0]
    np.testing.assert_allclose(h_x[:, 3], -s2 * np.sin(psi) / (d * np.cos(u_s)), rtol=1e-13)


def test_erratum_eq12_psi_dot_is_wz_minus_sin_us_vs_dot() -> None:
    rng = np.random.default_rng(6)
    states = random_states(rng, 40)
    omega, slip = rng.normal(size=(40, 3)), 0.01 * rng.normal(size=(40, 2))
    x_dot = kin.state_derivative(states, omega, PEANUT.surface, 0.004, slip)
    np.testing.assert_allclose(
        x_dot[:, 4], omega[:, 2] - np.sin(states[:, 2]) * x_dot[:, 3], rtol=1e-12, atol=1e-12
    )
    fields = kin.vector_fields(states, PEANUT.surface, 0.004)
    np.testing.assert_allclose(fields[:, 4, 1], -np.sin(states[:, 2]) * fields[:, 3, 1])
    printed = kin.vector_fields(states, PEANUT.surface, 0.004, printed=True)
    assert np.max(np.abs(printed[:, 4, 1] - fields[:, 4, 1])) > 0.1
