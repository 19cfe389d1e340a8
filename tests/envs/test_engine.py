"""The engine under every env: task layouts, autoreset modes, per-row seeds, info types."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rolling_env  # noqa: F401 - registers the ids
from rolling_env.envs import (
    RollingContactEnv,
    RollingContactGoalEnv,
    RollingContactSB3VecEnv,
    RollingContactVectorEnv,
)
from rolling_env.envs.sampling import sample_configurations, sample_goals, task_distances
from rolling_env.envs.single_env import TRAJECTORY_LENGTH
from rolling_env.envs.tasks import OBJECT_AND_SPIN, TASKS, Task
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface


# ---------------------------------------------------------------------- task layouts
def test_a_task_that_is_not_a_prefix_works_end_to_end(prism: FourierSurface) -> None:
    """object + spin: goal (cos u, sin u, v_n, cos psi, sin psi), no sphere term."""
    assert OBJECT_AND_SPIN.goal_dim == 5 and OBJECT_AND_SPIN.slots == (0, -1, 3)
    assert OBJECT_AND_SPIN.achieved_columns == (0, 1, 2, 6, 7)
    env = RollingContactGoalEnv(object=prism, task=OBJECT_AND_SPIN, action_cost=0.1)
    obs, info = env.reset(seed=1)
    assert obs["desired_goal"].shape == (5,) and obs in env.observation_space
    np.testing.assert_array_equal(obs["achieved_goal"], obs["observation"][[0, 1, 2, 6, 7]])
    goals = env.config.goals
    for _ in range(30):
        obs, reward, terminated, _, info = env.step(env.action_space.sample())
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert info["distance_sphere"] == 0.0
        # the numpy reference of the distances on the (float64) encodings
        state = info["state"]
        total, d_obj, _, spin = goals.distances(goals.encode(state), goals.encode(env.goal_state))
        assert info["distance"] == pytest.approx(float(total), rel=1e-9, abs=1e-12)
        assert info["spin_error"] == pytest.approx(float(spin), abs=1e-9)
        assert info["distance"] == pytest.approx(d_obj + 0.01 * spin, rel=1e-9, abs=1e-12)
        if terminated:
            break
    # at the goal itself the task is solved whatever the sphere contact
    goal = env.goal_state.copy()
    start = goal.copy()
    start[2], start[3] = 0.3, -1.0  # another sphere contact: ignored by this task
    _, info = env.reset(options={"initial_state": start, "goal": goal})
    assert info["is_success"] and info["distance"] == pytest.approx(0.0, abs=1e-12)


def test_box_observation_holds_the_non_prefix_goal(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task=OBJECT_AND_SPIN)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12 + 5 + 2,)
    np.testing.assert_allclose(obs[12:17], env.config.goals.encode(env.goal_state), atol=1e-7)


def test_task_layout_is_validated() -> None:
    with pytest.raises(EnvConfigurationError, match="task terms"):
        Task("bad", ("object", "object"))
    with pytest.raises(EnvConfigurationError, match="task terms"):
        Task("none", ())
    assert TASKS["full"].slots == (0, 3, 6)


# ---------------------------------------------------------------------- autoreset modes
def _vec(mode: AutoresetMode, prism: FourierSurface, **kw) -> RollingContactVectorEnv:
    return RollingContactVectorEnv(
        3, object=prism, task="object", max_episode_steps=4, seed=2, autoreset_mode=mode, **kw
    )


def test_same_step_autoreset_matches_next_step(prism: FourierSurface) -> None:
    """Both conventions see the same episodes: SAME_STEP returns at step t the first
    observation that NEXT_STEP returns at step t + 1, with the last one in final_obs."""
    nxt, same = _vec(AutoresetMode.NEXT_STEP, prism), _vec(AutoresetMode.SAME_STEP, prism)
    assert same.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP is same.autoreset_mode
    nxt.reset(seed=0)
    same.reset(seed=0)
    zero = np.zeros((3, 3), np.float32)
    for _ in range(3):
        a, b = nxt.step(zero), same.step(zero)
        np.testing.assert_array_equal(a[0], b[0])
    last, r_n, _, trunc_n, _ = nxt.step(zero)
    first, r_s, _, trunc_s, info = same.step(zero)
    assert trunc_n.all() and trunc_s.all()
    np.testing.assert_array_equal(r_n, r_s)  # the finished step's reward in both
    assert info["_final_obs"].all()
    for i in range(3):
        np.testing.assert_array_equal(info["final_obs"][i], last[i])
    np.testing.assert_array_equal(info["final_info"]["distance"], nxt._info()["distance"])
    reset_obs, r_reset, *_ = nxt.step(zero)
    np.testing.assert_array_equal(reset_obs, first)
    np.testing.assert_array_equal(r_reset, 0.0)


def test_make_vec_passes_the_autoreset_mode() -> None:
    vec = gym.make_vec("RollingContact-Egg-v0", num_envs=2, autoreset_mode=AutoresetMode.SAME_STEP)
    assert vec.unwrapped.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    vec.reset(seed=0)
    vec.step(vec.action_space.sample())


# ---------------------------------------------------------------------- seeds
def test_row_seeds_reproduce_single_env_resets(prism: FourierSurface) -> None:
    """reset(seed=[s_0, ...]): row i is the single env reset with s_i, episode after
    episode (its own generator, as in a SyncVectorEnv)."""
    seeds = [11, 5, 11]
    vec = RollingContactVectorEnv(3, object=prism, task="full", max_episode_steps=3)
    singles = [
        gym.wrappers.TimeLimit(RollingContactEnv(object=prism, task="full"), 3) for _ in seeds
    ]
    obs, info = vec.reset(seed=seeds)
    for i, (env, s) in enumerate(zip(singles, seeds)):
        o, inf = env.reset(seed=s)
        np.testing.assert_array_equal(obs[i], o)
        np.testing.assert_array_equal(info["state"][i], inf["state"])
    np.testing.assert_array_equal(obs[0], obs[2])
    actions = np.random.default_rng(0).uniform(-1, 1, (8, 3, 3)).astype(np.float32)
    for t in range(8):
        obs, rewards, *_ = vec.step(actions[t])
        for i, env in enumerate(singles):
            if t % 4 == 3:  # the NEXT_STEP reset step: the single env resets from its generator
                o, _ = env.reset()
            else:
                o, r, *_ = env.step(actions[t, i])
                assert r == rewards[i]
            np.testing.assert_array_equal(obs[i], o)


def test_seed_list_of_the_wrong_length_is_an_error(prism: FourierSurface) -> None:
    vec = RollingContactVectorEnv(2, object=prism)
    with pytest.raises(EnvConfigurationError, match="list of 2 seeds"):
        vec.reset(seed=[1, 2, 3])


# ---------------------------------------------------------------------- info types
def test_batched_infos_are_numpy_typed(prism: FourierSurface) -> None:
    vec = RollingContactVectorEnv(4, object=prism, seed=0)
    _, info = vec.reset(seed=0)
    _, _, _, _, info = vec.step(np.zeros((4, 3), np.float32))
    for key in ("is_success", "singular", "left_surface"):
        assert info[key].dtype == np.bool_ and info[key].shape == (4,)
    for key in ("distance", "distance_object", "distance_sphere", "spin_error", "action_cost"):
        assert info[key].dtype == np.float64
    assert info["state"].shape == (4, 5)
    venv = RollingContactSB3VecEnv(2, object=prism, seed=0)
    venv.reset()
    _, _, _, infos = venv.step(np.zeros((2, 3), np.float32))
    assert isinstance(infos[0]["is_success"], np.bool_)
    assert isinstance(infos[0]["distance"], np.float64)


@pytest.mark.parametrize("env_class", [RollingContactEnv, RollingContactGoalEnv])
def test_single_env_infos_are_numpy_scalars_equal_to_the_batched_row(
    prism: FourierSurface, env_class: type[RollingContactEnv]
) -> None:
    """Single envs' info values are np.bool_ / np.float64 scalars (Gymnasium-Robotics, TorchRL's
    info reader), with the same values as row 0 of a batched env seeded alike."""
    from rolling_env.envs.engine import INFO_FIELDS

    env = env_class(object=prism)
    vec = RollingContactVectorEnv(1, object=prism, goal_conditioned=env_class.goal_conditioned)
    results = [(env.reset(seed=3)[1], vec.reset(seed=[3])[1])]
    action = np.array([0.4, -0.7, 0.2], np.float32)
    for _ in range(3):
        results.append((env.step(action)[-1], vec.step(action[None])[-1]))
    for info, batched in results:
        for key, _, dtype in INFO_FIELDS:
            assert type(info[key]) is dtype, (key, type(info[key]))
            assert info[key] == batched[key][0], key
        assert info["state"].dtype == np.float64 and info["state"].shape == (5,)
        np.testing.assert_array_equal(info["state"], batched["state"][0])
    assert any(info["distance"] > 0.0 for info, _ in results)


# ---------------------------------------------------------------------- goals, rendering
def test_max_goal_distance_far_below_typical_distances_is_sampled_near_the_start(
    prism: FourierSurface,
) -> None:
    """Never goal = start: rows the rejection rounds cannot serve get goals near the start."""
    for task in ("object", "contacts", "full"):
        env = RollingContactEnv(object=prism, task=task, max_goal_distance=0.0105)
        cfg = env.config
        rng = np.random.default_rng(0)
        starts = sample_configurations(cfg, rng, 200)
        goals = sample_goals(cfg, rng, starts)
        distances = task_distances(cfg, starts, goals)
        assert np.all(distances <= 0.0105) and np.all(distances > 0.0)
        assert not np.any(np.all(goals == starts, axis=1))


def test_render_trajectory_is_a_bounded_ring_buffer(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="object", render_mode="rgb_array")
    env.reset(seed=0)
    zero = np.zeros(3, np.float32)
    for _ in range(TRAJECTORY_LENGTH + 50):
        env.step(zero)
    assert len(env._trajectory) == TRAJECTORY_LENGTH
    u, v = env.state[:2]
    assert env._trajectory[-1] == pytest.approx((u, v))
    assert math.isfinite(env._trajectory[0][0])
