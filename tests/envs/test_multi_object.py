"""Multi-object envs: a bank of K surfaces in one engine, each row on one of them (issue 14).

The references are independent of the bank code: one-surface single envs on the row's
object (pinned starts and goals, the same actions), and a B = 1 multi-object env seeded
like the row (the same draws of object, start and goal through autoresets).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from rolling_env.envs import RollingContactEnv, RollingContactGoalEnv, kernels
from rolling_env.envs.config import make_configs
from rolling_env.envs.engine import RollingContactEngine
from rolling_env.envs.registration import VERSIONS
from rolling_env.envs.sampling import sample_configurations, sample_goals
from rolling_env.errors import EnvConfigurationError

OBJECTS = ["carrot", "banana", "egg"]
MODELS = {"v0": VERSIONS["v0"], "v1": VERSIONS["v1"]}


def _pinned_episodes(configs, index, seed):
    """Valid starts and goals (n, 5) on each row's surface, drawn independently."""
    rng = np.random.default_rng(seed)
    starts = np.empty((index.size, 5))
    goals = np.empty((index.size, 5))
    for i, k in enumerate(index.tolist()):
        starts[i] = sample_configurations(configs[k], rng, 1)[0]
        goals[i] = sample_goals(configs[k], rng, starts[i : i + 1])[0]
    return starts, goals


@pytest.mark.parametrize("version", ["v0", "v1"])
@pytest.mark.parametrize("goal_conditioned", [False, True])
def test_rows_follow_single_envs_on_their_surface(version: str, goal_conditioned: bool) -> None:
    """Every row of a 3-surface engine is, step by step, the one-surface single env on its
    object started from the same state (observations, rewards, success, episode ends)."""
    kwargs = dict(MODELS[version], task="contacts")
    configs = make_configs(object=OBJECTS, **kwargs)
    n = 7
    engine = RollingContactEngine(configs, n, goal_conditioned=goal_conditioned, seed=0)
    index = np.array([0, 1, 2, 2, 1, 0, 1])
    starts, goals = _pinned_episodes(configs, index, seed=3)
    engine.reset(options={"initial_state": starts, "goal": goals, "object_index": index})
    np.testing.assert_array_equal(engine.surface_index, index)
    cls = RollingContactGoalEnv if goal_conditioned else RollingContactEnv
    singles = [cls(object=OBJECTS[k], **kwargs) for k in index.tolist()]
    observations = []
    for i, env in enumerate(singles):
        obs, _ = env.reset(options={"initial_state": starts[i], "goal": goals[i]})
        observations.append(obs)
    _assert_rows_equal(engine.observations(), observations)
    rng = np.random.default_rng(5)
    live = np.ones(n, dtype=bool)
    steps = 0
    for _ in range(40):
        actions = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32)
        engine.set_actions(actions)
        engine.advance()
        batch_obs = engine.observations()
        infos = engine.infos()
        np.testing.assert_array_equal(infos["object_index"], index)
        for i in np.flatnonzero(live):
            obs, reward, terminated, _, info = singles[i].step(actions[i])
            _assert_rows_equal(_row(batch_obs, i), [obs])
            assert engine.extras[kernels.X_REWARD, i] == reward
            assert bool(infos["is_success"][i]) == bool(info["is_success"])
            assert infos["distance"][i] == info["distance"]
            assert bool(engine.extras[kernels.X_TERMINATED, i] > 0) == terminated
            if goal_conditioned:  # compute_reward with the row's object index
                again = engine.compute_reward(
                    obs["achieved_goal"], obs["desired_goal"], engine.info_dicts()[i]
                )
                assert again == reward
            steps += 1
            if terminated:
                live[i] = False
    assert steps > 100


def _row(observations, i):
    if isinstance(observations, dict):
        return {key: value[i] for key, value in observations.items()}
    return observations[i]


