"""Shared fixtures of the agents tests: one torch thread, a tiny goal-conditioned env, a
tiny training configuration and train.py's ``main``.

``TinyGoal-v0`` is a point on the plane that must reach a goal; it is a test double for the
HER wiring (Dict observation, vectorised ``compute_reward``), not a production env.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from gymnasium import spaces

import rolling_env  # noqa: F401  (registers the RollingContact ids)

torch.set_num_threads(1)

TINY_GOAL_ID = "TinyGoal-v0"
TOLERANCE = 0.15


class TinyGoalEnv(gym.Env):
    """A point in [-1, 1]^2 moved by ``0.2 * action`` towards a random goal (sparse reward)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None) -> None:
        box = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Dict(
            {"observation": box, "achieved_goal": box, "desired_goal": box}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = render_mode
        self._position = np.zeros(2, np.float32)
        self._goal = np.zeros(2, np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "observation": self._position.copy(),
            "achieved_goal": self._position.copy(),
            "desired_goal": self._goal.copy(),
        }

    def _info(self) -> dict[str, Any]:
        distance = float(np.linalg.norm(self._position - self._goal))
        return {"is_success": distance < TOLERANCE, "distance": distance}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._position = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        self._goal = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return self._obs(), self._info()

    def step(self, action):
        step = 0.2 * np.clip(np.asarray(action, np.float32), -1, 1)
        self._position = np.clip(self._position + step, -1, 1).astype(np.float32)
        info = self._info()
        reward = float(self.compute_reward(self._position, self._goal, info))
        return self._obs(), reward, False, False, info

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(distance >= TOLERANCE).astype(np.float32)

    def render(self):
        frame = np.zeros((32, 32, 3), np.uint8)
        i, j = ((self._position + 1) * 15.5).astype(int)
        frame[i, j] = 255
        return frame


if TINY_GOAL_ID not in gym.registry:
    gym.register(TINY_GOAL_ID, entry_point=TinyGoalEnv, max_episode_steps=20)


def rolling_env_ready() -> bool:
    """True once the RollingContact envs can be built (the env layer is complete)."""
    from rolling_env.errors import RollingEnvError

    try:
        gym.make("RollingContact-Carrot-v0").close()
    except (ImportError, RollingEnvError):  # env layer missing, or the shared scans absent
        return False
    return True


@pytest.fixture(scope="session")
def need_rolling_env() -> None:
    if not rolling_env_ready():
        pytest.skip("the RollingContact environments are not available yet")


REPO = Path(__file__).resolve().parents[2]


def write_tiny_config(folder: Path, name: str = "tiny", **changes: Any) -> Path:
    """A PPO configuration on Pendulum-v1 that trains 512 env steps in about a second.

    ``changes`` replace top-level sections (``hyperparams`` and ``eval`` are merged).
    """
    config: dict[str, Any] = {
        "algo": "ppo",
        "env": {"id": "Pendulum-v1"},
        "hyperparams": {
            "n_envs": 2,
            "n_timesteps": 512,
            "normalize": True,
            "n_steps": 64,
            "batch_size": 64,
            "n_epochs": 1,
            "policy_kwargs": {"net_arch": [16]},
        },
        "eval": {
            "eval_freq": 256,
            "n_eval_episodes": 2,
            "n_eval_envs": 2,
            "checkpoint_freq": 256,
            "n_final_eval_episodes": 2,
        },
    }
    for key, value in changes.items():
        if key in ("hyperparams", "eval") and isinstance(value, dict):
            config[key] = {**config[key], **value}
        else:
            config[key] = value
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


@pytest.fixture(scope="session")
def tiny_config():
    """:func:`write_tiny_config` (a fixture: test modules do not import conftest)."""
    return write_tiny_config


@pytest.fixture(scope="session")
def train_module():
    """The repository's train.py as a module (imported from its file)."""
    spec = importlib.util.spec_from_file_location("train_cli", REPO / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def train_main(train_module):
    """``main`` of the repository's train.py."""
    return train_module.main
