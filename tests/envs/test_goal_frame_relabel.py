"""``relabel_observations``: the goal-frame block of a stored observation recomputed towards
another goal (HER relabelling, issue 22).

Reference: the env itself. Two copies of one episode differ only in their goal (the
dynamics does not read the goal, so both roll through the same poses bit for bit); the
observation of the copy with goal B must equal the observation of the copy with goal A
relabelled to B's desired goal, at every step, for every task, both rolling models and
slip on and off. The relabelling sees only the stored float32 features and goal; the step
sees the float64 state and goal.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs import kernels
from rolling_env.envs.engine import RollingContactEngine
from rolling_env.envs.registration import VERSIONS
from rolling_env.envs.sb3_vec_env import RollingContactSB3VecEnv
from rolling_env.envs.tasks import OBJECT_AND_SPIN
from rolling_env.envs.vector_env import RollingContactVectorEnv
from rolling_env.errors import EnvConfigurationError

# Tolerance, in the block's units (5 mm, 3 mm, 0.2 rad; the errors are clipped to 5): the
# relabelling starts from float32 features and goal, rounded by up to 2^-24 relative
# (6e-8 rad in u_g, psi; 6e-8 in n_s), and writes float32 (an ulp at 4-5 units: 4.8e-7).
# The errors change by at most ~6 units per radian of u_g (the object's radius of 2-3 cm
# over 5 mm) and 5 per radian of psi, i.e. ~4e-7 from the inputs. Measured worst case over
# the 450 checks below: 4.8e-7 (one output ulp). 1e-5 (50 nm on the object) leaves room for
# the object direction, a central difference over 0.1 mm of a tabulated geodesic distance,
# which can amplify a nanometre shift of the contact; the values move by > 1e-4 between goals.
ATOL = 1e-5


def _pair(env_id: str, task: str, slip: bool, seed: int) -> tuple[Any, Any]:
    """Two goal envs at one start with different goals (sampled from ``seed``)."""
    kwargs = {"task": task, "observation": "goal_frame", "slip": slip}
    a, b = gym.make(env_id, **kwargs), gym.make(env_id, **kwargs)
    a.reset(seed=seed)
    start = a.unwrapped.state
    b.reset(seed=seed + 1000)
    other_goal = b.unwrapped.goal_state
    obs_a, _ = a.reset(options={"initial_state": start, "goal": a.unwrapped.goal_state})
    obs_b, _ = b.reset(options={"initial_state": start, "goal": other_goal})
    return (a, obs_a), (b, obs_b)


@pytest.mark.parametrize("model", ["v0", "v1"])
@pytest.mark.parametrize("task", ["object", "contacts", "full"])
@pytest.mark.parametrize("slip", [False, True])
def test_relabelled_block_equals_the_steps_block_for_that_goal(
    model: str, task: str, slip: bool
) -> None:
    env_id = f"RollingContactGoal-Carrot-{model}"
    rng = np.random.default_rng(3)
    worst, checked = 0.0, 0
    for seed in (0, 1, 2):
        (a, obs_a), (b, obs_b) = _pair(env_id, task, slip, seed)
        for _ in range(25):
            np.testing.assert_array_equal(  # the same configuration: the same features
                obs_a["observation"][: kernels.N_FEATURES],
                obs_b["observation"][: kernels.N_FEATURES],
            )
            assert not np.array_equal(obs_a["desired_goal"], obs_b["desired_goal"])
            relabelled = a.unwrapped.relabel_observations(
                obs_a["observation"], obs_b["desired_goal"]
            )
            assert relabelled.dtype == np.float32
            assert relabelled.shape == obs_b["observation"].shape
            np.testing.assert_array_equal(
                relabelled[: kernels.N_FEATURES], obs_a["observation"][: kernels.N_FEATURES]
            )
            np.testing.assert_allclose(relabelled, obs_b["observation"], rtol=0, atol=ATOL)
            # the block really changed with the goal (the test could fail)
            assert np.abs(obs_a["observation"] - obs_b["observation"]).max() > 10 * ATOL
            worst = max(worst, float(np.abs(relabelled - obs_b["observation"]).max()))
            checked += 1
            action = rng.uniform(-1, 1, a.action_space.shape)
            obs_a, _, term_a, _, _ = a.step(action)
            obs_b, _, term_b, _, _ = b.step(action)
            assert term_a == term_b
            if term_a:
                break
    assert checked >= 30, checked


def check_batched_relabelling(venv: Any, obs: dict[str, Any], atol: float) -> Any:
    """Of an SB3 vec env of 6 rows and its observation ``obs``: relabelling every row with
    another row's goal through ``env_method`` equals row-by-row calls and a (2, 3, ...)
    grid; each row's own goal gives its observation back (to ``atol``). Returns the
    relabelled batch."""
    goals = obs["desired_goal"][::-1].copy()  # every row gets another row's goal
    batch = venv.env_method("relabel_observations", obs["observation"], goals, indices=[0])[0]
    engine = venv.engine
    for i in range(6):
        one = engine.relabel_observations(obs["observation"][i], goals[i])
        np.testing.assert_array_equal(batch[i], one)
    grid = engine.relabel_observations(
        obs["observation"].reshape(2, 3, -1), goals.reshape(2, 3, -1)
    )
    np.testing.assert_array_equal(grid.reshape(6, -1), batch)
    # its own goal gives the step's block back
    same = engine.relabel_observations(obs["observation"], obs["desired_goal"])
    np.testing.assert_allclose(same, obs["observation"], rtol=0, atol=atol)
    return batch


def test_batched_call_equals_row_by_row_and_keeps_leading_shape() -> None:
    venv = RollingContactSB3VecEnv(
        6, goal_conditioned=True, seed=0, task="full", observation="goal_frame",
        **VERSIONS["v1"],
    )  # fmt: skip
    obs = venv.reset()
    for _ in range(3):
        obs, *_ = venv.step(np.random.default_rng(1).uniform(-1, 1, (6, 3)).astype(np.float32))
    check_batched_relabelling(venv, obs, ATOL)
    vector = RollingContactVectorEnv(2, goal_conditioned=True, task="full",
                                     observation="goal_frame", **VERSIONS["v1"])  # fmt: skip
    obs_v, _ = vector.reset(seed=5)
    again = vector.relabel_observations(obs_v["observation"], obs_v["desired_goal"])
    np.testing.assert_allclose(again, obs_v["observation"], rtol=0, atol=ATOL)


def test_multi_object_rows_use_their_own_object() -> None:
    venv = RollingContactSB3VecEnv(
        4, goal_conditioned=True, seed=2, object=["carrot", "egg"], task="contacts",
        observation="goal_frame", **VERSIONS["v1"],
    )  # fmt: skip
    engine = venv.engine
    engine.reset(options={"object_index": np.array([0, 1, 0, 1])})
    obs = engine.observations()
    infos = engine.info_dicts()
    again = engine.relabel_observations(obs["observation"], obs["desired_goal"], infos)
    np.testing.assert_allclose(again, obs["observation"], rtol=0, atol=ATOL)
    swapped = [dict(info, object_index=1 - info["object_index"]) for info in infos]
    wrong = engine.relabel_observations(obs["observation"], obs["desired_goal"], swapped)
    assert np.abs(wrong - obs["observation"]).max() > 10 * ATOL  # the object matters
    with pytest.raises(EnvConfigurationError, match="object_index"):
        engine.relabel_observations(obs["observation"], obs["desired_goal"])


def test_default_observation_is_returned_unchanged() -> None:
    env = gym.make("RollingContactGoal-Carrot-v1", task="full")
    obs, _ = env.reset(seed=0)
    other = np.roll(obs["desired_goal"], 1)
    out = env.unwrapped.relabel_observations(obs["observation"], other)
    np.testing.assert_array_equal(out, obs["observation"])
    assert out is not obs["observation"]


def test_bad_inputs_are_named() -> None:
    env = gym.make("RollingContactGoal-Carrot-v1", task="contacts", observation="goal_frame")
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    with pytest.raises(EnvConfigurationError, match=r"\(\.\.\., 19\).*\(\.\.\., 6\)"):
        base.relabel_observations(obs["observation"][:5], obs["desired_goal"])
    with pytest.raises(EnvConfigurationError, match="same leading shape"):
        base.relabel_observations(obs["observation"][None], obs["desired_goal"])
    bad = obs["observation"].copy()
    bad[0] = np.nan
    with pytest.raises(EnvConfigurationError, match="finite"):
        base.relabel_observations(bad, obs["desired_goal"])
    box = RollingContactEngine(base.engine.config, 1)
    with pytest.raises(EnvConfigurationError, match="goal-conditioned"):
        box.relabel_observations(obs["observation"], obs["desired_goal"])
    spin_only = gym.make(
        "RollingContactGoal-Carrot-v1", task=OBJECT_AND_SPIN, observation="goal_frame"
    )
    obs_s, _ = spin_only.reset(seed=0)
    with pytest.raises(EnvConfigurationError, match="no sphere point"):
        spin_only.unwrapped.relabel_observations(obs_s["observation"], obs_s["desired_goal"])
