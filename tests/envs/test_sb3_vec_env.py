"""The batched env as a Stable-Baselines3 VecEnv (same-step autoreset, HER support)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rolling_env.envs import RollingContactGoalEnv, RollingContactSB3VecEnv
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface

torch.set_num_threads(1)


def test_same_step_autoreset_and_terminal_observation(prism: FourierSurface) -> None:
    venv = RollingContactSB3VecEnv(2, object=prism, task="object", max_episode_steps=3, seed=0)
    first = venv.reset()
    assert first.shape == (2, 17) and len(venv.reset_infos) == 2
    zero = np.zeros((2, 3), np.float32)
    for _ in range(2):
        _, _, dones, infos = venv.step(zero)
        assert not dones.any() and not infos[0]["TimeLimit.truncated"]
    obs, rewards, dones, infos = venv.step(zero)
    assert dones.all() and rewards.dtype == np.float32
    for i in range(2):
        assert infos[i]["TimeLimit.truncated"]
        terminal = infos[i]["terminal_observation"]
        assert terminal.shape == (17,) and not np.array_equal(terminal, obs[i])
    assert all(row in venv.observation_space for row in obs)


def test_env_method_compute_reward_as_her_calls_it(prism: FourierSurface) -> None:
    venv = RollingContactSB3VecEnv(3, goal_conditioned=True, object=prism, seed=0)
    obs = venv.reset()
    _, rewards, _, infos = venv.step(np.zeros((3, 3), np.float32))
    result = venv.env_method(
        "compute_reward", obs["achieved_goal"], obs["desired_goal"], np.array(infos), indices=[0]
    )
    assert len(result) == 1 and result[0].shape == (3,)
    # recomputing the step rewards from the new goals reproduces them
    step_obs = venv.engine.observations()
    again = venv.env_method(
        "compute_reward", step_obs["achieved_goal"], step_obs["desired_goal"], infos,
        indices=[0],
    )[0]  # fmt: skip
    np.testing.assert_allclose(again, rewards, rtol=1e-6)
    flags = venv.env_method("compute_terminated", obs["achieved_goal"], obs["desired_goal"], infos)
    assert len(flags) == 3
    # the goal env's own methods give the same answers (one definition each)
    single = venv.env_method("compute_truncated", obs["achieved_goal"], obs["desired_goal"], infos)
    env = RollingContactGoalEnv(object=prism)
    for method, batched in (("compute_terminated", flags[0]), ("compute_truncated", single[0])):
        own = getattr(env, method)(obs["achieved_goal"], obs["desired_goal"], infos)
        np.testing.assert_array_equal(batched, own)
        assert batched.shape == (3,) and batched.dtype == np.bool_
    assert not single[0].any()


def test_get_set_attr_and_env_is_wrapped(prism: FourierSurface) -> None:
    from stable_baselines3.common.monitor import Monitor

    venv = RollingContactSB3VecEnv(4, object=prism, seed=0)
    assert venv.get_attr("render_mode") == [None] * 4
    assert venv.get_attr("max_episode_steps", indices=[1, 2]) == [200, 200]
    assert venv.env_is_wrapped(Monitor) == [False] * 4
    venv.set_attr("max_episode_steps", 7)
    assert venv.get_attr("max_episode_steps") == [7] * 4
    with pytest.raises(EnvConfigurationError, match="must address all 4 sub-envs"):
        venv.set_attr("max_episode_steps", 9, indices=[0])
    with pytest.raises(EnvConfigurationError, match="set_attr supports"):
        venv.set_attr("sphere_radius", 0.02)
    with pytest.raises(AttributeError, match="no attribute 'gravity'"):
        venv.get_attr("gravity")
    with pytest.raises(AttributeError, match="no method 'fly'"):
        venv.env_method("fly")
    with pytest.raises(EnvConfigurationError, match=r"indices must lie in \[0, 3\], got 4$"):
        venv.get_attr("render_mode", indices=[np.int64(1), np.int64(4)])
    with pytest.raises(
        AttributeError, match=r"available: \['compute_reward', .*'render', 'set_tolerances'\]"
    ):
        venv.env_method("fly")


def test_seed_and_options_like_sb3_vec_envs(prism: FourierSurface) -> None:
    a, b = RollingContactSB3VecEnv(2, object=prism), RollingContactSB3VecEnv(2, object=prism)
    a.seed(5)
    b.seed(5)
    np.testing.assert_array_equal(a.reset(), b.reset())
    start = [0.1, 1.0, 0.2, 0.3, 0.4]
    a.set_options([{"initial_state": start}, {}])
    a.reset()
    np.testing.assert_allclose(a.engine.states()[0], start, atol=1e-12)
    with pytest.raises(EnvConfigurationError, match="call reset"):
        RollingContactSB3VecEnv(1, object=prism).step(np.zeros((1, 3), np.float32))


def test_sb3_ppo_and_her_train_on_the_batched_env(prism: FourierSurface, tmp_path) -> None:
    from stable_baselines3 import PPO, SAC, HerReplayBuffer
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = VecNormalize(VecMonitor(RollingContactSB3VecEnv(4, object=prism, seed=0)))
    ppo = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0)
    ppo.learn(256)
    goal_venv = RollingContactSB3VecEnv(
        2, goal_conditioned=True, object=prism, seed=0, max_episode_steps=20
    )
    sac = SAC(
        "MultiInputPolicy",
        goal_venv,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=64,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
    )
    sac.learn(200)
    sac.save(tmp_path / "sac")
    assert (tmp_path / "sac.zip").is_file()


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_sb3_reads_the_render_mode_without_a_warning(
    prism: FourierSurface, render_mode: str | None
) -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3 warns when get_attr("render_mode") fails
        venv = RollingContactSB3VecEnv(num_envs=2, object=prism, render_mode=render_mode)
    assert venv.render_mode == render_mode
    venv.close()
