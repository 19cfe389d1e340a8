"""Fixed-step RK4 and the adaptive solve_ivp wrapper."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env import kinematics as kin
from rolling_env.errors import SingularityError
from rolling_env.surfaces import FourierSurface

from .cases import CONVEX, PEANUT

STATE = np.array([0.3, 1.4, 0.2, -0.3, 0.5])
OMEGA = np.array([0.6, -1.8, 0.9])
SLIP = np.array([0.003, -0.002])


def test_rk4_is_fourth_order() -> None:
    surface, r_s = PEANUT.surface, PEANUT.sphere_radius
    exact = kin.integrate_adaptive(
        STATE, surface, r_s, 0.8, OMEGA, SLIP, method="DOP853", rtol=1e-13, atol=1e-14
    ).states[-1]
    errors = []
    for substeps in (8, 16, 32):
        got = kin.rk4_step(STATE, OMEGA, surface, r_s, 0.8, substeps, SLIP)
        errors.append(np.max(np.abs(got - exact)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 12) & (ratios < 20)), ratios


def test_in_place_step_and_broadcast_inputs() -> None:
    states = np.tile(STATE, (5, 1))
    expected = kin.rk4_step(states, OMEGA, CONVEX.surface, 0.01, 0.05, 2)
    per_row = kin.rk4_step(states, np.tile(OMEGA, (5, 1)), CONVEX.surface, 0.01, 0.05, 2)
    np.testing.assert_array_equal(expected, per_row)
    returned = kin.rk4_step(states, OMEGA, CONVEX.surface, 0.01, 0.05, 2, out=states)
    assert returned is states
    np.testing.assert_array_equal(states, expected)
    single = STATE.copy()
    kin.rk4_step(single, OMEGA, CONVEX.surface, 0.01, 0.05, 2, out=single)
    np.testing.assert_array_equal(single, expected[0])


def test_pose_and_chart_steps_agree() -> None:
    pose = kin.states_to_poses(STATE)
    chart = STATE.copy()
    for _ in range(50):
        kin.rk4_step_pose(pose, OMEGA, PEANUT.surface, 0.004, 0.01, 2, SLIP, out=pose)
        kin.rk4_step(chart, OMEGA, PEANUT.surface, 0.004, 0.01, 2, SLIP, out=chart)
    diff = kin.poses_to_states(pose) - chart
    diff[3:] = kin.wrap_angle(diff[3:])
    assert np.max(np.abs(diff)) < 1e-9


def test_paper_tolerances_are_close_to_tight_solution() -> None:
    loose = kin.integrate_adaptive(STATE, CONVEX.surface, 0.01, 10.0, OMEGA, t_eval=[10.0])
    tight = kin.integrate_adaptive(
        STATE, CONVEX.surface, 0.01, 10.0, OMEGA, rtol=1e-10, atol=1e-12, t_eval=[10.0]
    )
    assert loose.success and loose.event is None
    assert np.max(np.abs(loose.states - tight.states)) < 0.05
    assert loose.n_rhs < tight.n_rhs


def test_event_leaving_v_range_on_a_cylinder() -> None:
    # v_g_dot = R_s w_x / alpha on a cylinder: leaves v = 2.0 at a known time
    surface = FourierSurface(
        [0.0, np.pi], FourierSurface.cylinder(0.015).coefficients, alpha=0.05, v_range=(1.0, 2.0)
    )
    trajectory = kin.integrate_adaptive(STATE, surface, 0.01, 10.0, OMEGA, rtol=1e-10, atol=1e-12)
    assert trajectory.event == "left_v_range"
    np.testing.assert_allclose(trajectory.t_event, (2.0 - 1.4) / (0.01 * 0.6 / 0.05), rtol=1e-8)
    assert not kin.in_v_range(trajectory.states[-1] + [0, 1e-3, 0, 0, 0], surface)
    assert np.all(kin.in_v_range(trajectory.states[:-1], surface))


def test_event_curvature_singularity() -> None:
    peanut = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    start = np.array([0.2, 1.5, 0.1, 0.1, 0.2])
    omega = np.array([0.0, -3.0, 0.0])  # u_g increases towards the waist at u = pi/2
    trajectory = kin.integrate_adaptive(start, peanut, 0.02, 10.0, omega, singularity_tol=1e-3)
    assert trajectory.event == "curvature_singularity"
    margin = kin.singularity_margin(trajectory.states[-1], peanut, 0.02).curvature
    np.testing.assert_allclose(margin, 1e-3, atol=1e-6)
    assert 0.2 < trajectory.states[-1, 0] < np.pi / 2


def test_step_at_d_zero_raises_singularity_error_not_nan() -> None:
    peanut = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    waist_radius = 0.013**3 / (0.013 * 0.028 - 0.013**2)
    at_waist = np.array([np.pi / 2, 1.0, 0.0, 0.0, 0.0])
    for backend in ("auto", "numpy"):
        with pytest.raises(SingularityError, match="D = R_s S2"):
            kin.rk4_step(at_waist, OMEGA, peanut, waist_radius, 0.01, backend=backend)
        with pytest.raises(SingularityError):
            kin.state_derivative(
                np.tile(at_waist, (3, 1)), OMEGA, peanut, waist_radius, backend=backend
            )
        with pytest.raises(SingularityError):
            kin.rk4_step_pose(
                kin.states_to_poses(at_waist), OMEGA, peanut, waist_radius, 0.01, backend=backend
            )


def test_degenerate_section_raises_singularity_error() -> None:
    """R = R_u = 0 (a section collapsed to a point): an error, not a NaN or ZeroDivisionError."""
    point = FourierSurface.extrusion(0.01)
    point.coefficients[3, 0, 0] = 0.0  # after construction, which refuses R = 0
    for backend in ("auto", "numpy"):
        with pytest.raises(SingularityError, match="1 \\+ R_s k_nu = 0"):
            kin.rk4_step(STATE, OMEGA, point, 0.01, 0.01, backend=backend)
        with pytest.raises(SingularityError):
            kin.pose_derivative(kin.states_to_poses(STATE), OMEGA, point, 0.01, backend=backend)
    assert kin.singularity_margin(STATE, point, 0.01).curvature == 0.0


def test_adaptive_solver_raises_at_a_singular_start() -> None:
    peanut = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    waist_radius = 0.013**3 / (0.013 * 0.028 - 0.013**2)
    at_waist = np.array([np.pi / 2, 1.0, 0.0, 0.0, 0.0])
    with pytest.raises(SingularityError, match="not finite at t = 0"):
        kin.integrate_adaptive(at_waist, peanut, waist_radius, 1.0, OMEGA, singularity_tol=0.0)


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_prepared_pose_rk4_matches_rk4_step_pose(backend: str) -> None:
    surface = PEANUT.surface
    stepper = kin.PoseRK4(surface, 0.004, 0.02, substeps=3, backend=backend)
    assert stepper.compiled is (backend == "auto")
    rng = np.random.default_rng(3)
    states = np.column_stack(
        [rng.uniform(-np.pi, np.pi, 8), rng.uniform(0.5, 2.5, 8), rng.uniform(-1, 1, (8, 3))]
    )
    poses = kin.states_to_poses(states)
    omega = rng.uniform(-2, 2, (8, 3))
    slip = rng.uniform(-0.01, 0.01, (8, 2))
    expected = kin.rk4_step_pose(poses, omega, surface, 0.004, 0.02, 3, slip, backend="numpy")
    batch = np.empty_like(poses)
    assert stepper.step_batch(poses, omega, slip, batch) == -1
    np.testing.assert_allclose(batch, expected, rtol=1e-12, atol=1e-14)
    one = np.empty(6)
    for i in range(8):
        assert stepper.step_one(poses[i], omega[i], slip[i], one)
        np.testing.assert_allclose(one, expected[i], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_prepared_pose_rk4_reports_the_singular_row(backend: str) -> None:
    peanut = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    waist_radius = 0.013**3 / (0.013 * 0.028 - 0.013**2)
    stepper = kin.PoseRK4(peanut, waist_radius, 0.01, backend=backend)
    poses = kin.states_to_poses(
        np.array([[0.3, 1.0, 0.0, 0.0, 0.0], [np.pi / 2, 1.0, 0.0, 0.0, 0.0]])
    )
    out = np.empty_like(poses)
    assert stepper.step_batch(poses, np.tile(OMEGA, (2, 1)), np.zeros((1, 2)), out) == 1
    assert not stepper.step_one(poses[1], np.asarray(OMEGA, float), np.zeros(2), out[1])


@pytest.mark.parametrize("backend", ["auto", "numpy"])
@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("size", [1, 31, 32, 33, 100])
def test_tracked_pose_rk4_matches_rk4_step_pose(backend: str, substeps: int, size: int) -> None:
    """step_tracked: the same RK4 as rk4_step_pose, u_g wrapped, carried terms correct.

    Sizes straddle the compiled kernel's block of 32 rows; the step is made in place.
    """
    surface = PEANUT.surface
    stepper = kin.PoseRK4(surface, 0.004, 0.05, substeps=substeps, backend=backend)
    rng = np.random.default_rng(size)
    states = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, size),
            rng.uniform(0.5, 2.5, size),
            rng.uniform(-1, 1, (size, 3)),
        ]
    )
    poses = kin.states_to_poses(states)
    omega = rng.uniform(-5, 5, (size, 3))
    slip = rng.uniform(-0.01, 0.01, (size, 2))
    expected = kin.rk4_step_pose(poses, omega, surface, 0.004, 0.05, substeps, slip)
    expected[:, 0] = (expected[:, 0] + np.pi) % (2 * np.pi) - np.pi
    terms = np.empty((size, 5))
    stepper.contact_terms(poses, terms)
    failed = np.ones(size, dtype=bool)
    assert stepper.step_tracked(poses, omega, slip, terms, poses, failed) == 0
    assert not failed.any()
    np.testing.assert_allclose(poses, expected, rtol=1e-12, atol=1e-13)
    assert np.all((poses[:, 0] >= -np.pi) & (poses[:, 0] < np.pi))
    r, r_u, r_uu = kin.radius_terms(surface, poses[:, 0], poses[:, 1])
    np.testing.assert_allclose(terms[:, 0], r, rtol=1e-12)
    np.testing.assert_allclose(terms[:, 1], r_u, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(terms[:, 2], r_uu, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(
        terms[:, 3:], np.column_stack([np.sin(poses[:, 0]), np.cos(poses[:, 0])]), atol=1e-15
    )


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_tracked_pose_rk4_isolates_the_singular_row(backend: str) -> None:
    peanut = FourierSurface.extrusion(0.02, b=(0.0, 0.007), length=0.17)
    waist_radius = 0.013**3 / (0.013 * 0.028 - 0.013**2)
    stepper = kin.PoseRK4(peanut, waist_radius, 0.01, backend=backend)
    poses = kin.states_to_poses(
        np.array([[0.3, 1.0, 0.0, 0.0, 0.0], [np.pi / 2, 1.0, 0.0, 0.0, 0.0], [0.2, 1.2, 0, 0, 0]])
    )
    terms = np.empty((3, 5))
    stepper.contact_terms(poses, terms)
    before, before_terms = poses.copy(), terms.copy()
    out, failed = np.empty_like(poses), np.zeros(3, dtype=bool)
    assert (
        stepper.step_tracked(poses, np.tile(OMEGA, (3, 1)), np.zeros((1, 2)), terms, out, failed)
        == 1
    )
    np.testing.assert_array_equal(failed, [False, True, False])
    np.testing.assert_array_equal(out[1], before[1])
    np.testing.assert_array_equal(terms[1], before_terms[1])
    assert np.all(np.isfinite(out)) and np.all(np.isfinite(terms))


def test_stage_sine_and_cosine_are_accurate_to_an_ulp() -> None:
    """The pose RK4's stage trig (series for small increments, libm beyond)."""
    from rolling_env.kinematics import paper_rk4

    for d in np.concatenate([np.linspace(-0.7, 0.7, 20001), [0.0, 1e-300, 3.0, -40.0]]):
        sin_d, cos_d = paper_rk4._sincos_small(d)
        assert abs(sin_d - np.sin(d)) <= 2.3e-16 * abs(np.sin(d)) + 1e-300
        assert abs(cos_d - np.cos(d)) <= 1.2e-16


