"""The typed sections of a run configuration (agents/config.py: EnvSpec, AlgorithmSpec,
Budget, NormalizeSettings, RunSettings, ExperimentConfig) and what SB3 receives from them."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from gymnasium import spaces
from stable_baselines3 import HerReplayBuffer
from torch import nn

from agents.config import (
    AlgorithmSpec,
    Budget,
    EnvSpec,
    ExperimentConfig,
    NormalizeSettings,
    RunSettings,
    load_config,
    parse_config,
)
from agents.envs import check_env_kwargs
from agents.models import algo_kwargs_from_config
from rolling_env.errors import ConfigError

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"
SHIPPED = sorted(CONFIG_DIR.glob("*.yaml"))
#: The Zoo keys the loader handled itself before the typed sections (frozen here as the old
#: loader had them, not imported: every other ``hyperparams`` key went to SB3 unchanged).
OLD_ZOO_KEYS = ("n_envs", "n_timesteps", "noise_std", "noise_type", "normalize", "policy")
#: A 3-dimensional Box action space: all algo_kwargs_from_config reads from the env.
STUB_ENV = SimpleNamespace(action_space=spaces.Box(-1.0, 1.0, (3,), np.float32))


def _write(tmp_path: Path, raw: dict, name: str = "run.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(raw))
    return path


def _minimal(**sections) -> dict:
    raw = {"algo": "ppo", "env": {"id": "Pendulum-v1"}, "hyperparams": {"n_envs": 2}}
    raw.update(sections)
    return raw


# ------------------------------------------------------------------ every shipped config
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_config_loads_into_typed_sections(path):
    config = load_config(path)
    assert isinstance(config.env, EnvSpec) and isinstance(config.algorithm, AlgorithmSpec)
    assert isinstance(config.budget, Budget) and isinstance(config.run, RunSettings)
    assert config.run == RunSettings()  # no shipped config sets the run section
    check_env_kwargs(config.env_id, config.env_kwargs)  # the env's own argument checks


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_sb3_receives_the_yaml_hyperparams_unchanged(path):
    """The old loader's rule, frozen: every hyperparams key except the Zoo keys is an SB3
    keyword argument as written (no shipped config leans on string-to-number coercion, so
    the raw YAML is the reference)."""
    raw = yaml.safe_load(path.read_text())
    hyper = raw["hyperparams"]
    expected = {k: v for k, v in hyper.items() if k not in OLD_ZOO_KEYS}
    config = load_config(path)
    assert config.algo_kwargs == expected
    assert config.policy == hyper.get("policy", "MlpPolicy")
    assert config.n_envs == int(hyper["n_envs"])
    assert config.n_timesteps == int(hyper["n_timesteps"])
    normalize = hyper.get("normalize", False)
    assert config.normalize == (None if normalize is False else normalize)
    assert config.noise_type == hyper.get("noise_type")
    assert config.env_kwargs == (raw["env"].get("kwargs") or {})


def test_ppo_contacts_sb3_arguments_written_out():
    config = load_config(CONFIG_DIR / "ppo_contacts.yaml")
    assert (config.algo, config.policy, config.n_envs, config.n_timesteps) == (
        "ppo",
        "MlpPolicy",
        128,
        3_000_000,
    )
    assert config.normalize == {"norm_obs": True, "norm_reward": True}
    assert algo_kwargs_from_config(config, STUB_ENV) == {
        "n_steps": 64,
        "batch_size": 2048,
        "n_epochs": 10,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "learning_rate": 3e-4,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "max_grad_norm": 0.5,
        "policy_kwargs": {
            "net_arch": {"pi": [256, 256], "vf": [256, 256]},
            "activation_fn": nn.Tanh,
            "log_std_init": -0.5,
        },
    }


def test_sac_her_sb3_arguments_written_out():
    config = load_config(CONFIG_DIR / "sac_her.yaml")
    assert (config.algo, config.policy, config.n_envs, config.n_timesteps) == (
        "sac",
        "MultiInputPolicy",
        8,
        30_000,
    )
    assert config.normalize is None and config.noise_type is None
    assert algo_kwargs_from_config(config, STUB_ENV) == {
        "replay_buffer_class": HerReplayBuffer,
        "replay_buffer_kwargs": {"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        "buffer_size": 100_000,
        "learning_starts": 2000,
        "batch_size": 256,
        "gamma": 0.95,
        "tau": 0.01,
        "train_freq": 1,
        "gradient_steps": 2,
        "learning_rate": 1e-3,
        "policy_kwargs": {"net_arch": [128, 128]},
    }


def test_flat_properties_read_the_sections():
    config = load_config(CONFIG_DIR / "sac.yaml", object_name="egg")
    assert config.env_id == config.env.id == "RollingContact-v1"
    assert config.env_kwargs is config.env.kwargs and config.env_kwargs["object"] == "egg"
    assert config.algo_kwargs is config.algorithm.kwargs
    assert (config.n_envs, config.n_timesteps) == (config.budget.n_envs, 40_000)
    assert config.algorithm.normalize == NormalizeSettings(norm_obs=True, norm_reward=False)


def test_with_env_kwargs_replaces_only_the_env_kwargs():
    config = load_config(CONFIG_DIR / "ppo.yaml")
    changed = config.with_env_kwargs({**config.env_kwargs, "task": "full"})
    assert changed.env_kwargs["task"] == "full" and config.env_kwargs["task"] == "object"
    assert changed.env.id == config.env.id and changed.algorithm is config.algorithm


# ------------------------------------------------------------------ the run section
def test_run_section_is_typed_and_round_trips(tmp_path):
    config = load_config(_write(tmp_path, _minimal(run={"seed": 7, "output": "elsewhere"})))
    assert config.run == RunSettings(seed=7, output="elsewhere")
    assert parse_config(config.to_dict()).run == config.run


def test_default_run_section_is_not_written():
    """A run's config.yaml stays as it was for configurations without a run section."""
    config = parse_config(_minimal())
    assert "run" not in config.to_dict()
    assert config.run == RunSettings(seed=0, output="runs")


