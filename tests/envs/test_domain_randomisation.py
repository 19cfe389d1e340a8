"""Domain randomisation (issue 26): ranges, seeding, bad input, noise bounds, delay, HER.

The physics checks are independent of the implementation: scaling an object and its sphere
by the same factor leaves the chart trajectory unchanged (the kinematics are scale
invariant), a scaled fitted surface is the original's points times the factor, a geodesic
table built on the scaled surface agrees with the scaled table, a delayed env is the
undelayed one shifted by its delay.
"""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rolling_env  # noqa: F401 - registers the ids
from rolling_env.envs import RollingContactEnv, RollingContactGoalEnv
from rolling_env.envs.randomisation import INFO_KEYS, NOISE_GROUPS
from rolling_env.envs.vector_env import RollingContactVectorEnv
from rolling_env.errors import DomainRandomisationError, EnvConfigurationError
from rolling_env.geometry.scaling import scale_surface

from .conftest import convex_prism

ALL_ON = {
    "sphere_radius_range": (0.008, 0.012),
    "object_scale_range": (0.9, 1.2),
    "randomisation_levels": 3,
    "observation_noise": 0.02,
    "action_noise": 0.3,
    "max_action_delay": 2,
    "slip": True,
    "slip_speed_range": (0.02, 0.06),
}
"""Every randomisation on (small level grid: the variant set is 3 x 3 configurations)."""


def _rollout(env: gym.Env, seed: int, steps: int) -> tuple[list, list]:
    """Observations and infos of ``steps`` steps with seeded random actions."""
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, infos = [obs], [info]
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return observations, infos


def _seed_with(env: gym.Env, wanted: dict[str, float], start: int = 0) -> int:
    """The first seed from ``start`` whose reset draws the values ``wanted`` (info keys)."""
    for seed in range(start, start + 500):
        _, info = env.reset(seed=seed)
        if all(math.isclose(float(info[k]), v, rel_tol=1e-12) for k, v in wanted.items()):
            return seed
    raise AssertionError(f"no seed in 500 draws {wanted}")


# ---------------------------------------------------------------------- ranges
def test_draws_stay_in_their_ranges_and_cover_the_levels() -> None:
    env = RollingContactVectorEnv(16, seed=3, object=convex_prism(), **ALL_ON)
    radii, scales, delays, slips = [], [], [], []
    for _ in range(25):  # 400 episodes
        _, info = env.reset()
        radii.append(info["sphere_radius"])
        scales.append(info["object_scale"])
        delays.append(info["action_delay"])
        slips.append(info["slip_speed"])
        # feature 11 is R_s / (R_s + alpha) of the episode's radius and scaled surface:
        # the variant is really the one rolled on (alpha of the prism 0.15 / pi, times s);
        # the engine's noise-free row (the observation has noise on)
        alpha = 0.15 / np.pi * info["object_scale"]
        expected = info["sphere_radius"] / (info["sphere_radius"] + alpha)
        np.testing.assert_allclose(env.engine.block[:, 11], expected, rtol=1e-12)
    radii, scales = np.concatenate(radii), np.concatenate(scales)
    delays, slips = np.concatenate(delays), np.concatenate(slips)
    assert set(np.round(radii, 12)) == {0.008, 0.01, 0.012}
    assert set(np.round(scales, 12)) == {0.9, 1.05, 1.2}
    assert set(delays.tolist()) == {0, 1, 2}
    assert np.all((slips >= 0.02) & (slips <= 0.06))
    # each of 3 levels has p = 1/3 over 400 draws: expected 133, sd 9.4; < 80 is 5.6 sd off
    for values in (np.round(radii, 12), np.round(scales, 12), delays):
        _, counts = np.unique(values, return_counts=True)
        assert counts.min() > 80
    assert slips.min() < 0.025 and slips.max() > 0.055  # uniform: both ends are reached


def test_a_single_level_range_and_the_info_keys() -> None:
    env = RollingContactEnv(object=convex_prism(), sphere_radius_range=(0.009, 0.009))
    _, info = env.reset(seed=0)
    assert info["sphere_radius"] == 0.009 and info["domain_index"] == 0
    assert "object_scale" not in info and "action_delay" not in info
    assert set(INFO_KEYS) >= {"sphere_radius", "object_scale", "action_delay", "slip_speed"}