def _assert_rows_equal(batch, rows) -> None:
    for i, expected in enumerate(rows):
        got = _row(batch, i) if len(rows) > 1 else batch
        if isinstance(expected, dict):
            for key in expected:
                np.testing.assert_array_equal(got[key], expected[key], err_msg=key)
        else:
            np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_autoreset_rows_redraw_surfaces_like_seeded_single_envs(version: str) -> None:
    """Rows with their own seeds re-draw object, start and goal at every autoreset exactly
    as a B = 1 multi-object single env reset with the same seed (then without one)."""
    kwargs = dict(MODELS[version], object=OBJECTS, task="contacts")
    n, horizon = 4, 6
    engine = RollingContactEngine(
        make_configs(**kwargs), n, autoreset_mode=AutoresetMode.SAME_STEP,
        max_episode_steps=horizon,
    )  # fmt: skip
    seeds = [11, 12, 13, 14]
    engine.seed_rows(seeds)
    engine.reset()
    singles = [RollingContactEnv(**kwargs) for _ in range(n)]
    for env, seed in zip(singles, seeds, strict=True):
        env.reset(seed=seed)
    drawn = set()
    elapsed = [0] * n
    rng = np.random.default_rng(0)
    for _ in range(5 * horizon):
        np.testing.assert_array_equal(engine.surface_index, [env.object_index for env in singles])
        drawn.update(engine.surface_index.tolist())
        actions = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32)
        engine.set_actions(actions)
        rewards, terminated, truncated = engine.step()
        for i, env in enumerate(singles):
            obs, reward, term, _, _ = env.step(actions[i])
            elapsed[i] += 1
            trunc = elapsed[i] == horizon and not term
            assert bool(terminated[i]) == term and bool(truncated[i]) == trunc
            assert rewards[i] == reward
            if term or trunc:
                k = list(engine.final_rows).index(i)
                np.testing.assert_array_equal(engine.final_observations[k], obs)
                env.reset()
                elapsed[i] = 0
            else:
                np.testing.assert_array_equal(engine.observations()[i], obs)
    assert drawn == {0, 1, 2}


def test_index_distribution_is_uniform() -> None:
    """Pooled resets draw each of K objects with probability 1/K (chi-square, 3000 draws)."""
    configs = make_configs(object=["carrot", "egg", "banana", "egg"])
    engine = RollingContactEngine(configs, 3000, seed=2)
    engine.reset()
    counts = np.bincount(engine.surface_index, minlength=4)
    expected = 3000 / 4
    chi2 = float(np.sum((counts - expected) ** 2 / expected))
    assert chi2 < 16.3, counts  # p = 0.001 at 3 degrees of freedom
    # the duplicate "egg" is one surface twice: both entries are drawn
    assert configs[1].surface is configs[3].surface and counts[1] > 0 and counts[3] > 0


def test_compute_reward_needs_and_uses_the_object_index() -> None:
    """The same goal encodings give each object's own reward; without the index: an error."""
    env = RollingContactGoalEnv(object=["carrot", "egg"], task="object")
    engine = env.unwrapped.engine
    a = np.array([[1.0, 0.0, -0.5], [1.0, 0.0, -0.5]])
    d = np.array([[0.0, 1.0, 0.5], [0.0, 1.0, 0.5]])
    rewards = env.compute_reward(a, d, [{"object_index": 0}, {"object_index": 1}])
    singles = [RollingContactGoalEnv(object=name, task="object") for name in ("carrot", "egg")]
    for k, single in enumerate(singles):
        assert rewards[k] == single.compute_reward(a[k], d[k], None)
    assert rewards[0] != rewards[1]
    distance, _ = engine.goal_distances(a, d, object_index=np.array([0, 1]))
    for k, single in enumerate(singles):
        assert distance[k] == single.unwrapped.engine.goal_distances(a[k], d[k])[0]
    with pytest.raises(EnvConfigurationError, match="object_index"):
        env.compute_reward(a, d, None)
    with pytest.raises(EnvConfigurationError, match=r"object_index.*\[0, 1\]"):
        env.compute_reward(a, d, {"object_index": 2})


def test_errors_name_the_problem() -> None:
    with pytest.raises(EnvConfigurationError, match="empty list"):
        RollingContactEnv(object=[])
    with pytest.raises(EnvConfigurationError, match="single objects"):
        RollingContactEnv(object=["carrot", ["egg"]])
    with pytest.raises(EnvConfigurationError, match="random_objects must be an integer"):
        RollingContactEnv(object="random", random_objects=0)
    with pytest.raises(EnvConfigurationError, match="random_seed must be an integer >= 0"):
        RollingContactEnv(object="random", random_seed=-3)
    with pytest.raises(EnvConfigurationError, match="compiled kernels"):
        RollingContactEnv(object=["carrot", "egg"], backend="numpy")
    env = RollingContactEnv(object=["carrot", "egg"])
    with pytest.raises(EnvConfigurationError, match=r"object_index'\] must be an integer in"):
        env.reset(options={"object_index": 2})
    with pytest.raises(EnvConfigurationError, match="object_index"):
        env.reset(options={"object_index": 0.5})
    env.reset(seed=0, options={"object_index": 1})
    assert (
        env.unwrapped.object_index == 1
        and env.unwrapped.surface is env.unwrapped.configs[1].surface
    )


