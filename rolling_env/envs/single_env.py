"""The part shared by the single envs: a B = 1 client of the engine as a ``gymnasium.Env``."""

from __future__ import annotations

from collections import deque
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from rolling_env.envs import kernels
from rolling_env.envs.arguments import RENDER_MODES
from rolling_env.envs.config import RollingContactConfig
from rolling_env.envs.engine_base import single_engine
from rolling_env.surfaces import FourierSurface

FloatArray = NDArray[np.float64]
TRAJECTORY_LENGTH = 1000
"""Contacts kept for drawing the trajectory (a ring buffer: long episodes stay bounded)."""


class RollingContactSingleEnv(gym.Env[Any, NDArray[np.float32]]):
    """One rolling-contact episode: the engine with one row (see the subclasses' docs)."""

    goal_conditioned: ClassVar[bool] = False
    metadata: dict[str, Any] = {  # noqa: RUF012 - Gymnasium's class attribute
        "render_modes": list(RENDER_MODES),
        "render_fps": 20,
    }

    def __init__(self, **kwargs: Any) -> None:
        # the engine of the arguments (engine_base.engine_type: the tube or the atlas)
        self.engine = engine = single_engine(kwargs, self.goal_conditioned)
        self.configs: tuple[RollingContactConfig, ...] = engine.object_configs
        self.config: RollingContactConfig = self.configs[0]  # the arguments are shared
        cfg = self.config
        self.render_mode = cfg.render_mode
        from rolling_env.envs.rendering import (
            available_render_modes,
            check_render_mode,
            trajectory_entry,
        )

        # The instance offers what works here ("rgb_array" always; "human": matplotlib and a
        # display); the class lists both modes.
        modes = available_render_modes()
        self.metadata = dict(
            self.metadata, render_modes=modes, render_fps=round(1.0 / cfg.control_dt)
        )
        check_render_mode(self.render_mode, modes)
        self.action_space = self.engine.single_action_space
        self.observation_space = self.engine.single_observation_space
        self._extras_row = self.engine.extras[:, 0]
        self._renderer: Any = None
        self._trajectory: deque[tuple[float, ...]] = deque(maxlen=TRAJECTORY_LENGTH)
        self._trajectory_entry = trajectory_entry

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # rebuilt (a window reopened) on the next render()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._extras_row = self.engine.extras[:, 0]

    # ------------------------------------------------------------------ properties
    @property
    def object_index(self) -> int:
        """Index of this episode's object in :attr:`configs` (0 for a one-object env)."""
        return int(self.engine.object_indices(0))

    @property
    def object_names(self) -> tuple[str, ...]:
        """Names of the env's objects (one, or the bank of a multi-object env)."""
        return self.engine.object_names

    @property
    def episode_config(self) -> RollingContactConfig:
        """The configuration of this episode's object (with a sphere radius or object scale
        range: of its variant, the episode's radius and scaled surface)."""
        return self.engine.configs[int(self.engine.surface_index[0])]

    @property
    def surface(self) -> FourierSurface:
        """The surface of this episode's object."""
        return self.episode_config.surface

    @property
    def terminate_on_success(self) -> bool:
        """Whether the episode ends when the goal is reached (Box variant)."""
        return self.engine.terminate_on_success

    @property
    def state(self) -> FloatArray:
        """Current chart state ``[u_g, v_g, u_s, v_s, psi]`` (copy)."""
        return self.engine.state(0)

    @property
    def pose(self) -> FloatArray:
        """Current pose ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (copy)."""
        return self.engine.poses[0].copy()

    @property
    def goal_state(self) -> FloatArray:
        """Goal chart state (copy); components the task ignores are as sampled."""
        return self.engine.goal_states[0].copy()

    def set_tolerances(self, **tolerances: Any) -> None:
        """Change the success tolerances (a tolerance curriculum's setter; the arguments
        and rules of :meth:`RollingContactEngine.set_tolerances`)."""
        self.engine.set_tolerances(**tolerances)
        self.configs = self.engine.object_configs
        self.config = self.configs[0]

    # ------------------------------------------------------------------ episode
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Sample (or take from ``options``) a start and a goal configuration.

        :param options: optional ``{"initial_state": [u_g, v_g, u_s, v_s, psi], "goal":
            [u_g, v_g, u_s, v_s, psi]}``; ``v_g`` must lie inside the valid v-range,
            ``|u_s| < pi/2`` and the contact away from ``D = 0``.
        """
        super().reset(seed=seed)
        self.engine.reset(rng=self.np_random, options=options)
        self._trajectory.clear()
        return self._outputs()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Apply angular (and slip) velocities for ``control_dt`` seconds."""
        engine = self.engine
        engine.set_actions(action, "action")
        engine.advance()
        obs, info = self._outputs()
        extras = self._extras_row
        return (
            obs,
            extras.item(kernels.X_REWARD),
            extras.item(kernels.X_TERMINATED) > 0.0,
            False,
            info,
        )

    def _outputs(self) -> tuple[Any, dict[str, Any]]:
        info = self.engine.info(0)
        if self.render_mode is not None:
            # (u_g, v_g) of a tube contact, (chart, a, b) of an atlas one
            self._trajectory.append(
                self._trajectory_entry(self.episode_config, self.engine.poses[0])
            )
            if self.render_mode == "human":
                self.render()
        return self.engine.observation(0), info

    # ------------------------------------------------------------------ rendering
    def render(self) -> Any:
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: draw into a window."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or "
                "'human' to gymnasium.make"
            )
            return None
        if self._renderer is None or self._renderer.config is not self.episode_config:
            from rolling_env.envs.rendering import ContactRenderer

            if self._renderer is not None:  # a new episode's object: a new renderer
                self._renderer.close()
            self._renderer = ContactRenderer(self.episode_config, human=self.render_mode == "human")
        return self._renderer.draw(
            self.engine.poses[0],
            self.engine.goal_states[0],
            list(self._trajectory),
            human=self.render_mode == "human",
        )

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