# ---------------------------------------------------------------------- seeding
def test_same_seed_same_draws_and_observations() -> None:
    a = RollingContactEnv(object=convex_prism(), **ALL_ON)
    b = RollingContactEnv(object=convex_prism(), **ALL_ON)
    obs_a, infos_a = _rollout(a, 7, 30)
    obs_b, infos_b = _rollout(b, 7, 30)
    for x, y in zip(obs_a, obs_b, strict=True):
        np.testing.assert_array_equal(x, y)  # same process, same code: identical
    for x, y in zip(infos_a, infos_b, strict=True):
        for key in ("sphere_radius", "object_scale", "action_delay", "slip_speed"):
            assert x[key] == y[key]
    other = [_rollout(a, seed, 0)[1][0] for seed in range(8)]
    assert len({(i["domain_index"], i["action_delay"], i["slip_speed"]) for i in other}) > 1


def test_vector_rows_are_single_envs_with_their_seeds() -> None:
    """Row i of a vector env reset with seeds s_i draws (and observes, with its noise) what
    a single env reset with s_i does: rows are independent draws."""
    seeds = [11, 12, 13]
    vec = RollingContactVectorEnv(3, object=convex_prism(), **ALL_ON)
    obs, info = vec.reset(seed=seeds)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (20, 3, 5)).astype(np.float32)
    vec_obs, vec_infos = [obs], [info]
    for a in actions:
        obs, _, terminated, truncated, info = vec.step(a)
        vec_obs.append(obs)
        vec_infos.append(info)
    for i, seed in enumerate(seeds):
        env = RollingContactEnv(object=convex_prism(), **ALL_ON)
        obs, info = env.reset(seed=seed)
        terminated = truncated = False
        for t in range(len(actions) + 1):
            if t > 0:
                obs, _, terminated, truncated, info = env.step(actions[t - 1, i])
            np.testing.assert_array_equal(obs, vec_obs[t][i])
            for key in ("sphere_radius", "object_scale", "action_delay", "slip_speed"):
                assert info[key] == vec_infos[t][key][i]
            if terminated or truncated:
                break
    # another seed on row 1 leaves row 0 as it was
    vec2 = RollingContactVectorEnv(3, object=convex_prism(), **ALL_ON)
    obs2, _ = vec2.reset(seed=[11, 99, 13])
    np.testing.assert_array_equal(obs2[0], vec_obs[0][0])


def test_pooled_vector_env_same_seed_same_draws() -> None:
    """The pooled sampler (``reset(seed=int)``): the same seed gives the same draws and the
    same noisy observations, through autoresets; another seed other draws."""

    def run(seed: int) -> tuple[list, list]:
        vec = RollingContactVectorEnv(8, object=convex_prism(), max_episode_steps=10, **ALL_ON)
        obs, info = vec.reset(seed=seed)
        actions = np.random.default_rng(5).uniform(-1, 1, (25, 8, 5)).astype(np.float32)
        observations, delays = [obs], [info["action_delay"]]
        for a in actions:  # 25 steps of 10-step episodes: two autoresets per row
            obs, _, _, _, info = vec.step(a)
            observations.append(obs)
            delays.append(info["action_delay"])
        return observations, delays

    obs_a, delays_a = run(21)
    obs_b, delays_b = run(21)
    for x, y in zip(obs_a, obs_b, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(np.array(delays_a), np.array(delays_b))
    _, delays_c = run(22)
    assert not np.array_equal(np.array(delays_a), np.array(delays_c))


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"sphere_radius_range": (-0.01, 0.01)}, "sphere_radius_range\\[0\\].*-0.01"),
        ({"sphere_radius_range": (0.012, 0.008)}, "reversed"),
        ({"sphere_radius_range": (float("nan"), 0.01)}, "nan"),
        ({"sphere_radius_range": (0.01, float("inf"))}, "inf"),
        ({"sphere_radius_range": 0.01}, "pair"),
        ({"object_scale_range": (0.0, 1.0)}, "object_scale_range\\[0\\].*0.0"),
        ({"object_scale_range": (1.2, 0.8)}, "reversed"),
        ({"slip": True, "slip_speed_range": (0.05, -0.01)}, "slip_speed_range\\[1\\]"),
        ({"slip_speed_range": (0.01, 0.05)}, "needs slip=True"),
        ({"observation_noise": float("nan")}, "observation_noise.*nan"),
        ({"observation_noise": {"spin": -1.0}}, "observation_noise\\['spin'\\].*-1.0"),
        ({"observation_noise": {"colour": 0.1}}, "unknown group.*colour"),
        ({"action_noise": -0.5}, "action_noise.*-0.5"),
        ({"max_action_delay": 1.5}, "max_action_delay.*1.5"),
        ({"randomisation_levels": 0}, "randomisation_levels.*0"),
        (
            {
                "object": [convex_prism()] * 11,
                "sphere_radius_range": (0.008, 0.01),
                "object_scale_range": (0.9, 1.0),
                "randomisation_levels": 5,
            },
            "11 objects x 5 scales x 5 radii = 275 variants",
        ),
    ],
)
def test_bad_ranges_are_refused_naming_the_value(kwargs: dict, named: str) -> None:
    with pytest.raises(EnvConfigurationError, match=named):
        RollingContactEnv(**{"object": convex_prism(), **kwargs})


