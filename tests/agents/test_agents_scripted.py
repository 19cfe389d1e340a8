"""The scripted model-based controller (agents/scripted.py), on analytic surfaces.

The controller is checked against the kinematics module it builds on: its metric
relation between the two contact velocities against the Eq. 12 vector fields, the deadbeat
object-task law against one exact RK4 step on a cylinder, the full task's drilling step
against the rotation of the sphere about the contact normal (quaternion pose), and
closed-loop convergence on a non-circular prism for every task; then held success (within
tolerance at the last step of episodes that do not end on success) on the real envs.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.scripted import (
    ControllerGains,
    ScriptedController,
    object_error,
    scripted_omega,
    sphere_error,
)
from rolling_env.errors import ConfigError
from rolling_env.kinematics import (
    poses_to_states,
    quaternion_to_rotation,
    radius_terms,
    rk4_step,
    rk4_step_pose,
    states_to_poses,
    vector_fields,
    wrap_angle,
)
from rolling_env.surfaces import FourierSurface

SPHERE_RADIUS = 0.01
DT = 0.05
W_MAX = 10.0


def random_states(rng, n, v_range=(0.6, 2.5)):
    return np.stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(*v_range, n),
            rng.uniform(-1.2, 1.2, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi, np.pi, n),
        ],
        axis=-1,
    )


def omega_of(states, goals, surface, task):
    """The controller at the tests' sphere, speed limit and control period."""
    return scripted_omega(
        states,
        goals,
        surface,
        sphere_radius=SPHERE_RADIUS,
        task=task,
        max_angular_speed=W_MAX,
        control_dt=DT,
    )


def close_loop(surface, states, goals, task, steps=200):
    for _ in range(steps):
        omega = omega_of(states, goals, surface, task)
        assert np.all(np.abs(omega) <= W_MAX + 1e-9)
        states = rk4_step(states, omega, surface, SPHERE_RADIUS, DT, 2)
    d_object = np.linalg.norm(object_error(states, goals, surface)[0], axis=-1)
    d_sphere = np.linalg.norm(sphere_error(states, goals, SPHERE_RADIUS), axis=-1)
    spin = np.abs(wrap_angle(states[:, 4] - goals[:, 4]))
    return d_object, d_sphere, spin


def test_contact_velocities_are_related_by_the_contact_reflection():
    """b = R_psi a in metric units, with a, b from the kinematics' vector fields."""
    rng = np.random.default_rng(0)
    surface = FourierSurface.extrusion(0.03, a=[0.004], b=[0.002], length=0.2)
    states = random_states(rng, 50)
    omega = rng.normal(size=(50, 3))
    x_dot = np.einsum("bij,bj->bi", vector_fields(states, surface, SPHERE_RADIUS), omega)
    r, r_u, _ = radius_terms(surface, states[:, 0], states[:, 1])
    a = np.stack([np.sqrt(r * r + r_u * r_u) * x_dot[:, 0], surface.alpha * x_dot[:, 1]], -1)
    b = SPHERE_RADIUS * np.stack([x_dot[:, 2], np.cos(states[:, 2]) * x_dot[:, 3]], -1)
    c, s = np.cos(states[:, 4]), np.sin(states[:, 4])
    expected = np.stack([c * a[:, 0] - s * a[:, 1], -s * a[:, 0] - c * a[:, 1]], -1)
    np.testing.assert_allclose(b, expected, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1))


def test_sphere_error_is_the_great_circle_vector():
    states = np.array([[0.0, 1.0, 0.0, 0.0, 0.0]])
    goals = np.array([[0.0, 1.0, 0.3, 0.0, 0.0]])  # 0.3 rad north along the meridian
    np.testing.assert_allclose(sphere_error(states, goals, 2.0), [[0.6, 0.0]], atol=1e-12)
    goals = np.array([[0.0, 1.0, 0.0, -0.2, 0.0]])  # along the equator
    np.testing.assert_allclose(np.abs(sphere_error(states, goals, 2.0)), [[0.0, 0.4]], atol=1e-12)


