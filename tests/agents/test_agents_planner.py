"""The two-roll planner (agents/planner.py) and the goal-centred sphere frame it plans in.

The plan is checked against the equations it claims to solve, the tangent-plane model
(rolls move the object error by ``-A``, the sphere error by ``-conj(z A)``, psi held)
against short RK4 steps of the kinematics in the goal-centred frame (exact to first order at
the goal), the hold spin against the goal chart's analytic drift, and the
near-goal approach against the pursuit it replaces.
"""

from __future__ import annotations

import numpy as np

from agents.planner import plan_two_rolls, rolling_rates
from agents.scripted import (
    ControllerGains,
    _rotate,
    goal_frame_hold_spin,
    goal_sphere_frame,
    object_error,
    scripted_omega,
    sphere_chart_frame,
    sphere_error,
)
from rolling_env.kinematics import (
    poses_to_states,
    radius_terms,
    rk4_step,
    rk4_step_pose,
    shape_terms,
    states_to_poses,
    vector_fields,
    wrap_angle,
)
from rolling_env.surfaces import FourierSurface

SPHERE_RADIUS = 0.01
W_MAX = 5.0
DT = 0.05
SURFACE = FourierSurface.extrusion(0.03, a=[0.004], b=[0.002], length=0.2)


def _p(states):
    r_vals = radius_terms(SURFACE, states[:, 0], states[:, 1])
    s1, _, d = shape_terms(*r_vals, SPHERE_RADIUS)
    return s1 * np.sqrt(s1) / d


def _near_pairs(rng, n, spread):
    """Goals away from the chart poles and states within ``spread`` (rad) of them."""
    goals = np.stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(0.8, 2.3, n),
            rng.uniform(-1.2, 1.2, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi, np.pi, n),
        ],
        axis=-1,
    )
    states = goals + rng.uniform(-spread, spread, (n, 5)) * np.array([1, 0.2, 1, 1, 0])
    states[:, 4] = rng.uniform(-np.pi, np.pi, n)
    return states, goals


def _planning_frame(states, goals):
    """Object error E_1, sphere error E_2 = conj(e_sph') and psi' in the goal frame."""
    e_obj = object_error(states, goals, SURFACE)[0]
    beta, sin_lat = goal_sphere_frame(states, goals)
    e_sph = _rotate(sphere_error(states, goals, SPHERE_RADIUS), -beta)
    e1 = e_obj[:, 0] + 1j * e_obj[:, 1]
    e2 = e_sph[:, 0] - 1j * e_sph[:, 1]
    return e1, e2, states[:, 4] + beta, sin_lat


def test_two_roll_plans_solve_the_tangent_plane_equations():
    rng = np.random.default_rng(0)
    n = 200
    e_obj = rng.normal(size=(n, 2)) * 3e-3
    e_sph = rng.normal(size=(n, 2)) * 3e-3
    e_sph[:20] = _rotate(e_obj[:20] * [1, -1], -rng.uniform(-3, 3, 20))  # equal lengths
    psi = rng.uniform(-np.pi, np.pi, n)
    goal_psi = rng.uniform(-np.pi, np.pi, n)
    p = rng.uniform(0.5, 1.0, n)
    residual = 5e-5
    plan = plan_two_rolls(
        e_obj,
        e_sph,
        psi,
        p,
        sphere_radius=SPHERE_RADIUS,
        max_angular_speed=W_MAX,
        goal_psi=goal_psi,
        one_roll_residual=residual,
    )
    e1 = e_obj[:, 0] + 1j * e_obj[:, 1]
    e2 = e_sph[:, 0] - 1j * e_sph[:, 1]
    z1, z2 = np.exp(1j * plan.psi_1), np.exp(1j * plan.psi_2)
    assert np.all(np.isfinite(plan.time))
    np.testing.assert_allclose(plan.roll_1 + plan.roll_2, e1, atol=1e-15)
    sphere_left = np.abs(z1 * plan.roll_1 + z2 * plan.roll_2 - e2)
    one_roll = plan.roll_2 == 0.0
    assert np.all(sphere_left[~one_roll] < 1e-15)
    assert np.all(sphere_left[one_roll] <= residual)

    def roll_time(roll):  # |A| / v_max(A): the saturated speed of (w_x, w_y)
        peak = np.maximum(np.abs(roll.imag), np.abs(roll.real) / p[: roll.size])
        return peak / (SPHERE_RADIUS * W_MAX)

    # the equal-length rows can use one straight roll: no plan is slower than that one
    # (spin to the straight psi, roll E_1, spin to the goal psi)
    straight = np.angle(e2[:20]) - np.angle(e1[:20])
    straight_time = (
        np.abs(wrap_angle(straight - psi[:20])) / W_MAX
        + roll_time(e1[:20])
        + np.abs(wrap_angle(goal_psi[:20] - straight)) / W_MAX
    )
    assert np.all(plan.time[:20] <= straight_time + 1e-12)
    # the plan's time is that of its parts (spins at w_max, rolls at the saturated speed)
    expected = (
        np.abs(wrap_angle(plan.psi_1 - psi)) / W_MAX
        + roll_time(plan.roll_1)
        + np.abs(wrap_angle(plan.psi_2 - plan.psi_1)) / W_MAX
        + roll_time(plan.roll_2)
        + np.abs(wrap_angle(goal_psi - plan.psi_2)) / W_MAX
    )
    np.testing.assert_allclose(plan.time, expected, rtol=1e-10)