def test_a_radius_range_beyond_the_object_is_refused() -> None:
    from rolling_env.envs.config import make_config
    from rolling_env.envs.sphere_fit import largest_sphere_radius

    largest = largest_sphere_radius(make_config(object=convex_prism()))
    top = 1.5 * largest
    with pytest.raises(DomainRandomisationError, match=f"{top!r}.*largest sphere radius"):
        RollingContactEnv(object=convex_prism(), sphere_radius_range=(0.01, top))
    # a smaller object fits a smaller sphere: the largest radius scales with the object
    with pytest.raises(DomainRandomisationError, match=r"object scale 0\.5"):
        RollingContactEnv(
            object=convex_prism(), sphere_radius=0.8 * largest, object_scale_range=(0.5, 1.0)
        )
    RollingContactEnv(object=convex_prism(), sphere_radius_range=(0.01, 0.99 * largest))


# ---------------------------------------------------------------------- noise
@pytest.mark.parametrize("goal", [False, True])
@pytest.mark.parametrize("observation", ["default", "goal_frame"])
def test_noise_keeps_observations_finite_and_in_bounds(goal: bool, observation: str) -> None:
    cls = RollingContactGoalEnv if goal else RollingContactEnv
    env = cls(object=convex_prism(), observation=observation, observation_noise=50.0)
    observations, _ = _rollout(env, 0, 40)
    for obs in observations:
        values = obs["observation"] if goal else obs
        assert np.all(np.isfinite(values))
        assert env.observation_space.contains(obs)
    # huge noise saturates: the clipped values sit on the bounds
    values = np.stack([o["observation"] if goal else o for o in observations])
    assert np.mean(np.abs(values[:, :12]) == 1.0) > 0.9


def test_noise_groups_and_their_std() -> None:
    """Noise only in the chosen group; its std is the one asked (observation units)."""
    clean = RollingContactEnv(object=convex_prism())
    noisy = RollingContactEnv(object=convex_prism(), observation_noise={"spin": 0.01})
    diffs = []
    for seed in range(40):
        a, _ = clean.reset(seed=seed)
        b, _ = noisy.reset(seed=seed)  # noise is drawn after the episode: same episode
        diffs.append(b.astype(np.float64) - a)
    diffs = np.array(diffs)
    assert np.all(diffs[:, :6] == 0.0) and np.all(diffs[:, 8:] == 0.0)
    # 80 draws of N(0, 0.01) (few clipped: cos/sin psi near +-1 are rare): sample std
    # within 25 % (its relative sd is 1/sqrt(160) = 8 %)
    assert 0.0075 < np.std(diffs[:, 6:8]) < 0.0125
    assert set(NOISE_GROUPS) >= {"object_contact", "sphere_contact", "spin", "shape"}


def test_action_noise_is_clipped_to_the_action_bounds() -> None:
    env = RollingContactEnv(object=convex_prism(), action_noise=1e3)
    env.reset(seed=0)
    env.step(np.ones(3, dtype=np.float32))
    omega = env.engine._omega[0]
    assert np.all(np.abs(omega) <= 5.0) and np.all(np.abs(omega) == 5.0)


# ---------------------------------------------------------------------- delay
def test_delay_shifts_the_trajectory_by_its_steps() -> None:
    """An env with delay d is the undelayed env shifted by d steps (zero velocity first)."""
    delayed = RollingContactEnv(object=convex_prism(), max_action_delay=3)
    seed = _seed_with(delayed, {"action_delay": 2})
    plain = RollingContactEnv(object=convex_prism())
    plain.reset(seed=seed)
    _, info = delayed.reset(seed=seed)
    start = info["state"]
    np.testing.assert_array_equal(start, plain.state)  # the delay is drawn after the episode
    actions = np.random.default_rng(1).uniform(-0.5, 0.5, (12, 3)).astype(np.float32)
    states = []
    for a in actions:
        states.append(plain.step(a)[4]["state"])
    delayed_states = [delayed.step(a)[4]["state"] for a in actions]
    for t in range(2):  # nothing moves before the first action arrives
        np.testing.assert_allclose(delayed_states[t], start, atol=1e-12)
    for t in range(len(actions) - 2):
        # the same RK4 steps from the same pose; zero-velocity steps renormalise the
        # quaternion (a few ulps): 1e-10 rad is far above that and far below a step's motion
        np.testing.assert_allclose(delayed_states[t + 2], states[t], atol=1e-10)
    assert np.max(np.abs(states[0] - start)) > 1e-4  # the actions do move the contact