def test_default_run_dir_uses_run_output():
    from agents.training import default_run_dir

    config = parse_config(_minimal(run={"output": "out"}), name="cfg")
    assert default_run_dir(config, 3, config.run.output).parts[:2] == ("out", "cfg")


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    ("sections", "words"),
    [
        ({"run": {"sede": 1}}, ["'sede'", "seed"]),
        ({"run": {"seed": -1}}, ["run.seed", "-1"]),
        ({"run": {"seed": "zero"}}, ["run.seed", "'zero'"]),
        ({"run": {"output": 5}}, ["run.output", "5"]),
        ({"description": ["a", "list"]}, ["description", "['a', 'list']"]),
        ({"name": 3}, ["name", "3"]),
        (
            {"hyperparams": {"n_envs": 2, "normalize": {"norm_obs": "yes"}}},
            ["hyperparams.normalize.norm_obs", "'yes'"],
        ),
        (
            {"hyperparams": {"n_envs": 2, "normalize": {"clip_obs": -1.0}}},
            ["hyperparams.normalize.clip_obs", "-1.0"],
        ),
        (
            {"hyperparams": {"n_envs": 2, "normalize": {"gamma": 1.5}}},
            ["hyperparams.normalize.gamma", "1.5"],
        ),
        (
            {"hyperparams": {"n_envs": 2, "normalize": {"norm_obs_keys": "observation"}}},
            ["hyperparams.normalize.norm_obs_keys", "'observation'"],
        ),
        ({"hyperparams": {"n_envs": 2, "normalise": True}}, ["'normalise'", "normalize"]),
        ({"hyperparams": {"n_envs": 0}}, ["hyperparams.n_envs", "0"]),
        ({"eval": {"n_eval_episodes": 2.5}}, ["eval.n_eval_episodes", "2.5"]),
    ],
)
def test_bad_sections_name_key_value_and_file(tmp_path, sections, words):
    path = _write(tmp_path, _minimal(**sections))
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    message = str(caught.value)
    for word in [*words, str(path)]:
        assert word in message, (word, message)
    assert message.count(str(path)) == 1  # named once, even where the message had it already


def test_errors_without_a_file_do_not_invent_one():
    with pytest.raises(ConfigError, match=r"^run\.seed must be >= 0, got -1$"):
        parse_config(_minimal(run={"seed": -1}))


def test_sections_are_frozen():
    config = parse_config(_minimal())
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.budget.n_envs = 5  # type: ignore[misc]
    assert isinstance(config, ExperimentConfig)
