"""The native batched env (gymnasium VectorEnv) against the single env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rolling_env.envs import RollingContactEnv, RollingContactGoalEnv, RollingContactVectorEnv
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface


@pytest.mark.parametrize("goal_conditioned", [False, True])
@pytest.mark.parametrize("slip", [False, True])
def test_rows_follow_the_single_env_exactly(
    goal_conditioned: bool, slip: bool, prism: FourierSurface
) -> None:
    """Same starts, goals and actions: same observations, rewards and episode ends."""
    n, horizon = 4, 40
    kwargs = {"object": prism, "task": "full", "slip": slip}
    single_cls = RollingContactGoalEnv if goal_conditioned else RollingContactEnv
    singles = [
        gym.wrappers.TimeLimit(single_cls(**kwargs), max_episode_steps=horizon) for _ in range(n)
    ]
    first = [env.reset(seed=10 + i) for i, env in enumerate(singles)]
    starts = np.array([info["state"] for _, info in first])
    goals = np.array([env.unwrapped.goal_state for env in singles])
    vec = RollingContactVectorEnv(
        n, goal_conditioned=goal_conditioned, max_episode_steps=horizon, **kwargs
    )
    obs, _ = vec.reset(seed=0, options={"initial_state": starts, "goal": goals})
    rng = np.random.default_rng(0)
    done = np.zeros(n, bool)
    for _ in range(horizon):
        actions = rng.uniform(-1, 1, (n, vec.single_action_space.shape[0])).astype(np.float32)
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            if done[i]:
                continue
            o, r, te, tr, inf = env.step(actions[i])
            if goal_conditioned:
                for key in o:
                    np.testing.assert_allclose(obs[key][i], o[key], atol=2e-7)
            else:
                np.testing.assert_allclose(obs[i], o, atol=2e-7)
            assert rewards[i] == pytest.approx(r, rel=1e-9, abs=1e-12)
            assert (terminated[i], truncated[i]) == (te, tr)
            assert info["is_success"][i] == inf["is_success"]
            np.testing.assert_allclose(info["state"][i], inf["state"], atol=1e-12)
            done[i] = te or tr
    assert done.all()  # every row reached the time limit or terminated


def test_next_step_autoreset(prism: FourierSurface) -> None:
    vec = RollingContactVectorEnv(2, object=prism, task="object", max_episode_steps=3)
    vec.reset(seed=0)
    zero = np.zeros((2, 3), np.float32)
    for _ in range(2):
        _, _, terminated, truncated, _ = vec.step(zero)
        assert not (terminated.any() or truncated.any())
    _, _, terminated, truncated, _ = vec.step(zero)
    assert truncated.all() and not terminated.any()
    obs, rewards, terminated, truncated, _ = vec.step(zero)  # the reset step
    np.testing.assert_array_equal(rewards, 0.0)
    assert not (terminated.any() or truncated.any())
    assert obs in vec.observation_space


def test_vector_env_with_gymnasium_wrappers(prism: FourierSurface) -> None:
    vec = gym.wrappers.vector.RecordEpisodeStatistics(
        RollingContactVectorEnv(3, object=prism, task="object", max_episode_steps=5)
    )
    vec.reset(seed=1)
    episodes = 0
    for _ in range(12):
        _, _, _, _, info = vec.step(vec.action_space.sample())
        episodes += int(info.get("_episode", np.zeros(3, bool)).sum())
    assert episodes >= 3


def test_batched_bad_input(prism: FourierSurface) -> None:
    with pytest.raises(EnvConfigurationError, match="num_envs must be an integer >= 1"):
        RollingContactVectorEnv(0, object=prism)
    with pytest.raises(EnvConfigurationError, match="max_episode_steps"):
        RollingContactVectorEnv(2, object=prism, max_episode_steps=-3)
    with pytest.raises(EnvConfigurationError, match="sphere_radius"):
        RollingContactVectorEnv(2, object=prism, sphere_radius=0)
    vec = RollingContactVectorEnv(2, object=prism)
    with pytest.raises(gym.error.ResetNeeded):
        vec.step(np.zeros((2, 3), np.float32))
    vec.reset(seed=0)
    with pytest.raises(EnvConfigurationError, match=r"actions must have shape \(2, 3\)"):
        vec.step(np.zeros((3, 3), np.float32))
    with pytest.raises(EnvConfigurationError, match="actions must be finite"):
        vec.step(np.full((2, 3), np.nan, np.float32))
    with pytest.raises(EnvConfigurationError, match="v_g must lie"):
        vec.reset(options={"initial_state": [0.0, 9.0, 0.0, 0.0, 0.0]})


@pytest.mark.parametrize("task", ["object", "contacts", "full"])
@pytest.mark.parametrize("reward_type", ["dense", "sparse"])
def test_goal_step_rewards_are_compute_reward_of_the_observation(
    task: str, reward_type: str
) -> None:
    """The compiled kernel's goal reward equals compute_reward on the float32 goals, bit for
    bit, including rows that left the surface (penalty); autoreset rows report 0."""
    vec = RollingContactVectorEnv(
        64, goal_conditioned=True, object="carrot", task=task, reward_type=reward_type,
        action_cost=0.2, max_episode_steps=30, max_angular_speed=20.0, seed=3,
    )  # fmt: skip
    vec.reset(seed=3)
    rng = np.random.default_rng(3)
    resetting = np.zeros(64, dtype=bool)
    penalised = stepped = 0
    for _ in range(90):
        actions = rng.uniform(-1, 1, (64, 3)).astype(np.float32)
        obs, rewards, terminated, truncated, info = vec.step(actions)
        expected = vec.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        live = ~resetting
        np.testing.assert_array_equal(rewards[live], expected[live])
        np.testing.assert_array_equal(rewards[resetting], 0.0)
        penalised += int(np.count_nonzero(info["left_surface"][live]))
        stepped += int(np.count_nonzero(live))
        resetting = terminated | truncated
    assert penalised > 0 and stepped > 64 * 80


def test_same_seed_same_episodes_through_autoresets(prism: FourierSurface) -> None:
    """Episodes sampled ahead: reseeding restarts the sequence; a reset row's first
    observation is that of its new start (reward 0), and every value stays finite."""

    def rollout(vec: RollingContactVectorEnv) -> list[np.ndarray]:
        obs, _ = vec.reset(seed=5)
        frames = [obs]
        rng = np.random.default_rng(1)
        ended = 0
        for _ in range(12):
            obs, rewards, terminated, truncated, info = vec.step(
                rng.uniform(-1, 1, (vec.num_envs, 3)).astype(np.float32)
            )
            assert np.isfinite(obs).all() and np.isfinite(rewards).all()
            assert np.isfinite(info["state"]).all()
            ended += int(np.count_nonzero(terminated | truncated))
            frames.append(obs)
        assert ended >= 2 * vec.num_envs  # every row went through autoresets
        return frames

    vec = RollingContactVectorEnv(
        1100, object=prism, task="object", max_episode_steps=4, seed=0
    )  # more than one refill of the ahead-sampled episodes over the rollout
    first, again = rollout(vec), rollout(vec)
    fresh = rollout(RollingContactVectorEnv(1100, object=prism, task="object", max_episode_steps=4))
    for a, b, c in zip(first, again, fresh):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    # the reset step (step 5 after truncation at step 4) shows new starts
    assert not np.array_equal(first[4], first[5])