# ---------------------------------------------------------------------- geometry
@pytest.mark.parametrize("model", ["paper", "exact"])
def test_a_scaled_object_with_a_scaled_sphere_rolls_the_same_chart_path(model: str) -> None:
    """Scale invariance: object x s and sphere x s, the same angular velocities, give the
    same chart states (every length scales, no angle does)."""
    env = RollingContactEnv(
        object="carrot", model=model, sphere_radius_range=(0.01, 0.011),
        object_scale_range=(1.0, 1.1), randomisation_levels=2,
    )  # fmt: skip
    base = _seed_with(env, {"sphere_radius": 0.01, "object_scale": 1.0})
    _, info = env.reset(seed=base)
    options = {"initial_state": info["state"], "goal": env.unwrapped.goal_state}
    actions = np.random.default_rng(2).uniform(-1, 1, (15, 3)).astype(np.float32)
    path_a = [env.step(a)[4]["state"] for a in actions]
    for _ in range(200):  # each reset draws a variant: until the scaled one (p = 1/4)
        _, info = env.reset(options=options)
        if info["object_scale"] == 1.1 and math.isclose(info["sphere_radius"], 0.011):
            break
    assert info["object_scale"] == 1.1 and math.isclose(info["sphere_radius"], 0.011)
    path_b = [env.step(a)[4]["state"] for a in actions]
    # 1.1 * 0.01 and 0.011 differ by an ulp and the scaled coefficients are rounded: the
    # paths agree to ~1e-13; 1e-9 rad leaves room for 15 steps of amplification
    np.testing.assert_allclose(np.array(path_b), np.array(path_a), atol=1e-9)


def test_scaled_fitted_surface_is_the_points_times_the_scale() -> None:
    from rolling_env.envs.config import resolve_object

    surface, _ = resolve_object("carrot")
    scaled = scale_surface(surface, 1.3)
    u = np.linspace(-np.pi, np.pi, 7)[:, None]
    v = np.linspace(*surface.v_range, 9)[None, :]
    # the skeleton spline through scaled knots is the scaled spline: rounding only
    np.testing.assert_allclose(scaled.point(u, v), 1.3 * surface.point(u, v), atol=1e-12)
    np.testing.assert_allclose(scaled.normal(u, v), surface.normal(u, v), atol=1e-10)
    assert scale_surface(surface, 1.0) is surface


def test_scaled_geodesic_table_matches_a_table_built_on_the_scaled_surface() -> None:
    from rolling_env.geometry.geodesic import build_geodesic_table, geodesic_distance
    from rolling_env.geometry.scaling import scaled_geodesic_table

    surface = convex_prism()
    scaled = scale_surface(surface, 1.5)
    rebuilt = build_geodesic_table(scaled)
    shared = scaled_geodesic_table(build_geodesic_table(surface), 1.5)
    rng = np.random.default_rng(0)
    u1, u2 = rng.uniform(-np.pi, np.pi, (2, 50))
    v1, v2 = rng.uniform(0.3, 2.8, (2, 50))
    a = geodesic_distance(rebuilt, u1, v1, u2, v2)
    b = geodesic_distance(shared, u1, v1, u2, v2)
    # rho is stored in float32 (~6e-8 relative) and the graph search runs on the scaled
    # metric: the two tables agree to float32 rounding, far below the table's own error
    np.testing.assert_allclose(b, a, rtol=1e-5)


