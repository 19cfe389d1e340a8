"""``relabel_observations`` on the atlas engine (the v2 ids): the goal-frame block of a
stored observation recomputed towards another desired goal (HER with the goal-frame
observation).

Reference: a fresh env reset to the stored configuration (``info["state"]``, float64) and
to the other env's goal state (reset option ``goal``): its observation is what the step
writes for that configuration and goal. The relabelling sees only the stored float32
features and the float32 desired goal.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs import atlas_kernels as ak
from rolling_env.envs import kernels
from rolling_env.envs.atlas_engine import AtlasEngine
from rolling_env.envs.registration import ATLAS_VERSIONS
from rolling_env.envs.tasks import OBJECT_AND_SPIN, Task
from rolling_env.errors import EnvConfigurationError

from .test_goal_frame_relabel import check_batched_relabelling

N = ak.N_ATLAS_FEATURES
# Tolerance, in the block's units (object error in 5 mm, sphere error in 3 mm, spin in 0.2
# rad; the errors are clipped to 5). The relabelling starts from float32 features and goal,
# each rounded by up to 2^-24 relative: the chart coordinates to 2^-24 of their scale
# (2e-7 rad on a tube chart: a few nm on a 3 cm object, i.e. ~1e-6 of 5 mm), R and n_s and
# the goal's R, n_s to ~1e-7 rad after Gram-Schmidt, and it writes float32 (an ulp at 4-5
# units: 4.8e-7). The spin error carries tangents by smallest rotations whose sensitivity
# grows as 1 / (1 + cos) between far-apart normals or sphere contacts (x10 for random
# goals): ~1e-6 rad, 5e-6 units of 0.2 rad. Measured worst cases over the checks below
# (2026-12-24): against the fresh env 4.8e-6 (capsule, full), with the own goal 5.3e-6
# (ellipsoid, full), both the spin error; the object and sphere errors up to 2.4e-6 (5
# ulps at 4-5 units). 2e-5 (0.1 um on the object, 4e-6 rad of spin) leaves room for the
# tails; the blocks of two goals differ by far more than 10 ATOL.
ATOL = 2e-5


def _make(object_name: str | None, task: str | Task, slip: bool = False) -> Any:
    kwargs: dict[str, Any] = {"task": task, "slip": slip}
    if object_name is not None:
        kwargs["object"] = object_name
    return gym.make("RollingContactGoal-v2", **kwargs)


@pytest.mark.parametrize(
    ("object_name", "task", "slip"),
    [
        (None, "contacts", False),  # RollingContactGoal-v2: the egg
        (None, "full", False),
        (None, "full", True),
        ("capsule", "contacts", False),
        ("capsule", "full", False),
        ("ellipsoid", "contacts", False),
        ("ellipsoid", "full", False),
        ("capsule", OBJECT_AND_SPIN, False),  # spin without the sphere term: n_s = -R^T n
    ],
)
def test_relabelled_block_equals_a_fresh_env_reset_there_with_that_goal(
    object_name: str | None, task: str | Task, slip: bool
) -> None:
    env, other, fresh = (_make(object_name, task, slip) for _ in range(3))
    base = env.unwrapped
    assert isinstance(base.engine, AtlasEngine)
    assert base.observation_space["observation"].shape[0] > N  # the goal-frame block
    rng = np.random.default_rng(0)
    worst = worst_own = 0.0
    checked = 0
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        other.reset(seed=seed + 100)
        for _ in range(20):
            goal_state = other.unwrapped.engine.goal_states[0].copy()
            desired = other.unwrapped.engine.observation(0)["desired_goal"]
            assert not np.array_equal(desired, obs["desired_goal"])
            relabelled = base.relabel_observations(obs["observation"], desired)
            assert relabelled.dtype == np.float32
            assert relabelled.shape == obs["observation"].shape
            np.testing.assert_array_equal(relabelled[:N], obs["observation"][:N])
            reference, _ = fresh.reset(options={"initial_state": info["state"], "goal": goal_state})
            np.testing.assert_array_equal(reference["desired_goal"], desired)
            np.testing.assert_array_equal(reference["observation"][:N], obs["observation"][:N])
            np.testing.assert_allclose(relabelled, reference["observation"], rtol=0, atol=ATOL)
            # the block really changed with the goal (the test could fail)
            assert np.abs(obs["observation"] - reference["observation"]).max() > 10 * ATOL
            worst = max(worst, float(np.abs(relabelled - reference["observation"]).max()))
            # its own goal gives the step's block back
            same = base.relabel_observations(obs["observation"], obs["desired_goal"])
            np.testing.assert_allclose(same, obs["observation"], rtol=0, atol=ATOL)
            worst_own = max(worst_own, float(np.abs(same - obs["observation"]).max()))
            checked += 1
            # the reward of the relabelled goal is the fresh env's step reward, exactly
            action = rng.uniform(-1, 1, env.action_space.shape)
            _, fresh_reward, *_ = fresh.step(action)
            obs, _, terminated, truncated, info = env.step(action)
            relabelled_reward = base.compute_reward(obs["achieved_goal"], desired, info)
            assert relabelled_reward == fresh_reward
            if terminated or truncated:
                break
    assert checked >= 20, checked
    assert worst <= ATOL and worst_own <= ATOL


def test_the_configuration_is_decoded_from_the_stored_features() -> None:
    """decode_configuration: the step's chart exactly, (a, b) to float32 of their scale
    (features 20-21) or, with those features clipped, by the chart's inverse of the stored
    point; A = F R to ~1e-7 (q up to its sign)."""
    env = _make("capsule", "full")
    engine = env.unwrapped.engine
    geometry = engine.config.geometry
    rng = np.random.default_rng(4)
    charts = set()
    for episode in range(20):  # starts uniform by area: on the tube and on the caps
        obs, info = env.reset(seed=episode)
        for _ in range(3):
            features = obs["observation"][:N].astype(np.float64)
            state = info["state"]
            for clipped in (False, True):
                f = features.copy()
                if clipped:  # as if the coordinate features had been clipped: the point decides
                    f[ak.F_CHART + 1] = 1.0
                c, a, b, q = ak.decode_configuration(
                    f, geometry.packed, geometry.chart_scales, engine.aconsts
                )
                assert c == int(state[0])
                da = np.angle(np.exp(1j * (a - state[1])))  # a tube chart's a is periodic
                assert abs(da) < 1e-6 and abs(b - state[2]) < 1e-6, (clipped, a, b, state)
                q = np.array(q)
                q *= np.sign(q @ state[3:])
                np.testing.assert_allclose(q, state[3:], rtol=0, atol=1e-6)
            charts.add(int(state[0]))
            obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
            if terminated or truncated:
                break
    assert len(charts) >= 2  # the tube and a cap at least


def test_batched_call_equals_row_by_row_and_keeps_leading_shape() -> None:
    from rolling_env.envs import RollingContactSB3VecEnv

    venv = RollingContactSB3VecEnv(
        6, goal_conditioned=True, seed=0, object="ellipsoid", task="full",
        **ATLAS_VERSIONS["v2"],
    )  # fmt: skip
    obs = venv.reset()
    rng = np.random.default_rng(1)
    for _ in range(3):
        obs, *_ = venv.step(rng.uniform(-1, 1, (6, 3)).astype(np.float32))
    batch = check_batched_relabelling(venv, obs, ATOL)
    assert np.abs(batch - obs["observation"]).max() > 10 * ATOL


def test_default_observation_is_returned_unchanged() -> None:
    env = gym.make("RollingContactGoal-v2", object="capsule", task="full", observation="default")
    obs, _ = env.reset(seed=0)
    assert obs["observation"].shape == (N,)
    other = np.roll(obs["desired_goal"], 1)
    out = env.unwrapped.relabel_observations(obs["observation"], other)
    np.testing.assert_array_equal(out, obs["observation"])
    assert out is not obs["observation"] and out.dtype == np.float32


def test_bad_inputs_are_named() -> None:
    env = _make("capsule", "contacts")
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    width = N + kernels.goal_frame_width(True, False)
    with pytest.raises(EnvConfigurationError, match=rf"\(\.\.\., {width}\).*\(\.\.\., 6\)"):
        base.relabel_observations(obs["observation"][:5], obs["desired_goal"])
    with pytest.raises(EnvConfigurationError, match="same leading shape"):
        base.relabel_observations(obs["observation"][None], obs["desired_goal"])
    bad = obs["observation"].copy()
    bad[0] = np.nan
    with pytest.raises(EnvConfigurationError, match="finite"):
        base.relabel_observations(bad, obs["desired_goal"])
    goals = np.stack([obs["desired_goal"]] * 3)
    goals[2, :3] = 0.99  # a corner of the bounding box: on no chart
    with pytest.raises(EnvConfigurationError, match=r"row 2 .*no chart"):
        base.relabel_observations(np.stack([obs["observation"]] * 3), goals)
    box = AtlasEngine(base.engine.config, 1)
    with pytest.raises(EnvConfigurationError, match="goal-conditioned"):
        box.relabel_observations(obs["observation"], obs["desired_goal"])


def test_goal_encodings_off_the_surface_by_float32_rounding_are_located() -> None:
    """A float32 encoding ``(p - c) / size`` moves its point by up to ``sqrt(3) 2^-25 size``
    (1.8 nm on the ellipsoid), more than the atlas's 1 nm tolerance: compute_reward and the
    relabelling locate such points (ak.locate_encoded) and still refuse points that are
    off the surface by more (here 0.1 um)."""
    env = _make("ellipsoid", "contacts")
    engine = env.unwrapped.engine
    geometry = engine.config.geometry
    rounding = np.sqrt(3.0) * 2.0**-25 * geometry.size
    assert rounding > geometry.packed.margins[2]
    codes, far = [], []
    for seed in range(10):
        env.reset(seed=seed)
        point = engine.goals[0, ak.GA_P : ak.GA_P + 3]
        normal = engine.goals[0, ak.GA_N : ak.GA_N + 3]
        sphere = engine.goals[0, ak.GA_NS : ak.GA_NS + 3]
        for offset in (rounding, -rounding):
            codes.append([*((point + offset * normal - geometry.centre) / geometry.size), *sphere])
        far.append([*((point + 1e-7 * normal - geometry.centre) / geometry.size), *sphere])
    codes_array = np.array(codes)
    distance, success = engine.goal_distances(codes_array, codes_array)
    assert np.all(success) and np.all(distance < 1e-8)
    obs = np.repeat(engine.observation(0)["observation"][None], len(codes), axis=0)
    assert np.all(np.isfinite(env.unwrapped.relabel_observations(obs, codes_array)))
    with pytest.raises(EnvConfigurationError, match="no chart"):
        engine.goal_distances(np.array(far), np.array(far))
    with pytest.raises(EnvConfigurationError, match=r"row 0 .*no chart"):
        env.unwrapped.relabel_observations(obs[: len(far)], np.array(far))
