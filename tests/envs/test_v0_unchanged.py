"""The ``-v0`` ids keep every observation, reward, success and episode end.

``tests/envs/data/v0_trajectories.json`` was recorded by this file's :func:`record` with
the code before the v1 goal/reward/tolerance changes (issue 13): fixed seeds and random
actions on every variant (Box and goal; the three tasks; slip; sparse reward), a batched
``make_vec`` run with autoresets, ``compute_reward`` on random goal pairs and goals sampled
within ``max_goal_distance``. Regenerate only for an intended v0 change:
``PYTHONPATH=. python tests/envs/test_v0_unchanged.py``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)

FIXTURE = Path(__file__).parent / "data" / "v0_trajectories.json"
STEPS = 25
CASES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("RollingContact-v0", {"task": "object"}),
    ("RollingContact-v0", {"task": "contacts"}),
    ("RollingContact-v0", {"task": "full", "terminate_on_success": True}),
    ("RollingContactGoal-v0", {"task": "object"}),
    ("RollingContactGoal-v0", {"task": "contacts"}),
    ("RollingContactGoal-v0", {"task": "full"}),
    ("RollingContact-Egg-v0", {"task": "contacts", "slip": True, "reward_type": "sparse"}),
    ("RollingContactGoal-Banana-v0", {"task": "full", "reward_type": "sparse", "slip": True}),
    ("RollingContact-v0", {"task": "contacts", "max_goal_distance": 0.03}),
)
INFO_KEYS = ("is_success", "distance", "distance_object", "distance_sphere", "spin_error")


def _flat(observation: Any) -> list[float]:
    if isinstance(observation, dict):
        return [float(x) for k in sorted(observation) for x in np.ravel(observation[k])]
    return [float(x) for x in np.ravel(observation)]


def _single(env_id: str, kwargs: dict[str, Any], seed: int) -> dict[str, Any]:
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    out: dict[str, Any] = {"obs": [_flat(obs)], "reward": [], "terminated": [], "truncated": []}
    out.update({key: [float(info[key])] for key in INFO_KEYS})
    for _ in range(STEPS):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        out["obs"].append(_flat(obs))
        out["reward"].append(float(reward))
        out["terminated"].append(bool(terminated))
        out["truncated"].append(bool(truncated))
        for key in INFO_KEYS:
            out[key].append(float(info[key]))
        if terminated or truncated:
            obs, info = env.reset()
    if isinstance(obs, dict):
        base = env.unwrapped
        a = rng.uniform(-1.0, 1.0, (50, *obs["achieved_goal"].shape))
        d = rng.uniform(-1.0, 1.0, (50, *obs["desired_goal"].shape))
        out["compute_reward"] = [float(x) for x in base.compute_reward(a, d, None)]
    env.close()
    return out


def _batched(seed: int) -> dict[str, Any]:
    envs = gym.make_vec("RollingContact-v0", num_envs=16, task="contacts")
    rng = np.random.default_rng(seed)
    obs, _ = envs.reset(seed=seed)
    out: dict[str, Any] = {"obs0": _flat(obs), "reward": [], "done": [], "success": []}
    for _ in range(40):
        obs, reward, terminated, truncated, info = envs.step(
            rng.uniform(-1.0, 1.0, envs.action_space.shape)
        )
        out["reward"].append([float(x) for x in reward])
        out["done"].append([bool(x) for x in terminated | truncated])
        out["success"].append([bool(x) for x in info["is_success"]])
    out["obs_last"] = _flat(obs)
    envs.close()
    return out


def record() -> dict[str, Any]:
    """Every recorded quantity (JSON-ready)."""
    cases = [
        {"id": env_id, "kwargs": kwargs, "seed": 3 + i, **_single(env_id, kwargs, 3 + i)}
        for i, (env_id, kwargs) in enumerate(CASES)
    ]
    return {"cases": cases, "batched": _batched(11)}


def _compare(actual: Any, expected: Any, where: str) -> None:
    if isinstance(expected, dict):
        assert sorted(actual) == sorted(expected), where
        for key in expected:
            _compare(actual[key], expected[key], f"{where}.{key}")
    elif isinstance(expected, list):
        assert len(actual) == len(expected), where
        if expected and not isinstance(expected[0], (list, dict, str)):
            np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-12, err_msg=where)
        else:
            for k, (a, e) in enumerate(zip(actual, expected, strict=True)):
                _compare(a, e, f"{where}[{k}]")
    else:
        assert actual == expected, where


@pytest.mark.skipif(not FIXTURE.exists(), reason="fixture not recorded")
def test_v0_trajectories_unchanged() -> None:
    expected = json.loads(FIXTURE.read_text())
    _compare(record(), expected, "v0")


if __name__ == "__main__":
    FIXTURE.write_text(json.dumps(record()))
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
