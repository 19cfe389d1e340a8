"""The native batched rolling-contact env as a Stable-Baselines3 ``VecEnv``.

SB3 cannot consume Gymnasium vector envs, so this adapter exposes the
:class:`~rolling_env.envs.engine.RollingContactEngine` with SB3's conventions: same-step
autoreset (the returned observation of a finished sub-env is already the first of its next
episode; the last one is in ``infos[i]["terminal_observation"]``), ``infos[i]
["TimeLimit.truncated"]``, float32 rewards, and ``get_attr`` / ``set_attr`` /
``env_method`` / ``env_is_wrapped`` over sub-envs that share one configuration. SB3's
``HerReplayBuffer`` calls ``env_method("compute_reward", achieved, desired, infos,
indices=[0])``, which is supported, and ``env_method("relabel_observations", ...)``
(``agents.her.GoalFrameHerReplayBuffer``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from rolling_env._optional import require

# A named error ("install the [train] extra") instead of a ModuleNotFoundError.
require("stable_baselines3", "RollingContactSB3VecEnv")

from stable_baselines3.common.vec_env import base_vec_env as sb3  # noqa: E402

from rolling_env.envs import engine as engine_module  # noqa: E402
from rolling_env.envs.engine import observation_row  # noqa: E402
from rolling_env.envs.engine_base import batched_engine, row_dicts  # noqa: E402
from rolling_env.envs.registration import MAX_EPISODE_STEPS  # noqa: E402
from rolling_env.envs.rendering import (  # noqa: E402
    RENDER_ROWS,
    batch_render_modes,
    check_render_rows,
    render_row,
    render_rows,
)
from rolling_env.errors import EnvConfigurationError  # noqa: E402


class RollingContactSB3VecEnv(sb3.VecEnv):
    """``num_envs`` rolling-contact envs stepped together, as an SB3 ``VecEnv``.

    Rows follow :class:`~rolling_env.envs.RollingContactEnv` (or, with
    ``goal_conditioned=True``, :class:`~rolling_env.envs.RollingContactGoalEnv`) under
    ``TimeLimit(max_episode_steps)`` exactly; use it in place of ``DummyVecEnv`` /
    ``make_vec_env`` (wrap it in ``VecMonitor`` for episode statistics).

    :param num_envs: number of sub-envs.
    :param goal_conditioned: Dict observations for HER.
    :param seed: seed of the start/goal sampler (``seed()`` / ``reset()`` reseed it).
    :param max_episode_steps: truncation length (default 200, as the registered ids).
    :param render_rows: sub-envs that ``render()`` tiles into its frame (the first ones;
        default 16; also settable as the attribute ``render_rows``).
    :param env_kwargs: the single env's keyword arguments (``object``, ``task``, ...).

    ```python
    >>> from stable_baselines3 import PPO
    >>> from stable_baselines3.common.vec_env import VecMonitor
    >>> from rolling_env.envs import RollingContactSB3VecEnv
    >>> venv = VecMonitor(RollingContactSB3VecEnv(16, seed=0, object="egg", task="object"))
    >>> model = PPO("MlpPolicy", venv).learn(10_000)  # doctest: +SKIP
    ```
    """

    def __init__(
        self,
        num_envs: int,
        *,
        goal_conditioned: bool = False,
        seed: int | None = None,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        render_rows: int = RENDER_ROWS,
        **env_kwargs: Any,
    ) -> None:
        self.render_rows = check_render_rows(render_rows)
        self.engine = batched_engine(
            num_envs,
            goal_conditioned=goal_conditioned,
            autoreset_mode=AutoresetMode.SAME_STEP,
            max_episode_steps=max_episode_steps,
            seed=seed,
            **env_kwargs,
        )
        # Before VecEnv.__init__, which reads get_attr("render_mode") (and so the metadata).
        self.metadata = {
            "render_modes": batch_render_modes(self.engine.config.render_mode),
            "render_fps": round(1.0 / self.engine.config.control_dt),
        }
        super().__init__(
            self.engine.num_envs,
            self.engine.single_observation_space,
            self.engine.single_action_space,
        )
        self._has_actions = False
        self._started = False

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> sb3.VecEnvObs:
        """Reset every sub-env (using seeds from :meth:`seed` and options from
        :meth:`set_options` once, as SB3's VecEnvs do)."""
        engine = self.engine
        if self._seeds[0] is not None:
            engine.seed(self._seeds[0])
        engine.reset()
        for i, options in enumerate(self._options):
            if options:
                engine.reset(np.array([i]), options=options)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = engine.info_dicts()
        self._started = True
        return engine.observations()

    def step_async(self, actions: np.ndarray) -> None:
        """Store (and check) the actions of the next :meth:`step_wait`."""
        self.engine.set_actions(actions)
        self._has_actions = True

    def step_wait(self) -> sb3.VecEnvStepReturn:
        """Step every sub-env; finished ones are reset in the same step."""
        if not self._started or not self._has_actions:
            raise EnvConfigurationError(
                "call reset() and step_async(actions) before step_wait() on RollingContactSB3VecEnv"
            )
        engine = self.engine
        reward, terminated, truncated = engine.step()
        self._has_actions = False
        obs = engine.observations()
        infos = engine.info_dicts()
        dones = terminated | truncated
        done_rows = engine.final_rows.tolist()
        if done_rows:  # the step's own info and last observation; the reset's info aside
            finals = row_dicts(engine.final_infos or {})
            for k, i in enumerate(done_rows):
                self.reset_infos[i] = infos[i]
                infos[i] = finals[k]
                infos[i]["terminal_observation"] = observation_row(engine.final_observations, k)
        for i, info in enumerate(infos):
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release (no subprocesses, no windows)."""

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One rgb_array frame per sub-env (rendered only for ``render_mode='rgb_array'``)."""
        if self.engine.config.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [render_row(self.engine, i) for i in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """``rgb_array``: the first :attr:`render_rows` sub-envs tiled in one frame
        (:func:`~rolling_env.envs.rendering.render_rows`), not all ``num_envs`` as SB3's
        ``VecEnv.render`` would; other modes as SB3's (warnings, None)."""
        if self.engine.config.render_mode == "rgb_array" and mode in (None, "rgb_array"):
            return render_rows(self.engine, self.render_rows)
        return super().render(mode)

    def get_attr(self, attr_name: str, indices: sb3.VecEnvIndices = None) -> list[Any]:
        """Attribute of each selected sub-env (they share one configuration)."""
        rows = list(self._get_indices(indices))
        engine = self.engine
        shared = {
            "engine": engine,
            "config": engine.config,
            "surface": engine.config.surface,
            "render_mode": engine.config.render_mode,
            "observation_space": engine.single_observation_space,
            "action_space": engine.single_action_space,
            "spec": None,
            "metadata": self.metadata,
            "max_episode_steps": engine.max_episode_steps,
            "terminate_on_success": engine.terminate_on_success,
        }
        if attr_name not in shared:
            raise AttributeError(f"rolling-contact sub-envs have no attribute {attr_name!r}")
        return [shared[attr_name] for _ in rows]

    def set_attr(self, attr_name: str, value: Any, indices: sb3.VecEnvIndices = None) -> None:
        """Set an engine attribute for all sub-envs (only all at once: they share it)."""
        rows = list(self._get_indices(indices))
        if sorted(rows) != list(range(self.num_envs)):
            raise EnvConfigurationError(
                f"set_attr({attr_name!r}) must address all {self.num_envs} sub-envs (indices="
                f"None): the batched sub-envs share one configuration, got indices {rows}"
            )
        settable = ("max_episode_steps", "terminate_on_success")
        if attr_name not in settable:
            raise EnvConfigurationError(
                f"set_attr supports {list(settable)} on RollingContactSB3VecEnv, got "
                f"{attr_name!r}; build a new env to change other arguments"
            )
        setattr(self.engine, attr_name, value)

    def env_method(
        self, method_name: str, *args: Any, indices: sb3.VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        """Call a sub-env method (``compute_reward``, ``relabel_observations``,
        ``compute_terminated``, ``compute_truncated``, ``render``, ``set_tolerances``) for
        each selected sub-env.
        ``set_tolerances`` (a curriculum's setter) changes all sub-envs at once (they share
        one configuration) and returns None per selected sub-env."""
        rows = list(self._get_indices(indices))
        if method_name == "render":
            return [render_row(self.engine, i) for i in rows]
        if method_name == "set_tolerances":
            self.engine.set_tolerances(*args, **kwargs)
            return [None for _ in rows]
        methods = {
            "compute_reward": self.engine.compute_reward,
            "relabel_observations": self.engine.relabel_observations,
            "compute_terminated": engine_module.failed_flags,
            "compute_truncated": engine_module.never_truncated,
        }
        if method_name not in methods:
            raise AttributeError(
                f"rolling-contact sub-envs have no method {method_name!r}; available: "
                f"{[*methods, 'render', 'set_tolerances']}"
            )
        return [methods[method_name](*args, **kwargs) for _ in rows]

    def env_is_wrapped(self, wrapper_class: type, indices: sb3.VecEnvIndices = None) -> list[bool]:
        """Sub-envs are not Gymnasium envs, so never wrapped (use ``VecMonitor``)."""
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: sb3.VecEnvIndices) -> Iterable[int]:
        rows = list(super()._get_indices(indices))
        bad = [i for i in rows if not 0 <= int(i) < self.num_envs]
        if bad:
            raise EnvConfigurationError(
                f"indices must lie in [0, {self.num_envs - 1}], got {bad[0]}"
            )
        return rows
