"""Machinery shared by :class:`RollingContactEnv` and :class:`RollingContactGoalEnv`.

The subclasses only define their observation space, how an observation is assembled and
how the episode ends on success; arguments, the step (action checks, integration,
termination, reward, info), reset options and rendering live here. ``step`` works on plain
floats and preallocated arrays: the kinematics' compiled RK4 kernel and the compiled
observation kernel of :mod:`rolling_env.envs._kernels` keep it at a few microseconds.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from rolling_env.envs import _kernels, core
from rolling_env.envs.dynamics import N_TERMS, PoseStepper, chart_from_quaternion_one
from rolling_env.errors import EnvConfigurationError
from rolling_env.kinematics.orientation import states_to_poses

FloatArray = NDArray[np.float64]
RENDER_MODES = ("human", "rgb_array")
RESET_OPTION_KEYS = ("initial_state", "goal")


def check_render_mode(render_mode: Any) -> str | None:
    """Validate ``render_mode``."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise EnvConfigurationError(
            f"render_mode must be None or one of {list(RENDER_MODES)}, got {render_mode!r}"
        )
    return render_mode


def coerce_actions(action: Any, shape: tuple[int, ...], name: str = "action") -> FloatArray:
    """Return ``action`` as float64 of ``shape``, or raise naming the problem.

    Values outside [-1, 1] are clipped (as Gymnasium's Box actions are); NaN, inf, a wrong
    shape, or a non-real dtype (bool, complex, object, str) raise
    :class:`EnvConfigurationError`.
    """
    array = np.asarray(action)
    if array.dtype.kind not in "fiu":
        raise EnvConfigurationError(
            f"{name} must be a real (float or int) array of shape {shape} in [-1, 1], got "
            f"dtype {array.dtype} ({action!r})"
        )
    if array.shape != shape:
        raise EnvConfigurationError(
            f"{name} must have shape {shape} (values in [-1, 1]), got shape {array.shape}"
        )
    array = array.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise EnvConfigurationError(
            f"{name} must be finite, values in [-1, 1], got {array.tolist()!r}"
        )
    return np.clip(array, -1.0, 1.0)