def test_wrap_angle_keeps_non_finite_values_non_finite() -> None:
    from rolling_env.kinematics import paper_rk4

    for u in (0.1, np.pi, -np.pi, 3.2, -3.2, 7.0 * np.pi + 0.25, -1e6):
        w = paper_rk4._wrap_angle(u)
        assert -np.pi <= w < np.pi
        assert np.sin(w) == pytest.approx(np.sin(u), abs=1e-9)
        assert np.cos(w) == pytest.approx(np.cos(u), abs=1e-9)
    assert np.isnan(paper_rk4._wrap_angle(np.nan)) and not np.isfinite(
        paper_rk4._wrap_angle(np.inf)
    )


def test_prepared_pose_rk4_validates_its_configuration() -> None:
    with pytest.raises(kin.KinematicsError, match="sphere_radius"):
        kin.PoseRK4(PEANUT.surface, -1.0, 0.01)
    with pytest.raises(kin.KinematicsError, match="backend"):
        kin.PoseRK4(PEANUT.surface, 0.01, 0.01, backend="cuda")


def test_the_model_argument_reaches_every_integrator() -> None:
    """The right-hand side is one replaceable part: a model passed by value is used by the
    checked steps, the pose stepper and the adaptive solver."""
    frozen = kin.RollingModel(
        "frozen", "no motion (test)", numpy_rhs=lambda x, w, v, s, r, pose: np.zeros_like(x)
    )
    surface = CONVEX.surface
    state = np.array([0.3, 1.0, 0.2, 0.1, 0.4])
    assert kin.get_model("paper") is kin.MODELS["paper"]
    moved = kin.rk4_step(state, OMEGA, surface, 0.01, 0.05)
    np.testing.assert_array_equal(
        kin.rk4_step(state, OMEGA, surface, 0.01, 0.05, model=frozen), state
    )
    assert not np.allclose(moved, state)
    np.testing.assert_array_equal(
        kin.state_derivative(state, OMEGA, surface, 0.01, model=frozen), np.zeros(5)
    )
    stepper = kin.PoseRK4(surface, 0.01, 0.05, model=frozen)
    assert not stepper.compiled  # no compiled kernels: the numpy path
    pose = kin.states_to_poses(state)
    out = np.empty(6)
    assert stepper.step_one(pose, OMEGA, np.zeros(2), out)
    np.testing.assert_allclose(out, pose, atol=1e-15)
    run = kin.integrate_adaptive(state, surface, 0.01, 0.1, OMEGA, model=frozen)
    np.testing.assert_allclose(run.states[-1], state, atol=1e-15)
    with pytest.raises(kin.KinematicsError, match="model must be one of"):
        kin.rk4_step(state, OMEGA, surface, 0.01, 0.05, model="exact-but-missing")
    with pytest.raises(kin.KinematicsError, match="no compiled kernels"):
        kin.PoseRK4(surface, 0.01, 0.05, backend="compiled", model=frozen)