def test_one_random_shape_by_name_is_the_banks_shape() -> None:
    """``object="random-<seed>"`` (a generalist's held-out shapes) is the surface the bank
    names so; a seed whose fit the quality check rejects raises that check's error."""
    from rolling_env.catalog import is_object_name, random_shape_seed
    from rolling_env.errors import FitQualityError

    assert [random_shape_seed(n) for n in ("random-12", "Random-0", "random", "random-x")] == [
        12, 0, None, None,
    ]  # fmt: skip
    assert is_object_name("random-3") and is_object_name("random") and not is_object_name("x.ply")
    bank = RollingContactEnv(object="random", random_objects=2)
    one = RollingContactEnv(object="random-1")
    assert one.unwrapped.object_names == ("random-1",)
    assert one.unwrapped.surface is bank.unwrapped.configs[1].surface
    with pytest.raises(FitQualityError, match="random-5"):  # skipped by every bank
        RollingContactEnv(object="random-5")


@pytest.mark.parametrize("env_id", ["RollingContact-Random-v1", "RollingContactGoal-Random-v1"])
def test_random_ids_pass_the_env_checker(env_id: str) -> None:
    """The Random ids (a small bank here: random_objects=2, shapes from the fit cache)."""
    env = gym.make(env_id, random_objects=2)
    assert env.unwrapped.object_names == ("random-0", "random-1")
    check_env(env.unwrapped, skip_render_check=True)
    _, info = env.reset(seed=1)
    assert info["object_index"] in (0, 1)
    vec = gym.make_vec(env_id, num_envs=4, random_objects=2)
    _, infos = vec.reset(seed=0)
    assert set(infos["object_index"].tolist()) <= {0, 1}
    vec.close()


def test_sb3_vec_env_compute_reward_reads_the_stored_infos() -> None:
    """SB3's HerReplayBuffer path: env_method("compute_reward", ..., infos) with the list of
    per-row info dicts gives the step rewards of rows on different objects."""
    from rolling_env.envs import RollingContactSB3VecEnv

    venv = RollingContactSB3VecEnv(
        6, goal_conditioned=True, seed=0, object=["carrot", "egg"], task="object"
    )
    venv.reset()
    obs, rewards, _, infos = venv.step(np.full((6, 3), 0.2, dtype=np.float32))
    assert {int(info["object_index"]) for info in infos} == {0, 1}
    again = venv.env_method(
        "compute_reward", obs["achieved_goal"], obs["desired_goal"], infos, indices=[0]
    )[0]
    np.testing.assert_array_equal(np.asarray(again, np.float32), rewards.astype(np.float32))


def test_frames_are_drawn_on_the_episode_object() -> None:
    from rolling_env.envs.rendering import _IMAGES, render_row

    from .conftest import convex_prism, peanut_prism

    env = RollingContactEnv(object=[convex_prism(), peanut_prism()], render_mode="rgb_array")
    for k in (1, 0):
        env.reset(seed=0, options={"object_index": k})
        frame = env.render()
        assert frame.ndim == 3 and env._renderer.config is env.configs[k]
    engine = env.engine
    # row 0 (object 0 now) is drawn on object 0's surface, whose image is cached by surface
    assert render_row(engine, 0).ndim == 3
    assert any(key[0] == id(env.configs[0].surface) for key in _IMAGES)
    env.close()


def test_model_table_streaming_reads_one_value_per_cache_line_and_writes_nothing() -> None:
    # bank_advance streams each group's model table into cache before its RK4 (a speed
    # measure): it must read every 8th float64 (one per 64-byte line) and leave the table as is
    table = np.arange(1.0, 21.0)
    before = table.copy()
    assert kernels._stream(table) == 1.0 + 9.0 + 17.0
    assert kernels._stream(table[:1]) == 1.0
    np.testing.assert_array_equal(table, before)
