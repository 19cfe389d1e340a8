"""The env argument ``step_tolerance``: error-controlled steps of the exact model.

Default None keeps the fixed RK4 substeps (tests/envs/test_v0_unchanged.py checks v0/v1
against a recording); set, every row's control step is integrated in adaptive substeps
(kinematics/exact_adaptive.py, tested against scipy and the 3-D reference in
tests/kinematics/test_exact_adaptive.py).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs.config import make_config
from rolling_env.envs.engine import RollingContactEngine
from rolling_env.errors import EnvConfigurationError
from rolling_env.kinematics import exact_adaptive as ea
from rolling_env.kinematics.compiled_surface import OK, STEP_LIMIT

ACTIONS = np.random.default_rng(7).uniform(-1.0, 1.0, (12, 3))


def run(**kwargs):
    """States after each of 12 fixed actions from one seeded reset (v1, exact model)."""
    env = gym.make("RollingContact-v1", **kwargs)
    env.reset(seed=3)
    states, infos = [], []
    for a in ACTIONS:
        _, _, terminated, _, info = env.step(a)
        assert not terminated
        states.append(info["state"])
        infos.append(info)
    return np.array(states), infos


def test_default_adds_no_info_keys() -> None:
    _, infos = run()
    assert "step_status" not in infos[0] and "substeps" not in infos[0]


def test_error_control_is_closer_to_the_converged_steps_than_one_rk4_step() -> None:
    """Against 200 RK4 substeps (converged to ~1e-9 rad on these 12 steps), the
    error-controlled env at 1e-8 m per substep is far closer than substeps=1."""
    converged, _ = run(substeps=200)
    fixed, _ = run()
    controlled, infos = run(step_tolerance=1e-8)
    assert all(info["step_status"] == OK and info["substeps"] >= 1 for info in infos)
    assert isinstance(infos[0]["step_status"], np.int8)
    err_fixed = np.abs(fixed - converged).max()
    err_controlled = np.abs(controlled - converged).max()
    assert err_controlled < 0.1 * err_fixed, (err_controlled, err_fixed)
    assert err_controlled < 1e-5  # radians; 12 steps of <= 1e-8 m over a 1 cm sphere


def test_batched_infos_carry_the_status() -> None:
    envs = gym.make_vec("RollingContact-v1", num_envs=3, vectorization_mode="vector_entry_point",
                        step_tolerance=1e-6)  # fmt: skip
    envs.reset(seed=1)
    _, _, _, _, info = envs.step(ACTIONS[:3])
    assert info["step_status"].shape == (3,) and np.all(info["step_status"] == OK)
    assert np.all(info["substeps"] >= 1)


def test_step_limit_is_reported_as_a_failed_step() -> None:
    """A row whose tolerance needs more trials than allowed ends its episode as singular,
    keeps its pose, and says why in ``step_status``; no NaN reaches the observation."""
    engine = RollingContactEngine(make_config(model="exact", step_tolerance=1e-6), 2, seed=0)
    engine.reset()
    control = engine.stepper.control
    assert control is not None
    control[ea.C_TOL], control[ea.C_MAX_SUBSTEPS] = 1e-15, 2  # unreachable in 2 trials
    poses = engine.poses.copy()
    engine.set_actions(np.full((2, 3), 0.5))
    engine.advance()
    assert engine.step_status is not None and np.all(engine.step_status == STEP_LIMIT)
    np.testing.assert_array_equal(engine.poses, poses)
    info = engine.infos()
    assert np.all(info["singular"]) and np.all(info["step_status"] == STEP_LIMIT)
    assert np.all(np.isfinite(engine.observations()))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"step_tolerance": 0.0}, "step_tolerance must be"),
        ({"step_tolerance": float("nan")}, "step_tolerance must be"),
        ({"step_tolerance": 1e-6, "model": "paper"}, "model='exact'"),
        ({"step_tolerance": 1e-6, "backend": "numpy"}, "model='exact'"),
        ({"step_tolerance": 1e-6, "object": ["carrot", "banana"]}, "multi-object"),
    ],
)
def test_bad_settings_are_refused(kwargs, match) -> None:
    with pytest.raises(EnvConfigurationError, match=match):
        gym.make("RollingContact-v1", **kwargs).reset(seed=0)