def test_object_law_is_deadbeat_on_a_cylinder():
    """On a cylinder the inverse map is exact: gain 1 lands on the goal in one step."""
    surface = FourierSurface.cylinder(0.03, length=0.2)
    states = np.array([[0.1, 1.5, 0.2, 0.3, 0.4], [-3.0, 1.0, -0.5, 1.0, 2.0]])
    goals = states + np.array([[0.05, 0.02, 0, 0, 0], [-0.1, -0.01, 0, 0, 0]])
    goals[1, 0] = np.pi - 0.05  # across the +-pi seam: the short way round
    omega = scripted_omega(
        states,
        goals,
        surface,
        sphere_radius=SPHERE_RADIUS,
        task="object",
        max_angular_speed=1e3,
        control_dt=DT,
        gains=ControllerGains(gain=1.0),
    )
    assert np.all(omega[:, 2] == 0.0)
    after = rk4_step(states, omega, surface, SPHERE_RADIUS, DT, 4)
    np.testing.assert_allclose(np.angle(np.exp(1j * (after[:, 0] - goals[:, 0]))), 0, atol=1e-9)
    np.testing.assert_allclose(after[:, 1], goals[:, 1], atol=1e-12)


@pytest.mark.parametrize("task", ["object", "contacts", "full"])
def test_closed_loop_converges_on_a_prism(task):
    rng = np.random.default_rng(1)
    surface = FourierSurface.extrusion(0.03, a=[0.004], b=[0.002], length=0.2)
    states, goals = random_states(rng, 60), random_states(rng, 60)
    d_object, d_sphere, spin = close_loop(surface, states, goals, task)
    assert np.mean(d_object < 0.01) == 1.0
    if task == "contacts":
        assert np.mean((d_object < 0.01) & (d_sphere < 0.01)) >= 0.95
    if task == "full":  # at the tight tier: 5 mm, 0.3 rad on the sphere, 0.2 rad of spin
        held = (d_object < 0.005) & (d_sphere < 0.3 * SPHERE_RADIUS) & (spin < 0.2)
        assert np.mean(held) >= 0.95


def tapered_elliptic_surface():
    """A straight skeleton with taper and an elliptic section, ``R = a + b v + e cos 2u``:
    not a prism, so the exact model (meridian curvature, non-orthogonal chart, connection)
    differs from the paper model there."""
    coefficients = np.zeros((4, 1, 5))
    coefficients[2, 0, 0], coefficients[3, 0, 0], coefficients[3, 0, 4] = 0.003, 0.02, 0.003
    return FourierSurface([0.0, np.pi], coefficients, 0.2 / np.pi, (0.1, 3.0))


@pytest.mark.parametrize("task", ["contacts", "full"])
def test_closed_loop_with_the_exact_model_on_a_tapered_surface(task):
    """The controller with model="exact" steering the exact kinematics (exact.rk4_step)
    holds both contacts (and the spin) at the tight tier on a non-prism surface."""
    from rolling_env.kinematics import exact

    rng = np.random.default_rng(2)
    surface = tapered_elliptic_surface()
    states, goals = random_states(rng, 40), random_states(rng, 40)
    for _ in range(200):
        omega = scripted_omega(
            states, goals, surface, sphere_radius=SPHERE_RADIUS, task=task,
            max_angular_speed=W_MAX, control_dt=DT, model="exact",
        )  # fmt: skip
        assert np.all(np.abs(omega) <= W_MAX + 1e-9)
        states = exact.rk4_step(states, omega, surface, SPHERE_RADIUS, DT, 2)
    d_object = np.linalg.norm(object_error(states, goals, surface)[0], axis=-1)
    d_sphere = np.linalg.norm(sphere_error(states, goals, SPHERE_RADIUS), axis=-1)
    spin = np.abs(wrap_angle(states[:, 4] - goals[:, 4]))
    held = (d_object < 0.005) & (d_sphere < 0.3 * SPHERE_RADIUS)
    if task == "full":
        held &= spin < 0.2
    assert np.mean(held) >= 0.95, np.mean(held)


