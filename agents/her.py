"""Hindsight experience replay for the goal-frame observation.

SB3's ``HerReplayBuffer`` relabels a virtual transition by replacing ``desired_goal`` in
its observation and next observation and recomputing the reward with the env's
``compute_reward``. With ``observation="goal_frame"`` the ``observation`` key also holds
the goal-frame block (the object, sphere and spin errors towards the episode's goal,
``rolling_env.envs.kernels.goal_frame_features``), which SB3 leaves unchanged: the policy
would learn from inputs that point at the old goal while the reward pays the new one.

:class:`GoalFrameHerReplayBuffer` recomputes that block towards the new goal, for both the
observation and the next observation, through the env's ``relabel_observations`` (the
step's own compiled code on the configuration the stored features carry; called as SB3
calls ``compute_reward``: ``env_method(..., indices=[0])``, so on the native
``RollingContactSB3VecEnv`` and on a ``DummyVecEnv`` of goal envs alike). For the default
observation the env returns the observation unchanged, so the buffer samples exactly what
``HerReplayBuffer`` samples. A multi-object env needs ``copy_info_dict: true`` (the rows'
``object_index``), as its ``compute_reward`` does.

Select it in a configuration with ``hyperparams.replay_buffer_class:
GoalFrameHerReplayBuffer`` (same ``replay_buffer_kwargs`` as ``HerReplayBuffer``).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize


class GoalFrameHerReplayBuffer(HerReplayBuffer):
    """``HerReplayBuffer`` whose relabelled transitions also get their goal-frame block
    recomputed towards the new goal (see the module docstring); the arguments are
    ``HerReplayBuffer``'s."""

    def relabel(self, observation: np.ndarray, desired_goal: np.ndarray, infos: Any) -> np.ndarray:
        """``observation`` values (n, obs_dim) with the goal-frame block towards
        ``desired_goal`` (n, goal_dim), from the env's ``relabel_observations``."""
        assert self.env is not None, "GoalFrameHerReplayBuffer needs its VecEnv (set_env)"
        out = self.env.env_method(
            "relabel_observations", observation, desired_goal, infos, indices=[0]
        )[0]
        return np.asarray(out, dtype=self.observations["observation"].dtype)

    def _get_virtual_samples(
        self,
        batch_indices: np.ndarray,
        env_indices: np.ndarray,
        env: VecNormalize | None = None,
    ) -> DictReplayBufferSamples:
        """SB3's virtual samples (new goals from ``_sample_goals``, rewards from
        ``compute_reward`` of the next achieved goal) with both observations relabelled
        before normalisation."""
        obs = {key: o[batch_indices, env_indices, :] for key, o in self.observations.items()}
        next_obs = {
            key: o[batch_indices, env_indices, :] for key, o in self.next_observations.items()
        }
        if self.copy_info_dict:
            infos = copy.deepcopy(self.infos[batch_indices, env_indices])
        else:
            infos = [{} for _ in range(len(batch_indices))]
        new_goals = self._sample_goals(batch_indices, env_indices)
        obs["desired_goal"] = new_goals
        next_obs["desired_goal"] = new_goals
        obs["observation"] = self.relabel(obs["observation"], new_goals, infos)
        next_obs["observation"] = self.relabel(next_obs["observation"], new_goals, infos)
        assert self.env is not None, "GoalFrameHerReplayBuffer needs its VecEnv (set_env)"
        rewards = self.env.env_method(
            "compute_reward", next_obs["achieved_goal"], obs["desired_goal"], infos, indices=[0]
        )[0].astype(np.float32)
        obs_n = self._normalize_obs(obs, env)
        next_n = self._normalize_obs(next_obs, env)
        assert isinstance(obs_n, dict) and isinstance(next_n, dict)
        done = self.dones[batch_indices, env_indices] * (
            1 - self.timeouts[batch_indices, env_indices]
        )
        return DictReplayBufferSamples(
            observations={key: self.to_torch(o) for key, o in obs_n.items()},
            actions=self.to_torch(self.actions[batch_indices, env_indices]),
            next_observations={key: self.to_torch(o) for key, o in next_n.items()},
            dones=self.to_torch(done).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(rewards.reshape(-1, 1), env)),
        )
