"""The ``-v0`` ids keep every observation, reward, success and episode end.

``tests/envs/data/v0_trajectories.json`` was recorded by this file's :func:`record` with
the code before the v1 goal/reward/tolerance changes (issue 13): fixed seeds and random
actions on every variant (Box and goal; the three tasks; slip; sparse reward), a batched
``make_vec`` run with autoresets, ``compute_reward`` on random goal pairs and goals sampled
within ``max_goal_distance``. Regenerate only for an intended v0 change:
``PYTHONPATH=. python tests/envs/test_v0_unchanged.py``.

The fixture was recorded on one CPU and is checked on others, so the comparison is exact only
for discrete outcomes (terminations, truncations, successes, episode boundaries) and uses
tolerances for floats (:func:`_assert_close`): the fitted surface's last digits depend on the
CPU (BLAS kernels and numpy's SIMD loops are chosen per instruction set, and a least-squares fit
amplifies them), and those digits travel into every float of the episode. Recorded on an Intel
Xeon, checked on an AMD EPYC, float64 quantities differ by at most 4.3e-10 relative and float32
observations by one unit in the last place (numba's target CPU makes no difference:
``NUMBA_CPU_NAME=generic`` gives the same figures).
"""

from __future__ import annotations

import json
import re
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


# Tolerances, relative to each recorded series' scale (its largest magnitude, per feature for
# observations): upstream float differences are relative to the size of the inputs, not of each
# value, and a feature that crosses zero keeps the absolute error of its typical size.
# RTOL is 230 times the largest spread seen across CPUs (4.3e-10); a change of a formula, a default
# or the sampling moves these values by 1e-4 or more, and 1e-6 fails (test below).
RTOL = 1e-7
# Absolute floor for series that stay at zero: 1e-12 of a metre, radian or reward unit.
ATOL = 1e-12
# Recorded series that are float32 observations: each value is a float64 rounded to float32, and a
# float64 spread moves the rounding across float32 boundaries: up to one unit in the last place at
# the value, bounded by two at the series' scale.
FLOAT32_KEYS = ("obs", "obs0", "obs_last")


def _assert_close(actual: Any, expected: Any, *, float32: bool, where: str) -> None:
    """Assert a recorded series (1-D, or 2-D steps x features) agrees within the tolerances."""
    actual_arr = np.asarray(actual, dtype=np.float64)
    expected_arr = np.asarray(expected, dtype=np.float64)
    assert actual_arr.shape == expected_arr.shape, where
    scale = np.max(np.abs(expected_arr), axis=0)
    tolerance = RTOL * scale + ATOL
    if float32:
        tolerance = tolerance + 2.0 * np.spacing(scale.astype(np.float32)).astype(np.float64)
    excess = np.abs(actual_arr - expected_arr) - tolerance
    if np.any(excess > 0) or not np.all(np.isfinite(actual_arr)):
        k = np.unravel_index(
            int(np.argmax(np.where(np.isfinite(excess), excess, np.inf))), excess.shape
        )
        raise AssertionError(
            f"{where}{list(k)}: {actual_arr[k]!r} against {expected_arr[k]!r} recorded "
            f"(tolerance {np.broadcast_to(tolerance, excess.shape)[k]:.3g})"
        )


def _is_numeric_series(values: list[Any]) -> bool:
    """A list of numbers, or of equal-length lists of numbers (steps x features)."""
    rows = values if values and isinstance(values[0], list) else [values]
    return all(
        len(row) == len(rows[0]) and all(isinstance(x, (int, float)) for x in row) for row in rows
    )


def _compare(actual: Any, expected: Any, where: str) -> None:
    if isinstance(expected, dict):
        assert sorted(actual) == sorted(expected), where
        for key in expected:
            _compare(actual[key], expected[key], f"{where}.{key}")
    elif isinstance(expected, list):
        assert len(actual) == len(expected), where
        if expected and all(isinstance(x, bool) for x in np.ravel(expected)):
            assert actual == expected, where  # discrete outcomes: exact
        elif expected and _is_numeric_series(expected):
            key = re.sub(r"\[\d+\]", "", where).rsplit(".", 1)[-1]
            _assert_close(actual, expected, float32=key in FLOAT32_KEYS, where=where)
        else:
            for k, (a, e) in enumerate(zip(actual, expected, strict=True)):
                _compare(a, e, f"{where}[{k}]")
    else:
        assert actual == expected, where


@pytest.mark.skipif(not FIXTURE.exists(), reason="fixture not recorded")
def test_v0_trajectories_unchanged() -> None:
    expected = json.loads(FIXTURE.read_text())
    _compare(record(), expected, "v0")


def test_tolerance_catches_a_small_change() -> None:
    """The tolerances are far below what a real change moves: 1e-6 relative fails."""
    recorded = [0.65, -0.0026, 0.0153]
    moved = [recorded[0] * (1.0 + 1e-6), *recorded[1:]]
    for float32 in (False, True):
        _assert_close(recorded, recorded, float32=float32, where="same")
        with pytest.raises(AssertionError, match="recorded"):
            _assert_close(moved, recorded, float32=float32, where="moved")
    with pytest.raises(AssertionError, match="recorded"):
        _assert_close([float("nan")], [0.0], float32=False, where="nan")


if __name__ == "__main__":
    FIXTURE.write_text(json.dumps(record()))
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
