"""The engine as a Gymnasium ``VectorEnv``: B rolling-contact envs stepped in one call."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from rolling_env.envs.engine import observation_row
from rolling_env.envs.engine_base import batched_engine
from rolling_env.envs.registration import MAX_EPISODE_STEPS
from rolling_env.envs.rendering import (
    RENDER_ROWS,
    batch_render_modes,
    check_render_rows,
    render_rows,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class RollingContactVectorEnv(VectorEnv[Any, Any, Any]):
    """``num_envs`` rolling-contact envs stepped together, as a Gymnasium ``VectorEnv``.

    Same dynamics, observations, rewards and episode ends as
    :class:`~rolling_env.envs.RollingContactEnv` (or, with ``goal_conditioned=True``,
    :class:`~rolling_env.envs.RollingContactGoalEnv`) under ``TimeLimit(max_episode_steps)``.

    :param num_envs: number of sub-envs B.
    :param goal_conditioned: Dict observations for HER.
    :param seed: seed of the start/goal sampler (``reset(seed=...)`` reseeds it).
    :param max_episode_steps: truncation length (default 200, as the registered ids).
    :param autoreset_mode: Gymnasium's ``AutoresetMode.NEXT_STEP`` (default: the step after
        an episode ends resets that sub-env and returns its first observation with reward
        0) or ``SAME_STEP`` (the finished sub-env is reset in the same step; its last
        observation and info are in ``info["final_obs"]`` / ``info["final_info"]``).
    :param render_rows: rows that ``render()`` tiles into its frame (the first ones; default
        16; also settable as the attribute ``render_rows``).
    :param env_kwargs: the single env's keyword arguments (``object``, ``task``,
        ``reward_type``, ``slip``, ..., ``terminate_on_success``, ``render_mode``).

    ``reset(seed=s)`` reseeds the pooled sampler; ``reset(seed=[s_0, ..., s_B-1])`` gives
    row ``i`` its own generator: its episodes are then those of a single env reset with
    ``s_i`` (as in a ``SyncVectorEnv``). ``info`` is a dict of (B,) numpy arrays with the
    single env's keys (and all-true ``_key`` masks), plus ``state`` (B, 5).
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
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_rows: int = RENDER_ROWS,
        **env_kwargs: Any,
    ) -> None:
        self.render_rows = check_render_rows(render_rows)
        self.engine = engine = batched_engine(
            num_envs,
            goal_conditioned=goal_conditioned,
            autoreset_mode=autoreset_mode,
            max_episode_steps=max_episode_steps,
            seed=seed,
            **env_kwargs,
        )
        config = engine.config
        num_envs = engine.num_envs
        mode = engine.autoreset_mode
        self.num_envs = num_envs
        self.autoreset_mode = mode
        self.render_mode = config.render_mode
        self.single_observation_space = self.engine.single_observation_space
        self.single_action_space = self.engine.single_action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = dict(
            self.metadata,
            render_modes=batch_render_modes(config.render_mode),
            render_fps=round(1.0 / config.control_dt),
            autoreset_mode=mode,
        )
        self._all_true = np.ones(num_envs, dtype=bool)
        self._needs_reset = True

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every sub-env; ``options`` as the single env (5-vectors or (B, 5))."""
        engine = self.engine
        if isinstance(seed, (list, tuple)):
            engine.seed_rows(list(seed))
            first = seed[0] if seed else None
            self.observation_space.seed(first)
            self.action_space.seed(first)
        elif seed is not None:
            engine.seed(seed)
            self.observation_space.seed(seed)
            self.action_space.seed(seed)
        engine.reset(options=options)
        self._needs_reset = False
        return engine.observations(), self._info()

    def step(self, actions: Any) -> tuple[Any, FloatArray, BoolArray, BoolArray, dict[str, Any]]:
        """Step every sub-env; finished sub-envs autoreset as ``autoreset_mode`` says."""
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step() on RollingContactVectorEnv")
        engine = self.engine
        engine.set_actions(actions)
        reward, terminated, truncated = engine.step()
        info = self._info()
        if self.autoreset_mode is AutoresetMode.SAME_STEP and engine.final_rows.size:
            done = np.zeros(self.num_envs, dtype=bool)
            done[engine.final_rows] = True
            final_obs = np.full(self.num_envs, None, dtype=object)
            for k, row in enumerate(engine.final_rows.tolist()):
                final_obs[row] = observation_row(engine.final_observations, k)
            final_info: dict[str, Any] = {}
            for key, values in (engine.final_infos or {}).items():
                full = np.zeros((self.num_envs, *values.shape[1:]), dtype=values.dtype)
                full[engine.final_rows] = values
                final_info[key] = full
                final_info[f"_{key}"] = done
            info.update(final_obs=final_obs, _final_obs=done, final_info=final_info)
            info["_final_info"] = done
        return engine.observations(), reward, terminated, truncated, info

    def _info(self) -> dict[str, Any]:
        info = self.engine.infos()
        for key in list(info):
            info[f"_{key}"] = self._all_true
        return info

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """Vectorised goal reward (see :class:`~rolling_env.envs.RollingContactGoalEnv`)."""
        return self.engine.compute_reward(achieved_goal, desired_goal, info)

    def relabel_observations(self, observation: Any, desired_goal: Any, info: Any = None) -> Any:
        """Goal-frame block recomputed towards ``desired_goal`` (see
        :meth:`~rolling_env.envs.RollingContactGoalEnv.relabel_observations`)."""
        return self.engine.relabel_observations(observation, desired_goal, info)

    def render(self) -> tuple[Any, ...] | None:
        """One ``rgb_array`` frame of the first :attr:`render_rows` sub-envs tiled in a grid
        (:func:`~rolling_env.envs.rendering.render_rows`), as a 1-tuple; None without a
        ``render_mode``."""
        if self.render_mode is None:
            return None
        return (render_rows(self.engine, self.render_rows),)


def goal_vector_env(num_envs: int, **kwargs: Any) -> RollingContactVectorEnv:
    """``vector_entry_point`` of the ``RollingContactGoal-*`` ids (goal-conditioned)."""
    return RollingContactVectorEnv(num_envs, goal_conditioned=True, **kwargs)
