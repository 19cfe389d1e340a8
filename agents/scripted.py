"""A scripted, model-based controller: the non-learning reference for the RL baselines.

It reads the true kinematic state and goal from the env and computes angular velocities
from :mod:`rolling_env.kinematics`, nothing learned: the tangent-plane steering below and the
vector fields of the env's rolling model (``model=``: the corrected Eq. 12 fields for
``"paper"``, the exact model's for ``"exact"``, the v1 default) for the spin that rolling
induces. It steers the chart coordinates ``(u_g, v_g, u_s, v_s, psi)`` to the goal's, so it
does not depend on which distance the task measures (chart metric or geodesic on X).

Geometry used (pure rolling, ``p = S1^(3/2) / D = 1 / (1 + R_s k_nu)``): in metric units
the object contact moves with ``a = (sqrt(S1) u_g_dot, alpha v_g_dot) = R_s (-p w_y, w_x)``
and the sphere contact with ``b = (R_s u_s_dot, R_s cos u_s v_s_dot) = R_psi a``, where
``R_psi = [[cos psi, -sin psi], [-sin psi, -cos psi]]`` is Montana's contact reflection:
both contacts travel the same distance, and the spin psi sets the angle between their
directions (``angle(b) = -(psi + angle(a))``). ``w_z`` moves psi directly (g3).

"object" task
    ``(w_x, w_y) -> (u_g_dot, v_g_dot)`` is diagonal and invertible wherever ``D != 0``, so
    the law is a deadbeat feedback on the chart error ``e = (sqrt(S1) wrap(du), alpha dv)``:
    move along ``e`` at speed ``gain |e| / control_dt``, saturated at ``max_angular_speed``;
    ``w_z = 0``.

"contacts" task (nonholonomic)
    Far from the goals (``max(|e_object|, |e_sphere|) >= plan_distance``) a length-matching
    pursuit. With ``r = |e_object|`` and ``q = |e_sphere|`` (great-circle distance, metres),
    the body with the shorter remaining distance moves at an angle to its goal so that both
    distances shrink in proportion and reach zero together (the shorter one first moves away
    until its distance is ``kappa`` times the longer one, capped on the sphere by
    ``0.8 pi R_s``); the other body heads straight for its goal. The spin tracks the psi that
    maps one direction onto the other (``R_psi`` above); while the spin error exceeds
    ``spin_first`` the controller spins in place. The speed is limited so that the required
    turning rate stays below the angular-speed limit, which makes the pursuit's final
    approach slow (a few per cent of the error per step). So near the goals the two-roll
    planner of :mod:`agents.planner` takes over: spin, roll, spin, roll, the minimum-time
    plan of the tangent-plane model that lands both contacts exactly, re-planned every step
    (from 1 cm to 0.1 mm in about 11-20 steps instead of about 50). Both contacts within
    ``hold_distance``: zero input (hold).

"full" task (psi also constrained)
    The same, then a drilling spin. ``g3 = d/dpsi`` (``w_z``, a rotation of the sphere
    about the common normal, an axis through the contact point and the sphere's centre)
    moves psi and leaves both contact points where they are, in this model and in any exact
    rigid-body model. So the full configuration space fibres over the contacts
    ``(u_g, v_g, u_s, v_s)`` with the psi circle as fibre, and the fibre is directly actuated:
    no holonomy loop (a closed rolling path whose net effect is a spin) is needed. The
    contacts laws use psi as their steering variable, which is exactly how the brackets
    ``[g1, g3]``, ``[g2, g3]`` of Eq. 13 make the four contact coordinates reachable with two
    rolling inputs; the planner adds the final spin to the goal psi to the time it
    minimises, so it prefers plans whose last roll already has about the goal's psi. Once
    both contacts are within ``hold_distance`` the controller stops rolling and drills psi to
    its goal (deadbeat, saturated). The law is a static feedback of the state and goal, so
    it needs no memory, and holding is free: the kinematics is driftless, so a zero input
    keeps a reached configuration exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.envs.tasks import sphere_point
from rolling_env.errors import ConfigError
from rolling_env.kinematics import model_vector_fields, radius_terms, shape_terms, wrap_angle
from rolling_env.kinematics.models import RollingModel
from rolling_env.surfaces import RangedSurfaceLike, SurfaceLike

from .planner import first_part_omega, plan_two_rolls, rolling_rates

FloatArray = NDArray[np.float64]

SUPPORTED_TASKS = ("object", "contacts", "full")


@dataclass(frozen=True)
class ControllerGains:
    """Tuning of :func:`scripted_omega` (dimensionless unless stated).

    :param gain: fraction of the remaining error closed per control step (deadbeat = 1).
    :param spin_gain: fraction of the spin error closed per control step.
    :param spin_first: spin error (rad) above which the controller spins in place first.
    :param kappa: target ratio of the shorter to the longer remaining distance (contacts).
    :param turn_margin: fraction of the angular-speed limit the pursuit may use for turning.
    :param hold_distance: contact error (metres, on the object and on the sphere) below which
        the controller stops rolling (and in the "full" task drills psi to its goal); far
        below any goal tolerance a fingertip would use.
    :param plan_distance: larger contact error (metres) below which the two-roll planner
        replaces the pursuit.
    :param plan_angles: spin-angle grid of the planner (:func:`agents.planner.plan_two_rolls`).
    """

    gain: float = 0.8
    spin_gain: float = 0.8
    spin_first: float = 0.6
    kappa: float = 0.25
    turn_margin: float = 0.5
    hold_distance: float = 1e-4
    plan_distance: float = 1e-2
    plan_angles: int = 24


def _unit(x: FloatArray, fallback: FloatArray) -> tuple[FloatArray, FloatArray]:
    norm = np.linalg.norm(x, axis=-1)
    safe = norm > 1e-12
    unit = np.where(safe[:, None], x / np.where(safe, norm, 1.0)[:, None], fallback)
    return unit, norm


def _rotate(x: FloatArray, angle: FloatArray) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * x[:, 0] - s * x[:, 1], s * x[:, 0] + c * x[:, 1]], axis=-1)


def sphere_chart_frame(u_s: FloatArray, v_s: FloatArray) -> tuple[FloatArray, ...]:
    """Unit contact point ``n`` and the chart's unit tangents ``e_u, e_v`` (each (B, 3)).

    ``e_u = d n / d u_s`` points to the chart's pole ``(0, 0, 1)``, ``e_v = n x e_u``.
    """
    n = sphere_point(u_s, v_s)
    e_u = np.stack([-np.sin(u_s) * np.cos(v_s), np.sin(u_s) * np.sin(v_s), np.cos(u_s)], -1)
    e_v = np.stack([-np.sin(v_s), -np.cos(v_s), np.zeros_like(v_s)], axis=-1)
    return n, e_u, e_v


def sphere_error(states: FloatArray, goals: FloatArray, sphere_radius: float) -> FloatArray:
    """Vector from the sphere contact to the goal contact, (B, 2) metres.

    Components along the chart's unit tangents ``(e_u, e_v)`` at the contact; its norm is the
    great-circle distance ``R_s * angle``.
    """
    n1, e_u, e_v = sphere_chart_frame(states[:, 2], states[:, 3])
    n2 = sphere_point(goals[:, 2], goals[:, 3])
    cos_angle = np.sum(n1 * n2, axis=-1)
    tangent = n2 - cos_angle[:, None] * n1
    sin_angle = np.linalg.norm(tangent, axis=-1)
    angle = np.arctan2(sin_angle, cos_angle)
    direction = tangent / np.maximum(sin_angle, 1e-12)[:, None]
    components = np.stack([np.sum(direction * e_u, -1), np.sum(direction * e_v, -1)], axis=-1)
    return sphere_radius * angle[:, None] * components


def goal_sphere_frame(states: FloatArray, goals: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The goal-centred frame of the sphere at the contact: its angle and latitude.

    The chart of Eq. 6 has its poles at ``(0, 0, +-1)``, where ``(e_u, e_v)`` and psi turn
    arbitrarily fast. The same chart with its pole axis ``k = e_u(goal)`` instead (the
    goal's own north direction) puts the goal on its equator, so near the goal it is well
    conditioned. At the contact its tangent ``e_u' = (k - (k.n) n) / |...|`` makes the angle
    ``beta`` with ``e_u`` (``e_u' = cos beta e_u + sin beta e_v``); chart components turn by
    ``-beta`` (``c' = c e^{-i beta}``) and the spin becomes ``psi' = psi + beta``
    (``x_s' = cos psi' x_g - sin psi' y_g``), with ``beta = 0`` at the goal.

    :return: ``beta`` (B,) rad and the latitude's sine ``sin u' = k . n`` (B,).
    """
    n, e_u, e_v = sphere_chart_frame(states[:, 2], states[:, 3])
    _, k, _ = sphere_chart_frame(goals[:, 2], goals[:, 3])
    sin_lat = np.sum(k * n, axis=-1)
    toward = k - sin_lat[:, None] * n
    beta = np.arctan2(np.sum(toward * e_v, -1), np.sum(toward * e_u, -1))
    return beta, np.clip(sin_lat, -1.0, 1.0)


