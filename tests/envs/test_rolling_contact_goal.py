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


@pytest.mark.parametrize("reward_type", ["dense", "sparse"])
@pytest.mark.parametrize("task", ["object", "contacts", "full"])
def test_step_reward_is_bitwise_compute_reward_single_and_batched(
    task: str, reward_type: str, prism: FourierSurface
) -> None:
    """The step's preallocated reward path against both public compute_reward paths.

    With an action cost, and an episode that ends off the surface (the penalty), so every
    term of the reward is exercised; equality is exact, not approximate.
    """
    env = RollingContactGoalEnv(
        object=prism, task=task, reward_type=reward_type, action_cost=0.3, slip=True
    )
    env.reset(seed=3, options={"initial_state": [0.0, 2.7, 0.2, 0.1, 0.3]})
    rng = np.random.default_rng(0)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(60):
        action = rng.uniform(-1, 1, 5).astype(np.float32)
        action[0] = 1.0  # towards the end of the object: the episode fails
        obs, reward, terminated, _, info = env.step(action)
        single = env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert type(reward) is float and type(single) is float
        assert np.float64(reward).tobytes() == np.float64(single).tobytes()  # even the sign of 0
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
        if terminated:
            break
    assert info["left_surface"] and reward <= -env.config.off_surface_penalty
    batch = env.compute_reward(np.array(achieved), np.array(desired), np.array(infos))
    np.testing.assert_array_equal(batch, rewards)
    # a list of (float64 copies of) the goals takes the general path, no fast path at all
    listed = env.compute_reward([a.tolist() for a in achieved], np.array(desired), infos)
    np.testing.assert_array_equal(listed, rewards)


def test_observations_are_fresh_and_disjoint(prism: FourierSurface) -> None:
    env = RollingContactGoalEnv(object=prism, task="full")
    first, _ = env.reset(seed=0)
    kept = {key: value.copy() for key, value in first.items()}
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
        for key in obs:  # no step writes into an observation handed out before
            np.testing.assert_array_equal(first[key], kept[key])
            assert not np.shares_memory(obs[key], first[key])
        assert not np.shares_memory(obs["observation"], obs["achieved_goal"])
        assert not np.shares_memory(obs["achieved_goal"], obs["desired_goal"])
        assert all(value.dtype == np.float32 for value in obs.values())
        assert obs in env.observation_space
    # the achieved goal is the goal encoding of the current features
    np.testing.assert_array_equal(obs["achieved_goal"], obs["observation"][:8])
    first["achieved_goal"][:] = 0.0  # writing into one array leaves the others alone
    np.testing.assert_array_equal(first["observation"], kept["observation"])


def test_pickled_env_steps_like_the_original(prism: FourierSurface) -> None:
    env = RollingContactGoalEnv(object=prism, task="contacts", reward_type="sparse")
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    clone = copy.deepcopy(env)
    for action in np.random.default_rng(1).uniform(-1, 1, (5, 3)).astype(np.float32):
        (a, ra, *_), (b, rb, *_) = env.step(action), clone.step(action)
        assert ra == rb
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
            assert not np.shares_memory(a[key], b[key])
