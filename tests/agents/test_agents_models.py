"""Model building, short training runs and save/load round trips (agents/models.py).

Every algorithm trains for a few hundred steps on a Box env and SAC+HER on a goal env; the
RollingContact variants run once the env layer is available. A reloaded model must give
exactly the same deterministic actions as the one that was saved.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from torch import nn

from agents.artifacts import save_model, stats_path_for
from agents.config import load_config, parse_config
from agents.envs import make_training_env, make_vec_env, wrap_normalize
from agents.models import build_model, check_spaces_match, load_model, model_algorithms
from rolling_env.errors import ConfigError

TINY_GOAL_ID = "TinyGoal-v0"  # registered by conftest.py

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"

#: Short-run overrides: learning starts early and buffers stay small.
OFF_POLICY_SMOKE = {"learning_starts": 64, "batch_size": 32, "buffer_size": 2000}


def smoke_config(algo: str, env_id: str = "Pendulum-v1", **hyper) -> dict:
    hyperparams = {"n_envs": 2, "n_timesteps": 256, "policy": "MlpPolicy"}
    if algo == "ppo":
        hyperparams.update(n_steps=64, batch_size=64, n_epochs=2)
    elif algo == "a2c":
        hyperparams.update(n_steps=16)
    else:
        hyperparams.update(OFF_POLICY_SMOKE)
    hyperparams.update(hyper)
    return {"algo": algo, "env": {"id": env_id}, "hyperparams": hyperparams}


def her_config(env_id: str = TINY_GOAL_ID) -> dict:
    return smoke_config(
        "sac",
        env_id,
        policy="MultiInputPolicy",
        replay_buffer_class="HerReplayBuffer",
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
    )


def observations(venv, n_batches: int = 3) -> list[tuple]:
    """(observation as the env returns it, unnormalised observation) for a few steps."""

    def original(obs):
        return venv.get_original_obs() if hasattr(venv, "get_original_obs") else obs

    venv.seed(123)
    obs = venv.reset()
    pairs = [(obs, copy.deepcopy(original(obs)))]
    for _ in range(n_batches - 1):
        actions = np.stack([venv.action_space.sample() for _ in range(venv.num_envs)])
        obs = venv.step(actions)[0]
        pairs.append((obs, copy.deepcopy(original(obs))))
    return pairs


def assert_round_trip(model, config, tmp_path: Path) -> None:
    """Saved and reloaded model (with its VecNormalize statistics) act identically."""
    path = save_model(model, tmp_path / "model.zip")
    venv = make_vec_env(config.env_id, config.env_kwargs, 2, seed=7)
    stats = stats_path_for(path) if config.normalize is not None else None
    venv = wrap_normalize(venv, config.normalize, gamma=0.99, stats_path=stats, training=False)
    loaded = load_model(path, config.algo, venv)
    original_norm = model.get_vec_normalize_env()
    for obs, raw in observations(venv):
        # the original model sees the raw observation through its own training statistics
        seen = original_norm.normalize_obs(raw) if original_norm is not None else raw
        a1, _ = model.predict(seen, deterministic=True)
        a2, _ = loaded.predict(obs, deterministic=True)
        np.testing.assert_array_equal(a1, a2)
    venv.close()


def train_and_round_trip(raw: dict, tmp_path: Path, object_name: str | None = None):
    config = parse_config(raw, name="smoke", object_name=object_name)
    venv = make_training_env(config, seed=0)
    model = build_model(config, venv, seed=0)
    model.learn(config.n_timesteps)
    assert model.num_timesteps >= config.n_timesteps
    assert_round_trip(model, config, tmp_path)
    venv.close()
    return model


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "a2c", "tqc"])
def test_each_algorithm_trains_and_round_trips_on_a_box_env(algo, tmp_path):
    hyper = {"normalize": True, "policy_kwargs": {"net_arch": [16, 16]}}
    if algo == "td3":
        hyper.update(noise_type="normal", noise_std=0.1)
    train_and_round_trip(smoke_config(algo, **hyper), tmp_path)


def test_sac_her_trains_and_round_trips_on_a_goal_env(tmp_path):
    model = train_and_round_trip(her_config(), tmp_path)
    assert isinstance(model.replay_buffer, HerReplayBuffer)
    assert model.replay_buffer.size() > 0


def test_tqc_her_trains_and_round_trips_on_a_goal_env(tmp_path):
    raw = her_config()
    raw["algo"] = "tqc"
    raw["hyperparams"].update(
        top_quantiles_to_drop_per_net=1, policy_kwargs={"n_quantiles": 5, "net_arch": [8]}
    )
    model = train_and_round_trip(raw, tmp_path)
    assert type(model).__name__ == "TQC"
    assert isinstance(model.replay_buffer, HerReplayBuffer)
    # the quantile settings reach the critics: 2 critics x 5 quantiles, 1 dropped per critic
    assert model.policy.critic.n_quantiles == 5 and model.top_quantiles_to_drop_per_net == 1
    assert model_algorithms(tmp_path / "model.zip") == frozenset({"tqc"})


def test_model_building_details():
    raw = smoke_config(
        "td3",
        noise_type="ornstein-uhlenbeck",
        noise_std=[0.3],
        learning_rate="lin_1e-3",
        policy_kwargs={"net_arch": [8], "activation_fn": "tanh"},
    )
    config = parse_config(raw)
    venv = make_training_env(config, seed=0)
    model = build_model(config, venv, seed=0)
    assert isinstance(model.action_noise, OrnsteinUhlenbeckActionNoise)
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.policy.actor.mu[1].__class__ is nn.Tanh
    raw["hyperparams"]["noise_type"] = "normal"
    model = build_model(parse_config(raw), venv, seed=0)
    assert isinstance(model.action_noise, NormalActionNoise)


def test_her_on_a_non_goal_env_is_a_config_error():
    raw = her_config(env_id="Pendulum-v1")
    config = parse_config(raw)
    venv = make_training_env(config, seed=0)
    with pytest.raises(ConfigError, match=r"HerReplayBuffer needs a goal-conditioned env"):
        build_model(config, venv, seed=0)


def test_dict_observation_needs_multi_input_policy():
    config = parse_config(smoke_config("sac", TINY_GOAL_ID))
    venv = make_training_env(config, seed=0)
    with pytest.raises(ConfigError, match=r"MultiInputPolicy"):
        build_model(config, venv, seed=0)


def test_unknown_env_id_is_a_config_error():
    config = parse_config(smoke_config("ppo", "NoSuchEnv-v9"))
    with pytest.raises(ConfigError, match=r"'NoSuchEnv-v9' is not a registered"):
        make_training_env(config, seed=0)


def test_missing_model_and_statistics_files(tmp_path):
    with pytest.raises(ConfigError, match=r"model file .*missing.zip.* does not exist"):
        load_model(tmp_path / "missing.zip", "ppo")
    venv = make_vec_env("Pendulum-v1", {}, 1, seed=0)
    with pytest.raises(ConfigError, match=r"statistics file .*stats.pkl"):
        wrap_normalize(venv, {}, gamma=0.99, stats_path=tmp_path / "stats.pkl", training=False)


def test_mismatched_observation_space_is_a_config_error(tmp_path):
    config = parse_config(smoke_config("ppo"))
    venv = make_training_env(config, seed=0)
    model = build_model(config, venv, seed=0)
    other = make_vec_env("MountainCarContinuous-v0", {}, 1, seed=0)
    with pytest.raises(ConfigError, match=r"observation space of .*does not match"):
        check_spaces_match(model, other, "the model")


@pytest.mark.usefixtures("need_rolling_env")
@pytest.mark.parametrize("name", ["ppo", "sac", "td3", "sac_her", "tqc_her"])
def test_shipped_configs_train_on_the_rolling_contact_variants(name, tmp_path):
    raw = load_config(CONFIG_DIR / f"{name}.yaml", object_name="egg").to_dict()
    hyper = raw["hyperparams"]
    hyper.update(n_envs=4, n_timesteps=256)
    if name == "ppo":
        hyper.update(n_steps=64, batch_size=128, n_epochs=2)
    else:
        hyper.update(OFF_POLICY_SMOKE)
    if name in ("sac_her", "tqc_her"):
        # HER samples only from finished episodes, which never end early in the goal variant
        raw["env"]["kwargs"]["max_episode_steps"] = 25
        hyper.update(learning_starts=128)
    train_and_round_trip(raw, tmp_path)


@pytest.mark.usefixtures("need_rolling_env")
def test_ppo_trains_and_round_trips_with_slip_actions(tmp_path):
    raw = load_config(CONFIG_DIR / "ppo.yaml", object_name="banana").to_dict()
    raw["env"]["kwargs"].update(slip=True, task="contacts")
    raw["hyperparams"].update(n_envs=4, n_timesteps=256, n_steps=64, batch_size=128, n_epochs=1)
    model = train_and_round_trip(raw, tmp_path)
    assert model.action_space.shape == (5,)