def goal_frame_hold_spin(
    states: FloatArray, goals: FloatArray, rates: FloatArray, fields: FloatArray
) -> FloatArray:
    """``w_z`` (B,) that keeps the goal-frame spin ``psi' = psi + beta`` constant while rolling.

    From the kinematics' own vector fields (so it follows the model they implement): rolling
    at ``rates = (w_x, w_y)`` (B, 2) moves the state at ``x_dot = g1 w_x + g2 w_y``, so
    ``psi'_dot = x_dot[psi] + d beta / dt + w_z``; ``d beta / dt`` is a central difference of
    :func:`goal_sphere_frame` along ``x_dot`` (a step of about 1e-5 rad on the sphere).

    :param fields: (B, 5, 3) :func:`rolling_env.kinematics.vector_fields` at ``states``.
    """
    x_dot = fields[:, :, 0] * rates[:, :1] + fields[:, :, 1] * rates[:, 1:2]
    h = 1e-5 / np.maximum(np.linalg.norm(x_dot[:, 2:4], axis=-1), 1e-9)
    beta_up = goal_sphere_frame(states + h[:, None] * x_dot, goals)[0]
    beta_down = goal_sphere_frame(states - h[:, None] * x_dot, goals)[0]
    beta_dot = wrap_angle(beta_up - beta_down) / (2.0 * h)
    return -(x_dot[:, 4] + beta_dot)