def test_plans_that_leave_the_v_range_are_excluded():
    e_obj = np.array([[0.0, 0.0]])
    e_sph = np.array([[2e-3, 0.0]])  # only the sphere must move: rolls out and back
    psi = np.array([0.0])
    kwargs = {"sphere_radius": SPHERE_RADIUS, "max_angular_speed": W_MAX, "alpha": 0.05}
    free = plan_two_rolls(e_obj, e_sph, psi, np.ones(1), **kwargs)
    assert abs(free.roll_1.imag[0]) > 1e-4  # the unconstrained plan moves along v
    room = (np.array([0.0]), np.array([0.0]))  # no room along v at all
    boxed = plan_two_rolls(e_obj, e_sph, psi, np.ones(1), v_room=room, **kwargs)
    assert np.isfinite(boxed.time[0]) and abs(boxed.roll_1.imag[0]) < 1e-15
    assert boxed.time[0] >= free.time[0]


def test_goal_frame_hold_spin_against_the_chart_formula():
    """The finite-difference hold spin (from the vector fields) equals the analytic one of
    the goal-centred chart: ``psi'_dot = w_z - sin(u') v'_dot`` (T_s M_s = [0, -sin u]), the
    sphere contact moving at ``b' = conj(e^{i psi'} A)``, ``A = R_s (-p w_y + i w_x)``, so
    ``w_z = tan(u') b'_v / R_s``."""
    rng = np.random.default_rng(1)
    states, goals = _near_pairs(rng, 50, 0.4)
    rates = rng.normal(size=(50, 2))
    fields = vector_fields(states, SURFACE, SPHERE_RADIUS)
    hold = goal_frame_hold_spin(states, goals, rates, fields)
    beta, sin_lat = goal_sphere_frame(states, goals)
    speed = SPHERE_RADIUS * (-_p(states) * rates[:, 1] + 1j * rates[:, 0])
    b_v = -np.imag(np.exp(1j * (states[:, 4] + beta)) * speed)
    analytic = sin_lat / np.sqrt(1 - sin_lat**2) * b_v / SPHERE_RADIUS
    np.testing.assert_allclose(hold, analytic, rtol=1e-6, atol=1e-8)
    assert np.max(np.abs(analytic)) > 0.1  # the check is not trivially zero


def test_goal_sphere_frame_is_the_chart_about_the_goals_north_direction():
    rng = np.random.default_rng(2)
    states, goals = _near_pairs(rng, 50, 0.4)
    beta, sin_lat = goal_sphere_frame(states, goals)
    # at the goal the frame is the goal's chart frame
    beta_0, lat_0 = goal_sphere_frame(goals, goals)
    np.testing.assert_allclose(beta_0, 0.0, atol=1e-12)
    np.testing.assert_allclose(lat_0, 0.0, atol=1e-12)
    # explicit frame: e_u' = (k - (k.n) n)/|.|, e_v' = n x e_u'; components of the sphere error
    n, e_u, e_v = sphere_chart_frame(states[:, 2], states[:, 3])
    _, k, _ = sphere_chart_frame(goals[:, 2], goals[:, 3])
    np.testing.assert_allclose(sin_lat, np.sum(k * n, -1), atol=1e-12)
    e_u_k = k - np.sum(k * n, -1)[:, None] * n
    e_u_k /= np.linalg.norm(e_u_k, axis=-1)[:, None]
    e_v_k = np.cross(n, e_u_k)
    np.testing.assert_allclose(np.cross(n, e_u), e_v, atol=1e-12)  # same handedness
    vector = sphere_error(states, goals, 1.0)
    vector_3d = vector[:, :1] * e_u + vector[:, 1:] * e_v
    expected = np.stack([np.sum(vector_3d * e_u_k, -1), np.sum(vector_3d * e_v_k, -1)], -1)
    np.testing.assert_allclose(_rotate(vector, -beta), expected, atol=1e-12)