# ---------------------------------------------------------------------- goal env / HER
def test_her_relabelling_stays_exact_with_randomisation() -> None:
    # noise never enters the goals: the achieved goal is that of the noise-free env
    noisy = RollingContactGoalEnv(object=convex_prism(), observation_noise=0.05)
    clean = RollingContactGoalEnv(object=convex_prism())
    for env_, seed in ((noisy, 4), (clean, 4)):
        env_.reset(seed=seed)
    for a in np.random.default_rng(3).uniform(-1, 1, (5, 3)).astype(np.float32):
        obs_n, *_ = noisy.step(a)
        obs_c, *_ = clean.step(a)
        np.testing.assert_array_equal(obs_n["achieved_goal"], obs_c["achieved_goal"])
        np.testing.assert_array_equal(obs_n["desired_goal"], obs_c["desired_goal"])
        assert not np.array_equal(obs_n["observation"], obs_c["observation"])  # noise is on
    env = RollingContactGoalEnv(object=convex_prism(), reward_type="dense", **ALL_ON)
    obs, info = env.reset(seed=4)
    achieved, infos = [], []
    for a in np.random.default_rng(3).uniform(-1, 1, (10, 5)).astype(np.float32):
        obs, reward, _, _, info = env.step(a)
        # the step reward is compute_reward of the (noise-free) goals, bit for bit
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        achieved.append(obs["achieved_goal"])
        infos.append(info)
    # relabelled: against a non-randomised env built on the episode's variant itself
    variant = RollingContactGoalEnv(
        object=scale_surface(convex_prism(), float(info["object_scale"])),
        sphere_radius=float(info["sphere_radius"]), reward_type="dense", slip=True,
    )  # fmt: skip
    a = np.array(achieved)
    d = np.repeat(a[-1:], len(a), axis=0)
    expected = variant.compute_reward(a, d, [{k: i[k] for k in ("action_cost",)} for i in infos])
    np.testing.assert_allclose(env.compute_reward(a, d, infos), expected, rtol=1e-12)
    with pytest.raises(EnvConfigurationError, match="domain_index"):
        env.compute_reward(a, d, None)


def test_check_env_passes_with_randomisation_on() -> None:
    check_env(RollingContactEnv(object=convex_prism(), **ALL_ON), skip_render_check=True)
    check_env(RollingContactGoalEnv(object=convex_prism(), **ALL_ON), skip_render_check=True)


def test_multi_object_with_scale_keeps_the_object_index() -> None:
    from .conftest import peanut_prism

    env = RollingContactEnv(
        object=[convex_prism(), peanut_prism()], object_scale_range=(0.8, 1.0),
        randomisation_levels=2, sphere_radius=0.008,
    )  # fmt: skip
    seen = set()
    for seed in range(30):
        _, info = env.reset(seed=seed)
        assert info["object_index"] == info["domain_index"] // 2
        seen.add((int(info["object_index"]), float(info["object_scale"])))
        _, info = env.reset(options={"object_index": 1})
        assert info["object_index"] == 1
    assert seen == {(0, 0.8), (0, 1.0), (1, 0.8), (1, 1.0)}
    assert env.unwrapped.object_names == env.unwrapped.engine.object_names
    assert len(env.unwrapped.object_names) == 2


# ---------------------------------------------------------------------- all off
def test_all_off_is_the_env_without_the_arguments() -> None:
    off = {
        "sphere_radius_range": None, "object_scale_range": None, "observation_noise": 0.0,
        "action_noise": 0.0, "max_action_delay": 0, "slip_speed_range": None,
    }  # fmt: skip
    a = gym.make("RollingContact-Carrot-v1", **off)
    b = gym.make("RollingContact-Carrot-v1")
    obs_a, infos_a = _rollout(a, 5, 20)
    obs_b, infos_b = _rollout(b, 5, 20)
    for x, y in zip(obs_a, obs_b, strict=True):
        np.testing.assert_array_equal(x, y)  # the same code path: identical in one process
    assert set(infos_a[-1]) == set(infos_b[-1])
    assert not set(infos_a[-1]) & set(INFO_KEYS)
    assert not a.unwrapped.engine.randomisation.active


def test_randomised_env_pickles() -> None:
    env = RollingContactEnv(object=convex_prism(), **ALL_ON)
    env.reset(seed=0)
    copy = pickle.loads(pickle.dumps(env))
    action = np.full(5, 0.3, dtype=np.float32)
    np.testing.assert_array_equal(env.step(action)[0], copy.step(action)[0])


def test_an_engine_pickled_before_randomisation_loads_with_it_off() -> None:
    from rolling_env.envs.engine import RollingContactEngine

    env = RollingContactEnv(object=convex_prism())
    env.reset(seed=0)
    state = env.engine.__getstate__()
    new_keys = {"object_configs", "randomisation", "_variants", "_dr_acts", "_dr_info"}
    old = {k: v for k, v in state.items() if k not in new_keys and not k.startswith("_dr")}
    engine = object.__new__(RollingContactEngine)
    engine.__setstate__(pickle.loads(pickle.dumps(old)))
    action = np.full(3, 0.3, dtype=np.float32)
    engine.set_actions(action, "action")
    engine.advance()
    env.step(action)
    np.testing.assert_array_equal(engine.observation(0), env.engine.observation(0))
    assert not engine.randomisation.active