def _rotation_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_full_task_drills_in_place_by_the_commanded_angle():
    """With both contacts reached, the full task spins about the contact normal only.

    Geometric check, independent of the chart form of ``g3``: the sphere turns at
    ``-w_z z_g`` relative to the object, so over a step its orientation becomes
    ``A' = R_z(-w_z dt) A`` (A: sphere body -> contact frame). The contact point on the
    sphere ``-R_s A^T e_z`` is fixed by it, and ``A x_s = (cos psi, -sin psi, 0)`` turns into
    ``(cos(psi + w_z dt), -sin(psi + w_z dt), 0)``: psi grows by exactly ``w_z dt``.
    """
    rng = np.random.default_rng(4)
    surface = FourierSurface.extrusion(0.03, a=[0.004], b=[0.002], length=0.2)
    goals = random_states(rng, 40)
    states = goals.copy()
    states[:, 4] = wrap_angle(goals[:, 4] + rng.uniform(-np.pi, np.pi, 40))
    states[:5, :4] += 2e-6  # within hold_distance: still drills
    omega = omega_of(states, goals, surface, "full")
    np.testing.assert_array_equal(omega[:, :2], 0.0)
    expected_rate = np.clip(0.8 * wrap_angle(goals[:, 4] - states[:, 4]) / DT, -W_MAX, W_MAX)
    np.testing.assert_allclose(omega[:, 2], expected_rate, rtol=1e-12)
    poses = states_to_poses(states)
    # RK4's error on a rotation of up to 0.5 rad per step is ~(0.5 / substeps)^5 / 120
    after = rk4_step_pose(poses, omega, surface, SPHERE_RADIUS, DT, 32)
    for before_q, after_q, w_z in zip(poses[:, 2:], after[:, 2:], omega[:, 2]):
        expected = _rotation_z(-w_z * DT) @ quaternion_to_rotation(before_q)
        np.testing.assert_allclose(quaternion_to_rotation(after_q), expected, atol=1e-10)
    new_states = poses_to_states(after)
    np.testing.assert_allclose(new_states[:, :2], states[:, :2], atol=1e-12)
    np.testing.assert_allclose(
        wrap_angle(new_states[:, 3] - states[:, 3]), 0.0, atol=1e-9
    )  # v_s (the chart's longitude) and u_s: the contact on the sphere does not move
    np.testing.assert_allclose(new_states[:, 2], states[:, 2], atol=1e-9)
    np.testing.assert_allclose(
        wrap_angle(new_states[:, 4] - states[:, 4] - omega[:, 2] * DT), 0.0, atol=1e-9
    )
    # far from the goals the full task is the contacts law (the pursuit)
    far = states.copy()
    far[:, 1] += 0.5  # alpha * 0.5 = 3.2 cm on the object: beyond plan_distance
    np.testing.assert_array_equal(
        omega_of(far, goals, surface, "full"), omega_of(far, goals, surface, "contacts")
    )


def test_unsupported_task_and_env():
    surface = FourierSurface.cylinder(0.03)
    with pytest.raises(ConfigError, match=r"task in \('object', 'contacts', 'full'\).*'spin'"):
        scripted_omega(
            np.zeros((1, 5)),
            np.zeros((1, 5)),
            surface,
            sphere_radius=0.01,
            task="spin",
            max_angular_speed=1.0,
            control_dt=0.1,
        )

    class NotRolling:
        num_envs = 1

        def get_attr(self, name, indices=None):
            raise AttributeError(name)

    with pytest.raises(ConfigError, match=r"needs a RollingContact env"):
        ScriptedController.for_vec_env(NotRolling())


@pytest.mark.usefixtures("need_rolling_env")
@pytest.mark.parametrize(
    ("task", "slip", "tolerance", "version"),
    [
        ("object", False, 0.01, "v0"),
        ("contacts", False, 0.01, "v0"),
        ("full", False, 0.01, "v0"),
        ("object", True, 0.01, "v0"),
        ("full", False, 0.002, "v0"),
        ("object", False, 0.002, "v1"),
        ("contacts", False, 0.002, "v1"),
        ("full", False, 0.002, "v1"),
    ],
)
def test_scripted_controller_holds_the_goal_in_the_rolling_contact_env(
    task, slip, tolerance, version
):
    """Held success (every task term within tolerance at the last of 200 steps; episodes do
    not end on success) on the real env (fitted carrot, banana, egg) through the evaluation
    pipeline, with the paper model (v0) and the exact model (v1). 2 mm is tighter than the
    issue's tight tier on every term (5 mm on the object, 0.3 rad = 3 mm on the sphere,
    0.2 rad of spin). With slip the two slip actions stay at zero (pure rolling)."""
    from agents.config import parse_config
    from agents.training import evaluate_policy_on_objects

    kwargs = {"task": task, "slip": slip, "goal_tolerance": tolerance}
    raw = {
        "algo": "ppo",
        "env": {
            "id": f"RollingContact-{version}",
            "kwargs": {**kwargs, "terminate_on_success": False},
        },
        "hyperparams": {"n_envs": 1},
    }
    config = parse_config(raw, object_name="carrot")
    results = evaluate_policy_on_objects(
        ScriptedController.for_vec_env,
        config,
        objects=["carrot", "banana", "egg"],
        n_episodes=30,
        seed=3,
        n_envs=30,
    )
    for name, summary in results.items():
        assert summary["length_mean"] == 200.0, (name, summary)  # nothing ended early
        assert summary["success_rate"] >= 0.95, (name, summary)
