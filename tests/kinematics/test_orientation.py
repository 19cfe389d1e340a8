"""Quaternion poses: conversions, and rolling straight through the sphere-chart poles."""

from __future__ import annotations

import numpy as np

from rolling_env import kinematics as kin

from .cases import CONVEX
from .rigid_body_reference import simulate_reference


def test_chart_pose_round_trip() -> None:
    rng = np.random.default_rng(7)
    states = np.column_stack(
        [
            rng.uniform(-3, 3, 100),
            rng.uniform(0.1, 3.0, 100),
            rng.uniform(-1.5, 1.5, 100),
            rng.uniform(-9, 9, 100),
            rng.uniform(-9, 9, 100),
        ]
    )
    poses = kin.states_to_poses(states)
    np.testing.assert_allclose(np.linalg.norm(poses[:, 2:], axis=1), 1.0, atol=1e-15)
    back = kin.poses_to_states(poses)
    np.testing.assert_allclose(back[:, :3], states[:, :3], atol=1e-9)
    np.testing.assert_allclose(kin.wrap_angle(back[:, 3:] - states[:, 3:]), 0.0, atol=1e-9)


def test_chart_rotation_realises_the_contact_conventions() -> None:
    u_s, v_s, psi = 0.4, -1.1, 2.3
    a = kin.chart_to_rotation(u_s, v_s, psi)
    np.testing.assert_allclose(a @ a.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(a), 1.0)
    x_s, y_s, z_s = kin.sphere_frame(u_s, v_s)
    np.testing.assert_allclose(a @ z_s, [0, 0, -1], atol=1e-15)  # z_s = -z_g
    np.testing.assert_allclose(a @ x_s, [np.cos(psi), -np.sin(psi), 0], atol=1e-15)
    np.testing.assert_allclose(a @ y_s, [-np.sin(psi), -np.cos(psi), 0], atol=1e-15)
    q = kin.rotation_to_quaternion(a)
    np.testing.assert_allclose(kin.quaternion_to_rotation(q), a, atol=1e-15)
    np.testing.assert_allclose(kin.rotation_to_chart(a), (u_s, v_s, psi), atol=1e-12)


def test_quaternion_conversion_is_stable_for_all_branches() -> None:
    # rotations by pi about each axis exercise every branch of Shepperd's method
    for a in (np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])):
        q = kin.rotation_to_quaternion(a)
        np.testing.assert_allclose(kin.quaternion_to_rotation(q), a, atol=1e-15)


def test_poses_roll_through_the_sphere_pole_and_match_the_reference() -> None:
    """With psi = -pi/2 and omega = (1, 0, 0), u_s_dot = 1: the contact crosses the pole
    u_s = pi/2 at t = pi/2 - 1.3 ~ 0.27 s; after t = 0.5 s a general input joins in."""
    state0 = np.array([0.3, np.pi / 2, 1.3, 0.4, -np.pi / 2])

    def omega(t: float) -> np.ndarray:
        ramp = max(t - 0.5, 0.0) ** 3
        return np.array([1.0, 4.0 * ramp, 2.0 * ramp])

    surface, r_s = CONVEX.surface, CONVEX.sphere_radius
    chart = kin.integrate_adaptive(state0, surface, r_s, 1.0, omega, rtol=1e-10, atol=1e-12)
    assert chart.event == "sphere_pole"
    np.testing.assert_allclose(chart.t_event, np.pi / 2 - 1.3, atol=1e-5)
    t_eval = np.linspace(0.0, 1.5, 16)
    pose = kin.integrate_adaptive(
        state0, surface, r_s, 1.5, omega, method="DOP853", rtol=1e-12, atol=1e-13,
        t_eval=t_eval, orientation=True,
    )  # fmt: skip
    assert pose.event is None
    np.testing.assert_allclose(pose.states[5, 2], np.pi - 1.8, atol=1e-9)  # over the pole
    expected = simulate_reference(CONVEX.reference, state0, r_s, t_eval, omega)
    diff = pose.states - expected
    diff[:, 3:] = kin.wrap_angle(diff[:, 3:])
    assert np.max(np.abs(diff)) < 1e-6
    # fixed-step pose RK4 through the pole (constant omega = (1, 0, 0) for 0.5 s)
    p = kin.states_to_poses(state0)
    for _ in range(100):
        kin.rk4_step_pose(p, omega(0.0), surface, r_s, 0.005, out=p)
    diff = kin.wrap_angle(kin.poses_to_states(p) - expected[5])
    assert np.max(np.abs(diff)) < 1e-6
