"""Native batched rolling-contact environments: B copies stepped by one compiled call.

:class:`BatchedRollingContact` holds the state of ``num_envs`` independent episodes in
arrays (poses and the contact terms the kinematics carries between steps, goals, the kernel
rows) and steps them all with one call of the kinematics' tracked pose RK4 and one call of
the compiled observation/distance kernel, followed by numpy reward and episode bookkeeping.
It is exposed twice:

- :class:`RollingContactVectorEnv`: a :class:`gymnasium.vector.VectorEnv` (next-step
  autoreset, info as a dict of arrays);
- :class:`~rolling_env.envs.sb3_vec_env.RollingContactSB3VecEnv`: a Stable-Baselines3
  ``VecEnv`` (same-step autoreset, list of info dicts).

Each row follows exactly the single env's dynamics, termination and reward (the same
kernel on the same inputs; tested against :class:`~rolling_env.envs.RollingContactEnv`),
including truncation after ``max_episode_steps`` steps, which the single env gets from
Gymnasium's ``TimeLimit`` wrapper.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from rolling_env.envs import _kernels, core
from rolling_env.envs.base import check_render_mode, coerce_actions
from rolling_env.envs.dynamics import (
    N_TERMS,
    PoseStepper,
    chart_from_quaternions,
    sphere_points_from_quaternions,
)
from rolling_env.envs.registration import MAX_EPISODE_STEPS
from rolling_env.envs.rolling_contact_goal import goal_reward
from rolling_env.errors import EnvConfigurationError
from rolling_env.kinematics.orientation import states_to_poses

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
TWO_PI = 2.0 * math.pi
SAMPLE_CHUNK = 1024
"""Episodes (start + goal) sampled ahead at a time by the batched envs."""
INFO_KEYS = (
    "is_success",
    "distance",
    "distance_object",
    "distance_sphere",
    "spin_error",
    "singular",
    "left_surface",
    "action_cost",
)


def _check_count(name: str, value: Any, low: int = 1) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise EnvConfigurationError(f"{name} must be an integer >= {low}, got {value!r}")
    if value < low:
        raise EnvConfigurationError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


class BatchedRollingContact:
    """State and step of ``num_envs`` rolling-contact episodes (no autoreset policy).

    :param num_envs: batch size B (>= 1).
    :param goal_conditioned: Dict observations (as RollingContactGoalEnv) instead of Box.
    :param seed: seed of the start/goal sampler.
    :param max_episode_steps: truncation length (>= 1).
    :param terminate_on_success: Box variant only, as in RollingContactEnv.
    :param env_kwargs: the single env's keyword arguments (``object``, ``task``, ...).
    """

    def __init__(
        self,
        num_envs: int,
        *,
        goal_conditioned: bool = False,
        seed: int | None = None,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        terminate_on_success: bool = False,
        **env_kwargs: Any,
    ) -> None:
        self.num_envs = _check_count("num_envs", num_envs)
        self.max_episode_steps = _check_count("max_episode_steps", max_episode_steps)
        if not isinstance(goal_conditioned, (bool, np.bool_)):
            raise EnvConfigurationError(
                f"goal_conditioned must be True or False, got {goal_conditioned!r}"
            )
        if not isinstance(terminate_on_success, (bool, np.bool_)):
            raise EnvConfigurationError(
                f"terminate_on_success must be True or False, got {terminate_on_success!r}"
            )
        if goal_conditioned and terminate_on_success:
            raise EnvConfigurationError(
                "terminate_on_success applies to the Box variant only (goal-conditioned "
                "episodes never end on success, the HER convention)"
            )
        self.goal_conditioned = bool(goal_conditioned)
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode = check_render_mode(env_kwargs.pop("render_mode", None))
        self.config = cfg = core.make_config(**env_kwargs)
        self.stepper = PoseStepper(cfg.surface, cfg.sphere_radius, cfg.control_dt, cfg.substeps)
        self.rng = np.random.default_rng(seed)

        n, g = self.num_envs, cfg.task.goal_dim
        self.action_dim = cfg.action_dim
        self.single_action_space = spaces.Box(-1.0, 1.0, (cfg.action_dim,), np.float32)
        if self.goal_conditioned:
            goal_box = spaces.Box(-1.0, 1.0, (g,), np.float32)
            self.single_observation_space: spaces.Space = spaces.Dict(
                {
                    "observation": spaces.Box(-1.0, 1.0, (core.N_FEATURES,), np.float32),
                    "achieved_goal": goal_box,
                    "desired_goal": goal_box,
                }
            )
        else:
            self.single_observation_space = spaces.Box(
                -1.0, 1.0, (core.N_FEATURES + g + 2,), np.float32
            )
        self.poses = np.zeros((n, 6))
        self.poses[:, 2] = 1.0
        # R, R_u, R_uu, sin u_g, cos u_g at each pose, carried by the stepper
        self.terms = np.zeros((n, N_TERMS))
        self.goal_states = np.zeros((n, 5))
        self.goal_encoding = np.zeros((n, g))
        self.goal_sphere_points = np.zeros((n, 3))
        self.goal_spin = np.zeros((n, 2))
        self.elapsed = np.zeros(n, dtype=np.int64)
        self._pool: tuple[tuple[FloatArray, ...], int] | None = None  # sampled episodes, used
        # One row per env in the layout of the compiled observation kernel: the Box
        # observation, then the extras (chart angles, success, distances, ...).
        self.block = np.zeros((n, _kernels.row_width(g)))
        self._obs_dim = core.N_FEATURES + g + 2
        self._angle_args = np.zeros((6, n))  # see _kernels.observe
        self._chart_rows = np.zeros((3, n))  # u_s, v_s, psi
        self._flags = np.zeros((3, n))  # singular, left_surface, action_cost
        self._make_views()
        self._v_span = cfg.v_range[1] - cfg.v_range[0]
        self._uses = [0, 1, 2] + [3, 4, 5] * cfg.task.uses_sphere + [6, 7] * cfg.task.uses_spin
        self._tables = _kernels.surface_tables(cfg.surface)
        self._consts = _kernels.make_consts(cfg, goal_reward=self.goal_conditioned)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make_views()  # pickle copies views: point them at the block again

    def _make_views(self) -> None:
        e = self._obs_dim
        self.features = self.block[:, : core.N_FEATURES]
        self.chart = self._chart_rows.T  # (B, 3) u_s, v_s, psi
        self.info = {
            "is_success": self.block[:, e + _kernels.X_SUCCESS],
            "distance": self.block[:, e + _kernels.X_DISTANCE],
            "distance_object": self.block[:, e + _kernels.X_D_OBJ],
            "distance_sphere": self.block[:, e + _kernels.X_D_SPH],
            "spin_error": self.block[:, e + _kernels.X_SPIN],
            "singular": self._flags[0],
            "left_surface": self._flags[1],
            "action_cost": self._flags[2],
        }
        self._kernel_singular = self.block[:, e + _kernels.X_SINGULAR]

    # ------------------------------------------------------------------ reset
    def seed(self, seed: int | None) -> None:
        """Reseed the start/goal sampler."""
        self.rng = np.random.default_rng(seed)
        self._pool = None

    def reset_rows(self, rows: NDArray[np.intp], options: dict[str, Any] | None = None) -> None:
        """Start new episodes in ``rows`` (sampled, or from ``options`` as the single env)."""
        if rows.size == 0:
            return
        options = {} if options is None else options
        unknown = sorted(set(options) - {"initial_state", "goal"})
        if unknown:
            raise EnvConfigurationError(
                f"unknown reset option(s) {unknown}; allowed: ['initial_state', 'goal']"
            )
        starts = self._option_states(options.get("initial_state"), "initial_state", rows.size)
        goals = self._option_states(options.get("goal"), "goal", rows.size)
        if starts is None and goals is None:
            episodes = self._draw(rows.size)
        else:
            if starts is None:
                starts = core.sample_configurations(self.config, self.rng, rows.size)
            if goals is None:
                goals = core.sample_goals(self.config, self.rng, starts)
            episodes = self._episodes(starts, goals)
        (
            self.poses[rows],
            self.terms[rows],
            self.goal_states[rows],
            self.goal_encoding[rows],
            self.goal_sphere_points[rows],
            self.goal_spin[rows],
        ) = episodes
        self.elapsed[rows] = 0
        self._refresh(rows, np.zeros(rows.size, bool), np.zeros(rows.size, bool), 0.0)

    def _episodes(self, starts: FloatArray, goals: FloatArray) -> tuple[FloatArray, ...]:
        """Start poses, their contact terms and the goal arrays of (n, 5) starts and goals."""
        poses = states_to_poses(starts)
        poses[:, 0] = (poses[:, 0] + math.pi) % TWO_PI - math.pi
        terms = np.empty((starts.shape[0], N_TERMS))
        self.stepper.contact_terms(poses, terms)
        spin = np.column_stack([np.cos(goals[:, 4]), np.sin(goals[:, 4])])
        return (
            poses,
            terms,
            goals,
            self.config.goals.encode(goals),
            core.sphere_points_of(goals),
            spin,
        )

    def _draw(self, count: int) -> tuple[FloatArray, ...]:
        """The next ``count`` sampled episodes (as :meth:`_episodes`).

        Starts and goals are sampled ahead in bulk, at least :data:`SAMPLE_CHUNK` at a time:
        an autoreset of a few rows then costs a few array copies instead of a sampling pass.
        """
        pool, used = (None, 0) if self._pool is None else self._pool
        if pool is None or used + count > pool[0].shape[0]:
            left = None if pool is None else tuple(a[used:] for a in pool)
            size = max(count, SAMPLE_CHUNK, self.num_envs)
            starts = core.sample_configurations(self.config, self.rng, size)
            fresh = self._episodes(starts, core.sample_goals(self.config, self.rng, starts))
            pool = fresh if left is None else tuple(map(np.concatenate, zip(left, fresh)))
            used = 0
        self._pool = (pool, used + count)
        return tuple(a[used : used + count] for a in pool)

    def _option_states(self, value: Any, name: str, count: int) -> FloatArray | None:
        if value is None:
            return None
        array = np.asarray(value, dtype=np.float64)
        if array.shape == (5,):
            array = np.broadcast_to(array, (count, 5))
        if array.shape != (count, 5):
            raise EnvConfigurationError(
                f"options[{name!r}] must have shape (5,) or ({count}, 5), got shape {array.shape}"
            )
        return np.stack([core.validate_configuration(row, name, self.config) for row in array])

    # ------------------------------------------------------------------ step
    def check_actions(self, actions: Any) -> FloatArray:
        """(B, action_dim) float64 in [-1, 1], or :class:`EnvConfigurationError`."""
        return coerce_actions(actions, (self.num_envs, self.action_dim), name="actions")

    def step(self, actions: FloatArray) -> tuple[FloatArray, BoolArray, BoolArray]:
        """Step every row with checked ``actions``; returns (reward, terminated, truncated)."""
        cfg = self.config
        omega = actions[:, :3] * cfg.max_angular_speed
        slip = actions[:, 3:5] * cfg.max_slip_speed if cfg.slip else None
        singular = self.stepper.step_batch(self.poses, omega, slip, self.terms, self.poses)
        v = self.poses[:, 1]
        left = (v < cfg.v_range[0]) | (v > cfg.v_range[1])
        cost = 0.0
        if cfg.action_cost:
            cost = cfg.action_cost * np.mean(actions * actions, axis=1)
        self._refresh(slice(None), singular, left, cost)
        info = self.info
        failed = (info["singular"] > 0) | left
        if self.goal_conditioned:
            reward = self._goal_reward()
            terminated = failed
        else:
            if cfg.reward_type == "dense":
                reward = -info["distance"] / cfg.distance_scale - info["action_cost"]
            else:
                reward = np.where(info["is_success"] > 0, 0.0, -1.0)
            reward = reward - cfg.off_surface_penalty * failed
            terminated = failed | ((info["is_success"] > 0) & self.terminate_on_success)
        self.elapsed += 1
        truncated = (self.elapsed >= self.max_episode_steps) & ~terminated
        return reward, terminated, truncated

    def _goal_reward(self) -> FloatArray:
        """Step rewards of the goal variant: compute_reward of the float32 observation.

        The compiled kernel has evaluated the goal distance of the float32 encodings (the
        code of goal_distances); this is goal_reward's arithmetic on it, so the result is
        compute_reward(obs["achieved_goal"], obs["desired_goal"], info) bit for bit.
        """
        cfg = self.config
        info = self.info
        if self._tables is None:  # surfaces without coefficient tables: numpy path
            obs = self.observations()
            return goal_reward(cfg, obs["achieved_goal"], obs["desired_goal"], info)
        e = self._obs_dim
        if cfg.reward_type == "dense":
            distance = self.block[:, e + _kernels.X_GOAL_DISTANCE]
            reward = -distance / cfg.distance_scale - info["action_cost"]
        else:
            reward = np.where(self.block[:, e + _kernels.X_GOAL_SUCCESS] > 0.0, 0.0, -1.0)
        failed = np.maximum(info["left_surface"], info["singular"])
        return reward - cfg.off_surface_penalty * failed

    def _refresh(self, rows: Any, singular: Any, left: Any, cost: Any) -> None:
        """Features, distances and info of ``rows`` (indices or a slice) from their poses."""
        if self._tables is not None:
            self._refresh_compiled(rows, singular, left, cost)
            return
        cfg = self.config
        poses = self.poses[rows]
        u, v = poses[:, 0], poses[:, 1]
        v_c = np.clip(v, *cfg.v_range)
        r, r_u, r_uu = cfg.surface.radius_derivatives(u, v_c)
        u_s, v_s, psi = chart_from_quaternions(poses[:, 2:])
        n_s = sphere_points_from_quaternions(poses[:, 2:])
        states = np.column_stack([u, v, u_s, v_s, psi])
        features = core.state_features(cfg, states, n_s, r, r_u, r_uu)
        margin = 1.0 + cfg.sphere_radius * _curvature(r, r_u, r_uu)
        singular = np.asarray(singular) | (margin < core.SINGULARITY_STOP)
        goals = self.goal_states[rows]
        d_obj = cfg.metric.distance(u, v, goals[:, 0], goals[:, 1])
        total = d_obj.copy()
        d_sph = np.zeros_like(d_obj)
        spin = np.zeros_like(d_obj)
        if cfg.task.uses_sphere:
            gn = self.goal_sphere_points[rows]
            cross = np.sqrt(
                (n_s[:, 1] * gn[:, 2] - n_s[:, 2] * gn[:, 1]) ** 2
                + (n_s[:, 2] * gn[:, 0] - n_s[:, 0] * gn[:, 2]) ** 2
                + (n_s[:, 0] * gn[:, 1] - n_s[:, 1] * gn[:, 0]) ** 2
            )
            dot = n_s[:, 0] * gn[:, 0] + n_s[:, 1] * gn[:, 1] + n_s[:, 2] * gn[:, 2]
            d_sph = cfg.sphere_radius * np.arctan2(cross, dot)
            total += d_sph
        if cfg.task.uses_spin:
            delta = psi - goals[:, 4]
            spin = np.abs(np.arctan2(np.sin(delta), np.cos(delta)))
            total += cfg.sphere_radius * spin
        du = (goals[:, 0] - u + math.pi) % TWO_PI - math.pi
        dv = (goals[:, 1] - v) / self._v_span
        g = cfg.task.goal_dim
        self.features[rows] = features
        self.block[rows, core.N_FEATURES : core.N_FEATURES + g] = self.goal_encoding[rows]
        self.block[rows, core.N_FEATURES + g] = np.clip(du / math.pi, -1.0, 1.0)
        self.block[rows, core.N_FEATURES + g + 1] = np.clip(dv, -1.0, 1.0)
        self.chart[rows] = states[:, 2:]
        info = self.info
        info["is_success"][rows] = cfg.goals.success(d_obj, d_sph, spin)
        info["distance"][rows] = total
        info["distance_object"][rows] = d_obj
        info["distance_sphere"][rows] = d_sph
        info["spin_error"][rows] = spin
        info["singular"][rows] = singular
        info["left_surface"][rows] = left
        info["action_cost"][rows] = cost

    def _refresh_compiled(self, rows: Any, singular: Any, left: Any, cost: Any) -> None:
        every = isinstance(rows, slice)  # all rows: the kernel writes the block in place
        out = self.block if every else np.empty((rows.size, self.block.shape[1]))
        angle_args = self._angle_args if every else np.empty((6, rows.size))
        _kernels.observe(
            self.poses[rows],
            self.terms[rows],
            self.goal_states[rows],
            self.goal_sphere_points[rows],
            self.goal_spin[rows],
            self.goal_encoding[rows],
            *self._tables,
            self.config.metric.arc_length,
            self.config.metric.perimeter,
            self._consts,
            out,
            angle_args,
        )
        if every:
            np.arctan2(angle_args[0::2], angle_args[1::2], out=self._chart_rows)
        else:
            self.block[rows] = out
            self._chart_rows[:, rows] = np.arctan2(angle_args[0::2], angle_args[1::2])
        info = self.info
        info["singular"][rows] = np.maximum(self._kernel_singular[rows], singular)
        info["left_surface"][rows] = left
        info["action_cost"][rows] = cost

    # ------------------------------------------------------------------ outputs
    def observations(self, rows: Any = slice(None)) -> Any:
        """Observations of ``rows`` (float32): an array, or a dict for goal-conditioned."""
        block = self.block[rows]
        if self.goal_conditioned:
            g = self.config.task.goal_dim
            return {
                "observation": block[:, : core.N_FEATURES].astype(np.float32),
                "achieved_goal": block[:, self._uses].astype(np.float32),
                "desired_goal": block[:, core.N_FEATURES : core.N_FEATURES + g].astype(np.float32),
            }
        return block[:, : self._obs_dim].astype(np.float32)

    def states(self) -> FloatArray:
        """Chart states (B, 5) ``[u_g, v_g, u_s, v_s, psi]`` (a new array)."""
        states = np.empty((self.num_envs, 5))
        states[:, :2] = self.poses[:, :2]
        states[:, 2:] = self.chart
        return states

    def info_dicts(self, rows: Any = None) -> list[dict[str, Any]]:
        """Per-row info dicts (the single env's keys, with ``state``)."""
        select = slice(None) if rows is None else rows
        columns = [self.info[key][select].tolist() for key in INFO_KEYS]
        states = list(self.states()[select])
        return [
            {
                "is_success": success > 0.0,
                "distance": distance,
                "distance_object": d_obj,
                "distance_sphere": d_sph,
                "spin_error": spin,
                "singular": singular > 0.0,
                "left_surface": left > 0.0,
                "action_cost": cost,
                "state": state,
            }
            for success, distance, d_obj, d_sph, spin, singular, left, cost, state in zip(
                *columns, states
            )
        ]

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> FloatArray:
        """The goal env's vectorised ``compute_reward`` (for HER)."""
        return goal_reward(self.config, achieved_goal, desired_goal, info)


def _curvature(r: FloatArray, r_u: FloatArray, r_uu: FloatArray) -> FloatArray:
    r = np.maximum(r, 0.0)
    s1 = np.maximum(r * r + r_u * r_u, 1e-300)
    return (r * r - r * r_uu + 2.0 * r_u * r_u) / (s1 * np.sqrt(s1))


class RollingContactVectorEnv(VectorEnv):
    """``num_envs`` rolling-contact envs stepped together, as a Gymnasium ``VectorEnv``.

    Same dynamics, observations, rewards and episode ends as
    :class:`~rolling_env.envs.RollingContactEnv` (or, with ``goal_conditioned=True``,
    :class:`~rolling_env.envs.RollingContactGoalEnv`) under ``TimeLimit(max_episode_steps)``.
    Autoreset is Gymnasium's default *next-step* mode: the step after an episode ends
    resets that sub-env and returns its first observation with reward 0.

    :param num_envs: number of sub-envs B.
    :param goal_conditioned: Dict observations for HER.
    :param seed: seed of the start/goal sampler (``reset(seed=...)`` reseeds it).
    :param max_episode_steps: truncation length (default 200, as the registered ids).
    :param env_kwargs: the single env's keyword arguments (``object``, ``task``,
        ``reward_type``, ``slip``, ..., ``terminate_on_success``, ``render_mode``).

    ``info`` is a dict of (B,) arrays with the single env's keys (and all-true ``_key``
    masks), plus ``state`` (B, 5).
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 - Gymnasium's class attribute
        "render_modes": ["rgb_array"],
        "render_fps": 20,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int,
        *,
        goal_conditioned: bool = False,
        seed: int | None = None,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        **env_kwargs: Any,
    ) -> None:
        self.engine = BatchedRollingContact(
            num_envs,
            goal_conditioned=goal_conditioned,
            seed=seed,
            max_episode_steps=max_episode_steps,
            **env_kwargs,
        )
        engine = self.engine
        self.num_envs = engine.num_envs
        self.render_mode = engine.render_mode
        self.single_observation_space = engine.single_observation_space
        self.single_action_space = engine.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = dict(self.metadata, render_fps=round(1.0 / engine.config.control_dt))
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._all_true = np.ones(self.num_envs, dtype=bool)
        self._needs_reset = True

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every sub-env; ``options`` as the single env (5-vectors or (B, 5))."""
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        if seed is not None:
            self.engine.seed(seed)
            self.observation_space.seed(seed)
            self.action_space.seed(seed)
        self.engine.reset_rows(np.arange(self.num_envs), options)
        self._autoreset[:] = False
        self._needs_reset = False
        return self.engine.observations(), self._info()

    def step(self, actions: Any) -> tuple[Any, FloatArray, BoolArray, BoolArray, dict[str, Any]]:
        """Step every sub-env; sub-envs whose episode ended last step are reset instead."""
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step() on RollingContactVectorEnv")
        engine = self.engine
        actions = engine.check_actions(actions)
        # Rows whose episode ended last step are stepped with the others (their result is
        # discarded: cheaper than a masked step) and then reset.
        reward, terminated, truncated = engine.step(actions)
        resetting = np.flatnonzero(self._autoreset)
        if resetting.size:
            engine.reset_rows(resetting)
            reward[resetting] = 0.0
            terminated[resetting] = False
            truncated[resetting] = False
        self._autoreset = terminated | truncated
        return engine.observations(), reward, terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {}
        for key, values in self.engine.info.items():
            info[key] = (
                values.astype(bool)
                if key in ("is_success", "singular", "left_surface")
                else values.copy()
            )
            info[f"_{key}"] = self._all_true
        info["state"] = self.engine.states()
        info["_state"] = self._all_true
        return info

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> FloatArray:
        """Vectorised goal reward (see :class:`~rolling_env.envs.RollingContactGoalEnv`)."""
        return self.engine.compute_reward(achieved_goal, desired_goal, info)

    def render(self) -> tuple[Any, ...] | None:
        """Frames of the first sub-env (``rgb_array`` only), as a 1-tuple."""
        if self.render_mode is None:
            return None
        from rolling_env.envs.rendering import render_row

        return (render_row(self.engine, 0),)


def goal_vector_env(num_envs: int, **kwargs: Any) -> RollingContactVectorEnv:
    """``vector_entry_point`` of the ``RollingContactGoal-*`` ids (goal-conditioned)."""
    return RollingContactVectorEnv(num_envs, goal_conditioned=True, **kwargs)
