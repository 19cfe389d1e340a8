"""The tolerance curriculum (``curriculum:`` of a training configuration)."""

from __future__ import annotations

from typing import Any

import pytest

from agents.config import parse_config
from agents.curriculum import Curriculum, ToleranceCurriculum, parse_curriculum
from rolling_env.envs.arguments import TOLERANCE_TIERS
from rolling_env.errors import ConfigError

LOOSE = {k: v for k, v in TOLERANCE_TIERS["loose"].items()}
TIGHT = {k: v for k, v in TOLERANCE_TIERS["tight"].items()}


def _raw(curriculum: Any) -> dict[str, Any]:
    return {
        "algo": "ppo",
        "env": {"id": "RollingContact-v1", "kwargs": {"task": "contacts"}},
        "hyperparams": {"n_envs": 4, "n_timesteps": 64, "n_steps": 8, "batch_size": 16},
        "curriculum": curriculum,
    }


def test_step_schedule_holds_each_entry_until_the_next() -> None:
    curriculum = parse_curriculum({"schedule": [[0, "loose"], [1e6, "tight"]]})
    assert curriculum is not None
    assert curriculum.tolerances_at(0) == LOOSE
    assert curriculum.tolerances_at(999_999) == LOOSE
    assert curriculum.tolerances_at(1_000_000) == TIGHT
    assert curriculum.tolerances_at(5_000_000) == TIGHT


def test_linear_schedule_anneals_each_tolerance() -> None:
    curriculum = parse_curriculum(
        {"schedule": [[0, "loose"], [1000, "tight"]], "interpolate": "linear"}
    )
    assert curriculum is not None
    half = curriculum.tolerances_at(500)
    # the midpoints of 10 mm / 5 mm, 1 / 0.3 rad, 1 / 0.2 rad (float64 rounding)
    assert half["object_tolerance"] == pytest.approx(0.0075, abs=1e-15)
    assert half["sphere_tolerance"] == pytest.approx(0.65, abs=1e-15)
    assert half["spin_tolerance"] == pytest.approx(0.6, abs=1e-15)
    assert half["goal_tolerance"] is None
    assert curriculum.tolerances_at(2000) == TIGHT


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"schedule": []}, "non-empty list"),
        ({"schedule": [[5, "loose"]]}, "start at env step 0"),
        ({"schedule": [[0, "loose"], [0, "tight"]]}, "increase strictly"),
        ({"schedule": [[0, "medium"]]}, "unknown tolerance tier 'medium'"),
        ({"schedule": [[0, {"object_tolerence": 0.01}]]}, "object_tolerence"),
        ({"schedule": [[0, {"object_tolerance": -1.0}]]}, "object_tolerance"),
        ({"schedule": [[0, {"sphere_tolerance": 4.0}]]}, "sphere_tolerance"),
        ({"schedule": [[-1, "loose"]]}, "integer >= 0"),
        ({"schedule": [[0, "loose"]], "interpolate": "cubic"}, "interpolate"),
        ({"schedule": [[0, "loose"]], "anneal": True}, "anneal"),
        (
            {"schedule": [[0, {"object_tolerance": 0.01}], [10, "tight"]], "interpolate": "linear"},
            "same tolerance arguments",
        ),
        ("loose", "must be a mapping"),
    ],
)
def test_bad_curricula_are_config_errors(raw: Any, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_curriculum(raw)
    with pytest.raises(ConfigError, match=message):  # the same through the config file
        parse_config(_raw(raw))


def test_config_round_trip_keeps_the_resolved_schedule() -> None:
    config = parse_config(_raw({"schedule": [[0, "loose"], [32, "tight"]]}))
    assert isinstance(config.curriculum, Curriculum)
    again = parse_config(config.to_dict())
    assert again.curriculum == config.curriculum
    assert "curriculum" not in parse_config({**_raw(None)}).to_dict()


def test_callback_sets_the_training_env_tolerances_on_schedule() -> None:
    """A short PPO run on the native vec env: the engine's tolerances follow the schedule
    (loose until env step 32, then tight); the callback applies each change once."""
    import torch
    from stable_baselines3 import PPO

    from rolling_env.envs.registration import VERSIONS
    from rolling_env.envs.sb3_vec_env import RollingContactSB3VecEnv

    torch.set_num_threads(1)
    venv = RollingContactSB3VecEnv(4, seed=0, object="carrot", task="contacts", **VERSIONS["v1"])
    curriculum = parse_curriculum({"schedule": [[0, "loose"], [32, "tight"]]})
    assert curriculum is not None
    seen: list[float] = []

    class Spy(ToleranceCurriculum):
        def _on_rollout_start(self) -> None:
            super()._on_rollout_start()
            seen.append(venv.engine.config.object_tolerance)

    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0)
    callback = Spy(curriculum)
    model.learn(64, callback=callback)
    # rollouts start at env steps 0, 32 (n_steps 8 x 4 envs each)
    assert seen == [0.01, 0.005]
    assert callback.applied == TIGHT
    assert venv.engine.config.sphere_tolerance == 0.3