def object_error(
    states: FloatArray, goals: FloatArray, surface: SurfaceLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Chart error on the object in metres, ``(sqrt(S1) wrap(du), alpha dv)``, (B, 2).

    :return: the error, and ``sqrt(S1)`` and ``S1`` at the contact (for the inverse map).
    """
    r, r_u, _ = radius_terms(surface, states[:, 0], states[:, 1])
    s1 = r * r + r_u * r_u
    du = wrap_angle(goals[:, 0] - states[:, 0])
    dv = goals[:, 1] - states[:, 1]
    return np.stack([np.sqrt(s1) * du, float(surface.alpha) * dv], axis=-1), np.sqrt(s1), s1


def scripted_omega(
    states: FloatArray,
    goals: FloatArray,
    surface: RangedSurfaceLike,
    *,
    sphere_radius: float,
    task: str,
    max_angular_speed: float,
    control_dt: float,
    gains: ControllerGains | None = None,
    model: str | RollingModel = "paper",
) -> FloatArray:
    """Angular velocities ``(w_x, w_y, w_z)`` (rad/s) of the scripted controller, (B, 3).

    :param states: (B, 5) ``[u_g, v_g, u_s, v_s, psi]``.
    :param goals: (B, 5) goal configurations in the same layout (unused parts ignored).
    :param surface: the object's surface (``radius(u, v, du)``, ``alpha``).
    :param sphere_radius: ``R_s`` (metres).
    :param task: "object", "contacts" or "full".
    :param max_angular_speed: limit of each component (rad/s), as in the env.
    :param control_dt: control period (s).
    :param gains: tuning, default :class:`ControllerGains`.
    :param model: the rolling model the env integrates (``"paper"`` or ``"exact"``): its
        vector fields give the spin that rolling induces (cancelled while steering) and the
        spin the planner holds; the steering geometry is the tangent-plane model above for
        both, and feedback closes the rest.
    :raises ConfigError: for an unsupported task.
    """
    if task not in SUPPORTED_TASKS:
        raise ConfigError(
            f"the scripted controller supports task in {SUPPORTED_TASKS}, got {task!r}"
        )
    g = gains or ControllerGains()
    states = np.asarray(states, dtype=np.float64).reshape(-1, 5)
    goals = np.asarray(goals, dtype=np.float64).reshape(-1, 5)
    batch = states.shape[0]
    rs = float(sphere_radius)
    w_max = float(max_angular_speed)
    e_obj, _, s1 = object_error(states, goals, surface)
    radius, radius_u, radius_uu = radius_terms(surface, states[:, 0], states[:, 1])
    _, _, d = shape_terms(radius, radius_u, radius_uu, rs)
    p = s1 * np.sqrt(s1) / d  # = 1 / (1 + R_s k_nu)
    x_axis = np.tile([1.0, 0.0], (batch, 1))
    dir_obj, r = _unit(e_obj, x_axis)
    omega = np.zeros((batch, 3))

    if task == "object":
        speed = g.gain * r / control_dt
        a = speed[:, None] * dir_obj
    else:
        e_sph = sphere_error(states, goals, rs)
        dir_sph, q = _unit(e_sph, x_axis)
        q_cap = 0.8 * np.pi * rs
        longer = np.maximum(r, q)
        object_longer = r >= q
        shorter = np.where(object_longer, q, r)
        shorter_dir = np.where(object_longer[:, None], dir_sph, dir_obj)
        target = np.minimum(g.kappa * longer, np.where(object_longer, q_cap, np.inf))
        # rate at which the shorter distance shrinks per unit path length (cos of its angle)
        rate = np.clip((2.0 * shorter - target) / np.maximum(longer, 1e-12), -1.0, 1.0)
        turn = np.arccos(rate)
        oblique = _rotate(shorter_dir, turn)
        d_obj = np.where(object_longer[:, None], dir_obj, oblique)
        d_sph = np.where(object_longer[:, None], oblique, dir_sph)
        # turning rate of the oblique direction ~ speed * sin(turn) / shorter distance
        turn_limit = (
            g.turn_margin * w_max * np.maximum(shorter, 1e-4) / np.maximum(np.sin(turn), 0.05)
        )
        speed = np.minimum(g.gain * longer / control_dt, turn_limit)
        a = speed[:, None] * d_obj
        psi_target = -np.arctan2(d_sph[:, 1], d_sph[:, 0]) - np.arctan2(d_obj[:, 1], d_obj[:, 0])
        spin_error = wrap_angle(psi_target - states[:, 4])
        spin_only = np.abs(spin_error) > g.spin_first
        a = np.where(spin_only[:, None], 0.0, a)
        omega[:, 2] = g.spin_gain * spin_error / control_dt

    omega[:, :2] = rolling_rates(a, p, rs, w_max)
    if task == "object":
        return omega
    fields = model_vector_fields(states, surface, rs, model)
    drift = fields[:, 4, 0] * omega[:, 0] + fields[:, 4, 1] * omega[:, 1]
    omega[:, 2] -= drift  # cancel the spin that rolling itself induces
    omega[:, 2] = np.clip(omega[:, 2], -w_max, w_max)
    near = np.flatnonzero(np.maximum(r, q) < g.plan_distance)
    if near.size:  # near both goals: the two-roll planner (agents.planner)
        v_min, v_max = surface.v_range
        margin = 0.03 * (v_max - v_min)
        v_g = states[near, 1]
        beta, _ = goal_sphere_frame(states[near], goals[near])
        psi_planned = states[near, 4] + beta
        goal_psi = goals[near, 4] if task == "full" else None
        plan = plan_two_rolls(
            e_obj[near],
            _rotate(e_sph[near], -beta),
            psi_planned,
            p[near],
            sphere_radius=rs,
            max_angular_speed=w_max,
            goal_psi=goal_psi,
            v_room=(v_g - v_min - margin, v_max - margin - v_g),
            alpha=float(surface.alpha),
            n_angles=g.plan_angles,
            one_roll_residual=0.5 * g.hold_distance,
        )
        planned = first_part_omega(
            plan,
            psi_planned,
            p[near],
            sphere_radius=rs,
            max_angular_speed=w_max,
            control_dt=control_dt,
            goal_psi=goal_psi,
            hold_spin=lambda rows, rates: goal_frame_hold_spin(
                states[near[rows]], goals[near[rows]], rates, fields[near[rows]]
            ),
        )
        feasible = np.isfinite(plan.time)  # else the pursuit's input stands
        omega[near[feasible]] = planned[feasible]
    reached = (r < g.hold_distance) & (q < g.hold_distance)
    omega[reached, :2] = 0.0  # hold: the kinematics is driftless
    # full task: drill about the normal (moves psi only) to the goal spin
    spin_to_goal = wrap_angle(goals[reached, 4] - states[reached, 4]) * (task == "full")
    omega[reached, 2] = np.clip(g.spin_gain * spin_to_goal / control_dt, -w_max, w_max)
    return omega


class ScriptedController:
    """SB3-style policy wrapper around :func:`scripted_omega` for one evaluation VecEnv.

    :param read_state: returns ``(states, goals)``, both (n_envs, 5), of the current step.
    :param surface: the object's surface.
    :param sphere_radius: ``R_s`` (metres).
    :param task: "object", "contacts" or "full".
    :param max_angular_speed: the env's action scale (rad/s).
    :param control_dt: the env's control period (s).
    :param action_dim: 3, or 5 with slip (slip actions are left at zero: pure rolling).
    :param gains: controller tuning.
    :param model: the env's rolling model (``config.model``; see :func:`scripted_omega`).
    """

    def __init__(
        self,
        read_state: Callable[[], tuple[FloatArray, FloatArray]],
        surface: RangedSurfaceLike,
        *,
        sphere_radius: float,
        task: str,
        max_angular_speed: float,
        control_dt: float,
        action_dim: int = 3,
        gains: ControllerGains | None = None,
        model: str | RollingModel = "paper",
    ) -> None:
        if task not in SUPPORTED_TASKS:
            raise ConfigError(
                f"the scripted controller supports task in {SUPPORTED_TASKS}, got {task!r}"
            )
        self.read_state = read_state
        self.surface = surface
        self.sphere_radius = sphere_radius
        self.task = task
        self.max_angular_speed = max_angular_speed
        self.control_dt = control_dt
        self.action_dim = action_dim
        self.gains = gains or ControllerGains()
        self.model = model

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Actions in [-1, 1] for the env's current states (the observation is not used)."""
        states, goals = self.read_state()
        omega = scripted_omega(
            states,
            goals,
            self.surface,
            sphere_radius=self.sphere_radius,
            task=self.task,
            max_angular_speed=self.max_angular_speed,
            control_dt=self.control_dt,
            gains=self.gains,
            model=self.model,
        )
        actions = np.zeros((omega.shape[0], self.action_dim), dtype=np.float32)
        actions[:, :3] = np.clip(omega / self.max_angular_speed, -1.0, 1.0)
        return actions, None

    @classmethod
    def for_vec_env(cls, venv: Any, gains: ControllerGains | None = None) -> ScriptedController:
        """Attach to a VecEnv of RollingContact envs (native batched or DummyVecEnv).

        :raises ConfigError: if the env exposes no kinematic state (not a RollingContact env),
            or is a residual env (:class:`agents.residual.ResidualVecEnv` already adds this
            controller's actions: a second one would add them twice).
        """
        base = venv
        while hasattr(base, "venv"):
            if getattr(type(base), "is_residual", False):
                raise ConfigError(
                    "the scripted controller cannot drive a residual env (env.residual): it "
                    "already executes the scripted action plus the given correction; "
                    "evaluate the reference on the configuration without env.residual"
                )
            base = base.venv
        engine = getattr(base, "engine", None)
        config = getattr(engine, "config", None) or _first_attr(base, "config")
        if config is None or not hasattr(config, "surface"):
            raise ConfigError(
                "the scripted controller needs a RollingContact env (it reads the kinematic "
                f"state); got {type(base).__name__}"
            )
        read_state = _state_reader(base)
        return cls(
            read_state,
            config.surface,
            sphere_radius=config.sphere_radius,
            task=config.task.name,
            max_angular_speed=config.max_angular_speed,
            control_dt=config.control_dt,
            action_dim=config.action_dim,
            gains=gains,
            model=getattr(config, "model", "paper"),
        )


def _first_attr(base: Any, name: str) -> Any:
    if hasattr(base, name) and not callable(getattr(type(base), name, None)):
        return getattr(base, name)
    try:
        return base.get_attr(name, indices=[0])[0]
    except (AttributeError, KeyError, IndexError, TypeError):
        return None


def _state_reader(base: Any) -> Callable[[], tuple[FloatArray, FloatArray]]:
    """States and goals of every sub-env: from the native batched engine, else get_attr."""
    engine = getattr(base, "engine", None)
    if engine is not None and callable(getattr(engine, "states", None)):

        def read_batched() -> tuple[FloatArray, FloatArray]:
            return (
                np.asarray(engine.states(), dtype=np.float64),
                np.asarray(engine.goal_states, dtype=np.float64),
            )

        return read_batched

    def read_each() -> tuple[FloatArray, FloatArray]:
        return (
            np.asarray(base.get_attr("state"), dtype=np.float64),
            np.asarray(base.get_attr("goal_state"), dtype=np.float64),
        )

    return read_each
