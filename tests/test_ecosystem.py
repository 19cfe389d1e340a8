"""RL-ecosystem artefacts: the RL Zoo hyperparameter file, the CleanRL-style PPO script and
TorchRL's wrappers (where torchrl is installed)."""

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

import rolling_env  # noqa: F401 - registers the ids

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
BOX_IDS = {f"RollingContact{s}-v1" for s in ("", "-Carrot", "-Banana", "-Egg")}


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


# --- TorchRL (skipped where torchrl is not installed; docs/ecosystem.md has the commands) ----
# Both tests replay TorchRL's random actions on the plain Gymnasium env seeded the same way
# (TorchRL's set_seed is reset(seed=s); its rollout then calls reset()) and compare every step.
TORCHRL_KWARGS = {"task": "object", "max_angular_speed": 40.0}  # fast: episodes end early


def test_torchrl_gym_env_with_typed_info_reader_replays_the_gymnasium_env() -> None:
    pytest.importorskip("torchrl")
    import torch
    from torchrl.data import Unbounded
    from torchrl.envs import GymEnv
    from torchrl.envs.gym_like import default_info_dict_reader
    from torchrl.envs.utils import check_env_specs

    env = GymEnv("RollingContact-Carrot-v1", **TORCHRL_KWARGS)
    # the reader calls info[key].dtype: Python floats / bools crash it, numpy scalars do not
    specs = [Unbounded((), dtype=torch.bool), Unbounded((), dtype=torch.float64)]
    env.set_info_dict_reader(default_info_dict_reader(["is_success", "distance"], spec=specs))
    check_env_specs(env, seed=0)
    env.set_seed(7)
    rollout = env.rollout(30)
    reference = gym.make("RollingContact-Carrot-v1", **TORCHRL_KWARGS)
    reference.reset(seed=7)
    obs, _ = reference.reset()
    np.testing.assert_array_equal(obs, rollout["observation"][0].numpy())
    steps = rollout["action"].numpy()
    for t, action in enumerate(steps):
        obs, reward, terminated, truncated, info = reference.step(action)
        np.testing.assert_array_equal(obs, rollout["next", "observation"][t].numpy())
        assert np.float32(reward) == rollout["next", "reward"][t].item()
        assert info["distance"] == rollout["next", "distance"][t].item()
        assert info["is_success"] == rollout["next", "is_success"][t].item()
        assert terminated == rollout["next", "terminated"][t].item()
    assert len(steps) >= 2 and (terminated or truncated or len(steps) == 30)


def test_torchrl_gym_wrapper_on_make_vec_same_step_replays_the_native_env() -> None:
    pytest.importorskip("torchrl")
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    kwargs = dict(TORCHRL_KWARGS, max_episode_steps=15, autoreset_mode=AutoresetMode.SAME_STEP)
    env = GymWrapper(gym.make_vec("RollingContact-Carrot-v1", num_envs=3, **kwargs))
    check_env_specs(env, seed=0)
    env.set_seed(5)
    horizon = 40
    rollout = env.rollout(horizon, break_when_any_done=False)
    reference = gym.make_vec("RollingContact-Carrot-v1", num_envs=3, **kwargs)
    reference.reset(seed=5)
    obs, _ = reference.reset()
    np.testing.assert_array_equal(obs, rollout["observation"][:, 0].numpy())
    partial_resets = 0
    for t in range(horizon):
        obs, reward, terminated, truncated, info = reference.step(rollout["action"][:, t].numpy())
        done = terminated | truncated
        # the step's next observation and info: the final ones of the finished rows
        last, distance = obs.copy(), info["distance"].copy()
        for row in np.flatnonzero(done):
            last[row] = info["final_obs"][row]
            distance[row] = info["final_info"]["distance"][row]
        np.testing.assert_array_equal(last, rollout["next", "observation"][:, t].numpy())
        np.testing.assert_array_equal(
            reward.astype(np.float32), rollout["next", "reward"][:, t, 0].numpy()
        )
        np.testing.assert_array_equal(terminated, rollout["next", "terminated"][:, t, 0].numpy())
        np.testing.assert_array_equal(truncated, rollout["next", "truncated"][:, t, 0].numpy())
        np.testing.assert_array_equal(distance, rollout["next", "distance"][:, t].numpy())
        if done.all():  # TorchRL resets the whole env itself when every row is done
            obs, _ = reference.reset()
        elif done.any():  # the rows' SAME_STEP reset observations are TorchRL's next ones
            partial_resets += 1
        if t + 1 < horizon:
            np.testing.assert_array_equal(obs, rollout["observation"][:, t + 1].numpy())
    assert partial_resets >= 2