def _model_step_errors(states, goals, velocity, dt):
    """One RK4 step of a roll at held psi' vs the tangent-plane model.

    :return: per row, the errors of E_1 and E_2 relative to the step length, and psi' drift.
    """
    e1, e2, psi_k, _ = _planning_frame(states, goals)
    p = _p(states)
    rates = rolling_rates(np.stack([velocity.real, velocity.imag], -1), p, SPHERE_RADIUS, 1e9)
    fields = vector_fields(states, SURFACE, SPHERE_RADIUS)
    w_z = goal_frame_hold_spin(states, goals, rates, fields)
    omega = np.column_stack([rates, w_z])
    poses = rk4_step_pose(states_to_poses(states), omega, SURFACE, SPHERE_RADIUS, dt, 8)
    new_e1, new_e2, new_psi_k, _ = _planning_frame(poses_to_states(poses), goals)
    step = np.abs(velocity) * dt
    return (
        np.abs(new_e1 - (e1 - velocity * dt)) / step,
        np.abs(new_e2 - (e2 - np.exp(1j * psi_k) * velocity * dt)) / step,
        np.abs(wrap_angle(new_psi_k - psi_k)),
    )


def test_tangent_plane_model_against_the_kinematics():
    """A roll at held psi' moves E_1 by -A dt and E_2 by -z' A dt (z' = e^{i psi'}), with
    psi' fixed: the model is exact to first order at the goal; its relative error grows
    linearly with the distance on the object (the object error's scale ``sqrt(S1)`` is taken
    at the contact, and the section is not a circle) and like the squared distance on the
    sphere (the great-circle log map); the hold spin keeps psi' to second order in the step
    (RK4 of the kinematics on a non-circular prism)."""
    rng = np.random.default_rng(3)
    states, goals = _near_pairs(rng, 40, 1.0)
    offsets = states - goals
    velocity = 0.02 * np.exp(1j * rng.uniform(-np.pi, np.pi, 40))  # m/s
    relative = {}
    for spread in (0.2, 0.1):  # rad: up to 2 mm on the sphere, 2-3 mm on the object
        near = goals + spread * offsets
        near[:, 4] = states[:, 4]
        e_obj, e_sph, _ = _model_step_errors(near, goals, velocity, 1e-3)
        relative[spread] = np.array([e_obj.max(), e_sph.max()])
    assert np.all(relative[0.1] < 0.02)
    assert relative[0.1][0] < 0.6 * relative[0.2][0]  # linear: sqrt(S1) taken at the contact
    assert relative[0.1][1] < 0.35 * relative[0.2][1]  # quadratic: the sphere's log map
    drift = [_model_step_errors(states, goals, velocity, dt)[2].max() for dt in (0.02, 0.01)]
    assert drift[1] < 1e-3 and drift[1] < 0.3 * drift[0]


def test_planner_closes_the_last_centimetre_faster_than_the_pursuit():
    rng = np.random.default_rng(5)
    states, goals = _near_pairs(rng, 60, 0.15)
    steps_to_done = {}
    for label, plan_distance in (("planner", 1e-2), ("pursuit", 0.0)):
        gains = ControllerGains(plan_distance=plan_distance)
        x = states.copy()
        done = np.full(len(x), np.inf)
        for t in range(40):
            omega = scripted_omega(
                x,
                goals,
                SURFACE,
                sphere_radius=SPHERE_RADIUS,
                task="contacts",
                max_angular_speed=W_MAX,
                control_dt=DT,
                gains=gains,
            )
            x = rk4_step(x, omega, SURFACE, SPHERE_RADIUS, DT, 2)
            r = np.linalg.norm(object_error(x, goals, SURFACE)[0], axis=-1)
            q = np.linalg.norm(sphere_error(x, goals, SPHERE_RADIUS), axis=-1)
            done = np.where((np.maximum(r, q) < 2e-4) & ~np.isfinite(done), t + 1, done)
        steps_to_done[label] = done
    assert np.mean(np.isfinite(steps_to_done["planner"])) >= 0.95
    assert np.median(steps_to_done["planner"]) < 0.5 * np.median(steps_to_done["pursuit"])
