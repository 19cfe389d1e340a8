"""Residual RL (agents/residual.py): the scripted reference action plus a learned correction.

Reference: the scripted controller driving an identical env on its own. A zero correction
must give its actions, observations and rewards exactly; a correction c must execute
clip(a_ref + scale c, -1, 1).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from agents.config import load_config, parse_config
from agents.envs import make_training_env
from agents.residual import ResidualVecEnv, is_residual_env
from agents.scripted import ScriptedController
from agents.training import train
from rolling_env.envs.registration import VERSIONS
from rolling_env.envs.sb3_vec_env import RollingContactSB3VecEnv
from rolling_env.errors import ConfigError

KWARGS: dict[str, Any] = {"task": "contacts", "observation": "goal_frame", **VERSIONS["v1"]}
CONFIG = Path(__file__).resolve().parents[2] / "configs" / "ppo_contacts_residual.yaml"


def _native(slip: bool = False) -> RollingContactSB3VecEnv:
    # short episodes: the run crosses autoresets (the reference follows the new episode)
    return RollingContactSB3VecEnv(4, seed=3, max_episode_steps=12, slip=slip, **KWARGS)


@pytest.mark.parametrize("slip", [False, True])
def test_zero_correction_is_the_scripted_reference_exactly(slip: bool) -> None:
    residual = ResidualVecEnv(_native(slip), scale=0.3)
    alone = _native(slip)
    controller = ScriptedController.for_vec_env(alone)
    obs_r, obs_a = residual.reset(), alone.reset()
    zero = np.zeros((4, alone.action_space.shape[0]), np.float32)
    moved = 0.0
    for _ in range(40):
        reference, _ = controller.predict(obs_a)
        obs_r, reward_r, done_r, _ = residual.step(zero)
        obs_a, reward_a, done_a, _ = alone.step(reference)
        np.testing.assert_array_equal(residual.executed_actions, reference)
        np.testing.assert_array_equal(residual.reference_actions, reference)
        np.testing.assert_array_equal(obs_r, obs_a)
        np.testing.assert_array_equal(reward_r, reward_a)
        np.testing.assert_array_equal(done_r, done_a)
        moved = max(moved, float(np.abs(reference).max()))
    assert moved > 0.1  # the reference did act (the test could fail)


def test_correction_is_scaled_added_and_clipped() -> None:
    residual = ResidualVecEnv(_native(), scale=0.5)
    residual.reset()
    rng = np.random.default_rng(0)
    for _ in range(10):
        correction = rng.uniform(-1, 1, (4, 3)).astype(np.float32)
        residual.step(correction)
        expected = np.clip(residual.reference_actions + np.float32(0.5) * correction, -1, 1)
        np.testing.assert_array_equal(residual.executed_actions, expected)


def test_bad_scale_shape_and_scripted_on_top_are_refused() -> None:
    with pytest.raises(ConfigError, match="scale must be a finite number > 0"):
        ResidualVecEnv(_native(), scale=0.0)
    residual = ResidualVecEnv(_native(), scale=1.0)
    residual.reset()
    with pytest.raises(ConfigError, match=r"shape \(4, 3\)"):
        residual.step(np.zeros((4, 2), np.float32))
    with pytest.raises(ConfigError, match="cannot drive a residual env"):
        ScriptedController.for_vec_env(residual)


def _raw(**env: Any) -> dict[str, Any]:
    return {"algo": "ppo", "env": {"id": "RollingContact-Carrot-v1", **env}}


def test_config_section() -> None:
    assert parse_config(_raw()).residual is None
    assert parse_config(_raw(residual=False)).residual is None
    assert parse_config(_raw(residual=True)).residual == 1.0
    config = parse_config(_raw(residual={"scale": 0.25}))
    assert config.residual == 0.25
    assert parse_config(config.to_dict()).residual == 0.25  # the run file keeps it
    assert "residual" not in parse_config(_raw()).to_dict()["env"]
    for bad in (0, -1.0, float("nan"), "x", True):
        with pytest.raises(ConfigError, match=r"env\.residual\.scale"):
            parse_config(_raw(residual={"scale": bad}))
    with pytest.raises(ConfigError, match="gain"):
        parse_config(_raw(residual={"gain": 1.0}))
    her = {
        "algo": "sac",
        "env": {"id": "RollingContactGoal-Carrot-v1", "residual": True},
        "hyperparams": {"policy": "MultiInputPolicy", "replay_buffer_class": "HerReplayBuffer"},
    }
    with pytest.raises(ConfigError, match=r"env\.residual cannot be combined with HerReplayBuffer"):
        parse_config(her)


def test_shipped_config_builds_residual_envs() -> None:
    config = load_config(CONFIG, object_name="carrot", n_envs=2)
    assert config.residual == 0.3
    env = make_training_env(config, seed=0)
    assert is_residual_env(env)
    env.close()


def test_smoke_training_trains_and_evaluates_with_the_reference(tmp_path: Path) -> None:
    """A few thousand PPO steps through train(): the run trains, its final evaluation runs on
    residual envs, and it records the residual setting (one torch thread: train() sets it)."""
    raw = load_config(CONFIG, object_name="carrot").to_dict()
    raw["hyperparams"].update(n_envs=8, n_timesteps=3072, n_steps=64, batch_size=256, n_epochs=2)
    raw["eval"].update(
        eval_freq=100000, n_eval_episodes=4, n_eval_envs=4, n_final_eval_episodes=8,
        checkpoint_freq=100000, eval_objects=["carrot"],
    )  # fmt: skip
    config = parse_config(raw, name="residual-smoke")
    train(config, seed=0, run_dir=tmp_path / "run", progress_bar=False)
    run = tmp_path / "run"
    assert yaml.safe_load((run / "config.yaml").read_text())["env"]["residual"] == {"scale": 0.3}
    summary = json.loads((run / "training_summary.json").read_text())
    assert summary["env_steps"] >= 3072
    report = json.loads((run / "eval_final.json").read_text())
    carrot = report["results"]["carrot"]
    # 8 episodes of the reference plus a barely trained correction (scale 0.3): the scripted
    # reference alone holds 1.00 on contacts/carrot (RESULTS.md), pure random actions 0.00;
    # measured 0.625 here. Half the episodes is far from either end of that range.
    assert carrot["success_rate"] >= 0.5, carrot["success_rate"]
