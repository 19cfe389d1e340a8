"""RL-ecosystem artefacts: the RL Zoo hyperparameter file and the CleanRL-style PPO script."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
BOX_IDS = {f"RollingContact{s}-v0" for s in ("", "-Carrot", "-Banana", "-Egg")}


# --- RL Baselines3 Zoo: configs/zoo/ppo.yml is configs/ppo.yaml in Zoo format ----------------


def _zoo_eval(text: str):
    """Evaluate a Zoo string value as rl_zoo3's ExperimentManager does (``nn`` in scope)."""
    from torch import nn

    return eval(text, {"dict": dict, "nn": nn})


def test_zoo_ppo_hyperparameters_match_configs_ppo() -> None:
    from agents.config import load_config
    from agents.models import policy_kwargs_from_config
    from agents.schedules import parse_schedule

    zoo = yaml.safe_load((ROOT / "configs" / "zoo" / "ppo.yml").read_text())
    config = load_config(ROOT / "configs" / "ppo.yaml")
    assert set(zoo) == BOX_IDS
    for env_id, entry in zoo.items():
        gym.spec(env_id)  # registered
        hp = dict(entry)
        env_kwargs = hp.pop("env_kwargs")
        assert env_kwargs == {k: v for k, v in config.env_kwargs.items() if k != "object"}
        assert env_kwargs["task"] == "object"  # not the ids' default ("contacts")
        assert hp.pop("n_envs") == config.n_envs
        assert int(hp.pop("n_timesteps")) == config.n_timesteps
        assert hp.pop("policy") == config.policy
        assert _zoo_eval(hp.pop("normalize")) == config.normalize
        assert _zoo_eval(hp.pop("policy_kwargs")) == policy_kwargs_from_config(
            config.algo_kwargs["policy_kwargs"]
        )
        assert _zoo_eval(hp.pop("monitor_kwargs")) == {"info_keywords": ("is_success",)}
        # Zoo's "lin_X" is progress_remaining * X; ours must give the same values.
        zoo_kind, _, zoo_value = hp.pop("learning_rate").partition("_")
        ours = parse_schedule(config.algo_kwargs["learning_rate"])
        assert zoo_kind == "lin"
        for progress in (1.0, 0.5, 0.0):
            assert ours(progress) == pytest.approx(progress * float(zoo_value), abs=1e-15)
        rest = {
            k: v
            for k, v in config.algo_kwargs.items()
            if k not in ("policy_kwargs", "learning_rate")
        }
        assert hp == rest


# --- CleanRL-style PPO (scripts/cleanrl_ppo.py) ---------------------------------------------


def _load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "cleanrl_ppo", ROOT / "scripts" / "cleanrl_ppo.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


class CountingVectorEnv(VectorEnv):
    """Episodes of exactly ``length`` steps with reward 1 each, in either autoreset mode.

    A NEXT_STEP reset step returns reward 100, which a correct learner must ignore: every
    episode return it reports must be ``length``.
    """

    def __init__(self, num_envs: int, autoreset_mode: AutoresetMode, length: int = 5, **_):
        self.num_envs, self.length = num_envs, length
        self.metadata = {"autoreset_mode": autoreset_mode}
        self.single_observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.t = np.zeros(num_envs, dtype=int)
        self.pending = np.zeros(num_envs, dtype=bool)

    def _obs(self) -> np.ndarray:
        return np.stack([self.t / self.length, np.ones(self.num_envs)], axis=1).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        self.t[:] = 0
        self.pending[:] = False
        return self._obs(), {}

    def step(self, actions):
        assert actions.shape == (self.num_envs, 1)
        reward = np.ones(self.num_envs)
        reset_rows = self.pending.copy()
        self.t[reset_rows] = 0
        reward[reset_rows] = 100.0
        self.t[~reset_rows] += 1
        truncated = (self.t == self.length) & ~reset_rows
        terminated = np.zeros(self.num_envs, dtype=bool)
        infos = {"is_success": truncated.copy(), "_is_success": np.ones(self.num_envs, bool)}
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            self.pending = truncated.copy()
            return self._obs(), reward, terminated, truncated, infos
        final = self._obs()
        infos["final_obs"] = np.array([final[i] for i in range(self.num_envs)], dtype=object)
        infos["_final_obs"] = truncated.copy()
        self.t[truncated] = 0
        return self._obs(), reward, terminated, truncated, infos


@pytest.mark.parametrize(
    ("mode", "episodes"), [(AutoresetMode.NEXT_STEP, 10), (AutoresetMode.SAME_STEP, 12)]
)
def test_cleanrl_ppo_counts_episodes_in_both_autoreset_modes(mode, episodes) -> None:
    env_id = f"CountingTest-{mode.name}-v0"
    if env_id not in gym.registry:
        gym.register(
            env_id, vector_entry_point=lambda **kw: CountingVectorEnv(autoreset_mode=mode, **kw)
        )
    script = _load_script()
    history = script.main(
        ["--env-id", env_id, "--num-envs", "2", "--num-steps", "30", "--total-timesteps", "60",
         "--minibatch-size", "16", "--update-epochs", "1"]
    )  # fmt: skip
    assert len(history) == 1
    # 30 steps per row: 5 episodes + 5 reset steps (NEXT_STEP) or 6 episodes (SAME_STEP)
    assert history[0]["episodes"] == episodes
    assert history[0]["episode_return"] == 5.0  # the reset step's reward 100 is never counted
    assert history[0]["success_rate"] == 1.0


def test_cleanrl_ppo_runs_on_the_native_batched_env() -> None:
    script = _load_script()
    history = script.main(
        ["--num-envs", "8", "--num-steps", "64", "--total-timesteps", "1536",
         "--minibatch-size", "128", "--update-epochs", "2"]
    )  # fmt: skip
    assert [h["global_step"] for h in history] == [512.0, 1024.0, 1536.0]
    assert all(np.isfinite(h["value_loss"]) for h in history)
    assert all(0.0 <= h["success_rate"] <= 1.0 for h in history if h["episodes"])