class RollingContactBase(gym.Env):
    """Common part of the rolling-contact envs (see the subclasses for the documentation)."""

    _goal_conditioned: ClassVar[bool] = False  # the kernel also evaluates the goal reward

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": list(RENDER_MODES),
        "render_fps": 20,
    }

    def __init__(self, *, render_mode: str | None = None, **kwargs: Any) -> None:
        self.render_mode = check_render_mode(render_mode)
        self.config = core.make_config(**kwargs)
        cfg = self.config
        from rolling_env.envs.rendering import display_available

        # "human" is offered where a window can open; the class lists both modes.
        modes = list(RENDER_MODES) if display_available() else ["rgb_array"]
        self.metadata = dict(
            self.metadata, render_modes=modes, render_fps=round(1.0 / cfg.control_dt)
        )
        if self.render_mode == "human" and "human" not in modes:
            raise EnvConfigurationError(
                "render_mode='human' needs a display (DISPLAY/WAYLAND_DISPLAY is not set); "
                "use render_mode='rgb_array' on a headless machine"
            )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(cfg.action_dim,), dtype=np.float32)
        self._action_shape = (cfg.action_dim,)
        self._stepper = PoseStepper(cfg.surface, cfg.sphere_radius, cfg.control_dt, cfg.substeps)
        # plain attributes read on every step
        self._w_scale = cfg.max_angular_speed
        self._v_scale = cfg.max_slip_speed
        self._slip = cfg.slip
        self._action_cost = cfg.action_cost
        self._dense = cfg.reward_type == "dense"
        self._distance_scale = cfg.distance_scale
        self._penalty = cfg.off_surface_penalty
        self._v_min, self._v_max = cfg.v_range
        self._v_half = 0.5 * (self._v_max - self._v_min)
        self._rs = cfg.sphere_radius
        self._feature_11 = cfg.feature_constant
        goal_dim = cfg.task.goal_dim
        self._obs_dim = core.N_FEATURES + goal_dim + 2  # the Box observation
        self._extras = self._obs_dim  # first extra column of a kernel row
        # One-row buffers shared with the compiled observation kernel.
        self._poses = np.zeros((1, 6))
        self._poses[0, 1] = 0.5 * (self._v_min + self._v_max)
        self._poses[0, 2] = 1.0
        self._terms = np.zeros((1, N_TERMS))  # contact terms, carried by the stepper
        self._angle_args = np.zeros((6, 1))  # atan2 arguments of u_s, v_s, psi
        self._row = np.zeros((1, _kernels.row_width(goal_dim)))
        self._goal_state = np.zeros((1, 5))
        self._goal_point = np.zeros((1, 3))
        self._goal_spin = np.zeros((1, 2))
        self._goal_code = np.zeros((1, goal_dim))
        self._goal_tuple: tuple[float, float, tuple[float, float, float], float] = (
            0.0,
            0.0,
            (0.0, 0.0, -1.0),
            0.0,
        )
        self._chart: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._renderer: Any = None
        self._trajectory: list[tuple[float, float]] = []
        self._make_views()
        self._kernel_args: tuple[Any, ...] | None = None
        tables = _kernels.surface_tables(cfg.surface)
        if tables is not None:
            self._kernel_args = (
                self._poses,
                self._terms,
                self._goal_state,
                self._goal_point,
                self._goal_spin,
                self._goal_code,
                *tables,
                cfg.metric.arc_length,
                cfg.metric.perimeter,
                _kernels.make_consts(cfg, goal_reward=self._goal_conditioned),
                self._row,
                self._angle_args,
            )

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # matplotlib figures are rebuilt on the next render()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make_views()  # pickle copies views: point them at the buffers again

    def _make_views(self) -> None:
        """Views into the one-row buffers (subclasses add theirs)."""
        self._pose = self._poses[0]
        self._extras_view = self._row[0, self._extras :]

    # ------------------------------------------------------------------ properties
    @property
    def surface(self) -> Any:
        """The object's surface (a FourierSurface)."""
        return self.config.surface

    @property
    def state(self) -> FloatArray:
        """Current chart state ``[u_g, v_g, u_s, v_s, psi]`` (copy)."""
        u_s, v_s, psi = self._chart
        return np.array([self._pose[0], self._pose[1], u_s, v_s, psi])

    @property
    def pose(self) -> FloatArray:
        """Current pose ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (copy)."""
        return self._pose.copy()

    @property
    def goal_state(self) -> FloatArray:
        """Goal chart state (copy); components the task ignores are as sampled."""
        return self._goal_state[0].copy()

    # ------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Sample (or take from ``options``) a start and a goal configuration.

        :param options: optional ``{"initial_state": [u_g, v_g, u_s, v_s, psi], "goal":
            [u_g, v_g, u_s, v_s, psi]}``; ``v_g`` must lie inside the valid v-range,
            ``|u_s| < pi/2`` and the contact away from ``D = 0``.
        """
        super().reset(seed=seed)
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise EnvConfigurationError(f"options must be a dict or None, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTION_KEYS))
        if unknown:
            raise EnvConfigurationError(
                f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTION_KEYS)}"
            )
        cfg = self.config
        if options.get("initial_state") is not None:
            start = core.validate_configuration(options["initial_state"], "initial_state", cfg)
        else:
            start = core.sample_configurations(cfg, self.np_random, 1)[0]
        if options.get("goal") is not None:
            goal = core.validate_configuration(options["goal"], "goal", cfg)
        else:
            goal = core.sample_goals(cfg, self.np_random, start[None])[0]
        self._set_goal(goal)
        self._pose[:] = states_to_poses(start)
        self._pose[0] = (self._pose[0] + math.pi) % (2.0 * math.pi) - math.pi
        self._stepper.contact_terms(self._poses, self._terms)
        self._trajectory = []
        info = self._update(0.0, singular=False, left=False)
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def _set_goal(self, goal: FloatArray) -> None:
        n_s = core.sphere_points_of(goal)
        self._goal_state[0] = goal
        self._goal_point[0] = n_s
        self._goal_spin[0] = (math.cos(goal[4]), math.sin(goal[4]))
        self._goal_code[0] = self.config.goals.encode(goal)
        self._goal_tuple = (float(goal[0]), float(goal[1]), tuple(n_s.tolist()), float(goal[4]))

    # ------------------------------------------------------------------ step
    def _action_values(self, action: Any) -> list[float]:
        if (
            type(action) is np.ndarray
            and action.shape == self._action_shape
            and action.dtype.kind == "f"
        ):
            values = action.tolist()
            for x in values:
                if not -1.0 <= x <= 1.0:  # NaN fails too
                    return coerce_actions(action, self._action_shape).tolist()
            return values
        return coerce_actions(action, self._action_shape).tolist()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Apply angular (and slip) velocities for ``control_dt`` seconds."""
        a = self._action_values(action)
        ws = self._w_scale
        poses, terms = self._poses, self._terms  # stepped in place
        if self._slip:
            vs = self._v_scale
            ok = self._stepper.step_one(
                poses, terms, poses, a[0] * ws, a[1] * ws, a[2] * ws, a[3] * vs, a[4] * vs
            )
        else:
            ok = self._stepper.step_one(poses, terms, poses, a[0] * ws, a[1] * ws, a[2] * ws)
        # A step that crossed D = 0 is not finite: the stepper kept the last finite pose.
        v = float(poses[0, 1])
        left = not (self._v_min <= v <= self._v_max)
        cost = 0.0
        if self._action_cost:
            cost = self._action_cost * sum(x * x for x in a) / len(a)
        info = self._update(cost, not ok, left)
        reward = self._reward(info)
        failed = info["singular"] or left
        terminated = failed or self._terminate_on_success(info["is_success"])
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, False, info

    def _update(self, cost: float, singular: bool, left: bool) -> dict[str, Any]:
        """Recompute the kernel row (observation, distances) and the info dict."""
        if self._kernel_args is not None:
            _kernels.observe(*self._kernel_args)
            y_u, x_u, y_v, x_v, y_psi, x_psi = self._angle_args[:, 0].tolist()
            self._chart = (math.atan2(y_u, x_u), math.atan2(y_v, x_v), math.atan2(y_psi, x_psi))
        else:
            self._row[0], self._chart = self._row_python()
        extras = self._extras_view.tolist()
        u, v = self._pose[:2].tolist()
        if self.render_mode is not None:
            self._trajectory.append((u, min(max(v, self._v_min), self._v_max)))
        return {
            "is_success": extras[_kernels.X_SUCCESS] > 0.0,
            "distance": extras[_kernels.X_DISTANCE],
            "distance_object": extras[_kernels.X_D_OBJ],
            "distance_sphere": extras[_kernels.X_D_SPH],
            "spin_error": extras[_kernels.X_SPIN],
            "singular": singular or extras[_kernels.X_SINGULAR] > 0.0,
            "left_surface": left,
            "action_cost": cost,
            "state": np.array((u, v, *self._chart)),
        }

    def _row_python(self) -> tuple[list[float], tuple[float, float, float]]:
        """The kernel row and the chart angles in plain floats (surfaces without tables)."""
        u, v = float(self._pose[0]), float(self._pose[1])
        w, x, y, z = self._pose[2:].tolist()
        v_c = min(max(v, self._v_min), self._v_max)
        r, r_u, r_uu = self._stepper.radius_terms_one(u, v_c)
        rs = self._rs
        r = max(r, 0.0)
        s1 = max(r * r + r_u * r_u, 1e-300)
        root = math.sqrt(s1)
        k = rs * (r * r - r * r_uu + 2.0 * r_u * r_u) / (s1 * root)
        u_s, v_s, psi, cos_psi, sin_psi, n_x, n_y, n_z = chart_from_quaternion_one(w, x, y, z)
        goals = self.config.goals
        distance, d_obj, d_sph, spin = goals.distances_scalar(
            u, v, (n_x, n_y, n_z), psi, self._goal_tuple
        )
        goal_u, goal_v = self._goal_tuple[0], self._goal_tuple[1]
        du = (goal_u - u + math.pi) % (2.0 * math.pi) - math.pi
        dv = (goal_v - v) / (self._v_max - self._v_min)
        features = [
            math.cos(u),
            math.sin(u),
            min(max((v - self._v_min) / self._v_half - 1.0, -1.0), 1.0),
            n_x,
            n_y,
            n_z,
            cos_psi,
            sin_psi,
            rs / (rs + r),
            min(max(r_u / root, -1.0), 1.0),
            k / (1.0 + abs(k)),
            self._feature_11,
        ]
        extras = [
            float(goals.success_scalar(d_obj, d_sph, spin)),
            distance,
            d_obj,
            d_sph,
            spin,
            float(1.0 + k < core.SINGULARITY_STOP),
            v,
            0.0,  # X_GOAL_*: the goal env's reward takes compute_reward on this path
            0.0,
        ]
        row = [
            *features,
            *self._goal_code[0].tolist(),
            min(max(du / math.pi, -1.0), 1.0),
            min(max(dv, -1.0), 1.0),
            *extras,
        ]
        return row, (u_s, v_s, psi)

    def _reward(self, info: dict[str, Any]) -> float:
        if self._dense:
            reward = -info["distance"] / self._distance_scale - info["action_cost"]
        else:
            reward = 0.0 if info["is_success"] else -1.0
        if info["singular"] or info["left_surface"]:
            reward -= self._penalty
        return reward

    # ------------------------------------------------------------------ subclass hooks
    def _observation(self) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _terminate_on_success(self, success: bool) -> bool:
        return False

    # ------------------------------------------------------------------ rendering
    def render(self) -> Any:
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: draw into a window."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or "
                "'human' to gymnasium.make"
            )
            return None
        if self._renderer is None:
            from rolling_env.envs.rendering import ContactRenderer

            self._renderer = ContactRenderer(self.config, human=self.render_mode == "human")
        return self._renderer.draw(
            self._pose, self._goal_state[0], self._trajectory, human=self.render_mode == "human"
        )

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
