"""The goal-conditioned env: vectorised compute_reward / compute_terminated for HER."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from rolling_env.envs import RollingContactGoalEnv
from rolling_env.surfaces import FourierSurface


@pytest.mark.parametrize("reward_type", ["dense", "sparse"])
@pytest.mark.parametrize("task", ["object", "contacts", "full"])
def test_step_reward_equals_compute_reward_for_batches(
    task: str, reward_type: str, prism: FourierSurface
) -> None:
    env = RollingContactGoalEnv(object=prism, task=task, reward_type=reward_type)
    obs, _ = env.reset(seed=0)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(25):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
        assert not truncated
        if terminated:
            break
    achieved_arr, desired_arr = np.array(achieved), np.array(desired)
    batch = env.compute_reward(achieved_arr, desired_arr, np.array(infos))
    np.testing.assert_allclose(batch, rewards, rtol=1e-12, atol=1e-12)
    assert batch.shape == (len(rewards),)
    # any leading shape; infos may be a list, or None (no action cost, no failure)
    grid = env.compute_reward(
        np.broadcast_to(achieved_arr[0], (4, 3, env.config.task.goal_dim)), desired_arr[0], None
    )
    assert grid.shape == (4, 3)


def test_her_replay_buffer_call_pattern(prism: FourierSurface) -> None:
    """SB3's HerReplayBuffer: env_method-style call with goal batches and an array of infos."""
    env = RollingContactGoalEnv(object=prism, task="contacts", reward_type="sparse")
    obs, info = env.reset(seed=1)
    batch = 64
    achieved = np.repeat(obs["achieved_goal"][None], batch, axis=0)
    desired = np.repeat(obs["desired_goal"][None], batch, axis=0)
    desired[: batch // 2] = achieved[: batch // 2]  # relabelled: reached
    infos = np.array([copy.deepcopy(info) for _ in range(batch)])
    rewards = env.compute_reward(achieved, desired, infos)
    assert rewards.shape == (batch,)
    assert np.all(rewards[: batch // 2] == 0.0)


def test_relabelled_goal_reached_gives_success_reward(prism: FourierSurface) -> None:
    env = RollingContactGoalEnv(object=prism, task="full", reward_type="sparse")
    obs, info = env.reset(seed=2)
    assert env.compute_reward(obs["achieved_goal"], obs["achieved_goal"], info) == 0.0
    assert env.compute_reward(obs["achieved_goal"], -obs["achieved_goal"], info) == -1.0


def test_compute_terminated_and_truncated(prism: FourierSurface) -> None:
    env = RollingContactGoalEnv(object=prism, task="object", off_surface_penalty=10.0)
    env.reset(seed=0, options={"initial_state": [0.0, 2.85, 0.0, 0.0, 0.0]})
    for _ in range(20):
        obs, reward, terminated, _, info = env.step(np.array([1.0, 0.0, 0.0], np.float32))
        if terminated:
            break
    assert terminated and info["left_surface"]
    assert env.compute_terminated(obs["achieved_goal"], obs["desired_goal"], info) is True
    flags = env.compute_terminated(
        np.stack([obs["achieved_goal"]] * 2), np.stack([obs["desired_goal"]] * 2),
        [info, {**info, "left_surface": False}],
    )  # fmt: skip
    np.testing.assert_array_equal(flags, [True, False])
    assert not np.any(env.compute_truncated(np.zeros((5, 3)), np.zeros((5, 3)), None))
    # the failure penalty is part of compute_reward (so HER relabelling keeps it)
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    assert reward <= -10.0


def test_reaching_the_goal_does_not_end_the_episode(prism: FourierSurface) -> None:
    start = [0.0, 1.0, 0.0, 0.0, 0.0]
    env = RollingContactGoalEnv(object=prism, task="object")
    _, info = env.reset(seed=0, options={"initial_state": start, "goal": start})
    _, _, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert info["is_success"] and not terminated


def test_bad_goals_raise(prism: FourierSurface) -> None:
    from rolling_env.errors import EnvConfigurationError

    env = RollingContactGoalEnv(object=prism, task="contacts")
    with pytest.raises(EnvConfigurationError, match="last dimension 6"):
        env.compute_reward(np.zeros(3), np.zeros(3), None)
    with pytest.raises(EnvConfigurationError, match="must be finite"):
        env.compute_reward(np.full(6, np.nan), np.zeros(6), {})
