"""The v2 envs on the whole closed surface (rolling_env/envs/atlas_engine.py): the Gymnasium
API, the step against the compiled atlas roller, rolling over poles and caps with chart
switches, whole-surface starts and goals, bounds, compute_reward and relabelled goals on the
pairwise geodesic, single == vector row."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.spatial.transform import Rotation

import rolling_env  # noqa: F401 - registers the ids
from rolling_env.envs import atlas_kernels as ak
from rolling_env.envs.atlas_config import contact_frames
from rolling_env.envs.atlas_engine import AtlasEngine
from rolling_env.envs.engine import RollingContactEngine
from rolling_env.envs.registration import ATLAS_VERSIONS
from rolling_env.errors import EnvConfigurationError, PointCloudFileError
from rolling_env.geometry.atlas_geodesic import Contacts, atlas_distance
from rolling_env.kinematics.atlas_kernels import AtlasState, CompiledAtlasRoller
from rolling_env.kinematics.exact import contact_geometry

V2 = ATLAS_VERSIONS["v2"]


def _env(object_name: str = "capsule", goal: bool = False, **kwargs):
    env_id = "RollingContactGoal-v2" if goal else "RollingContact-v2"
    return gym.make(env_id, object=object_name, **kwargs)


@pytest.mark.parametrize("goal", [False, True])
@pytest.mark.parametrize("task", ["contacts", "full"])
def test_check_env_on_the_v2_ids(goal, task):
    env = _env("ellipsoid", goal, task=task)
    check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.unwrapped.engine, AtlasEngine)


def test_v2_ids_are_registered_and_v1_keeps_its_engine():
    for env_id in ("RollingContact-v2", "RollingContactGoal-v2", "RollingContact-Egg-v2"):
        assert env_id in gym.registry
        assert gym.registry[env_id].kwargs["geometry"] == "atlas"
    assert gym.registry["RollingContact-v2"].kwargs["object"] == "egg"
    v1 = gym.make("RollingContact-Egg-v1")
    assert isinstance(v1.unwrapped.engine, RollingContactEngine)
    assert v1.observation_space.shape == (20,)  # v1's layout, untouched


def test_unsupported_arguments_are_refused_by_name():
    with pytest.raises(EnvConfigurationError, match="max_goal_distance"):
        _env("capsule", max_goal_distance=0.05)
    with pytest.raises(EnvConfigurationError, match="object_scale_range"):
        _env("capsule", object_scale_range=(0.9, 1.1))
    with pytest.raises(EnvConfigurationError, match="object of an atlas env"):
        _env(42)
    # any other name is a scan's file, which must exist
    with pytest.raises(PointCloudFileError, match="no-such-shape' does not exist"):
        _env("no-such-shape")


def test_a_step_is_the_compiled_roller_step():
    """The env's contact after a step equals CompiledAtlasRoller.step of the same state and
    scaled action (the same kernel: identical numbers)."""
    env = _env("capsule", task="full")
    engine = env.unwrapped.engine
    env.reset(seed=3)
    roller = CompiledAtlasRoller(engine.config.atlas, 0.01, 0.05, 1)
    rng = np.random.default_rng(0)
    for _ in range(30):
        before = engine.state(0)
        state = AtlasState(
            np.array([int(before[0])]), before[1:2].copy(), before[2:3].copy(), before[None, 3:]
        )
        action = rng.uniform(-1, 1, 3).astype(np.float32)
        env.step(action)
        expected = roller.step(state, np.float64(action)[None] * 5.0).state
        after = engine.state(0)
        assert after[0] == expected.chart[0]
        np.testing.assert_array_equal(after[1:3], [expected.a[0], expected.b[0]])
        np.testing.assert_array_equal(after[3:], expected.quaternion[0])


def _roll_over(object_name: str, start: np.ndarray, omega_world: np.ndarray, steps: int):
    """Roll with a fixed world angular velocity (rad/s): each step's action is it in the
    current chart's contact frame (the action frame turns at a switch)."""
    env = _env(object_name, task="full")
    engine = env.unwrapped.engine
    obs, _ = env.reset(seed=0, options={"initial_state": start})
    observations, switches, charts = [obs], [], [int(start[0])]
    for _ in range(steps):
        s = engine.state(0)
        _, frame, _ = contact_frames(engine.config, np.array([int(s[0])]), s[1:2], s[2:3])
        action = frame[0] @ omega_world / 5.0  # max_angular_speed
        obs, _, terminated, _, info = env.step(action)
        observations.append(obs)
        switches.append(int(info["chart_switches"]))
        charts.append(int(info["state"][0]))
        assert not terminated
    return engine, np.array(observations), np.array(switches), np.array(charts)


@pytest.mark.parametrize("object_name", ["ellipsoid", "capsule"])
def test_rolling_over_the_poles_switches_charts_and_stays_continuous(object_name):
    """Rolling about the world x axis from the tube's side runs along the y-z meridian over
    both poles: at least 3 switches visiting every chart, and the chart-free features move
    at a switch step no more than at the other steps (the contact's 3-D state is carried
    across; only the frame-dependent values jump)."""
    engine = _env(object_name).unwrapped.engine
    tube = engine.config.atlas.charts[0]
    lo, hi = tube.trusted
    q = Rotation.from_euler("x", 180, degrees=True).as_quat(scalar_first=True)
    start = np.array([0.0, 0.5 * math.pi, 0.5 * (lo + hi), *q])  # u = pi/2: the +y side
    _, obs, switches, charts = _roll_over(object_name, start, np.array([4.0, 0.0, 0.0]), 200)
    assert switches.sum() >= 3 and set(charts) == {0, 1, 2}
    free = np.r_[0:15, 17:19]  # point, normal, n_s, R, curvatures
    jumps = np.abs(np.diff(obs[:, free], axis=0)).max(axis=1)
    at_switch = jumps[switches > 0]
    elsewhere = jumps[switches == 0]
    # a switch changes no chart-free value: its step moves them as an ordinary step does
    # (10 % above the largest ordinary step: the per-step motion varies with curvature)
    assert at_switch.max() <= 1.1 * elsewhere.max()
    # the contact point stays on the meridian plane x = 0 (x constant to float32 rounding
    # of the feature, 6e-8 of the size; the feature's centre is the mesh's bounding box)
    size = engine.config.geometry.size
    assert np.ptp(obs[:, 0]) * size < 1e-8
    assert obs[:, 2].max() * size > 0.99 * engine.config.geometry.mesh.mesh.vertices[:, 2].max()


def test_starts_and_goals_are_uniform_by_area_over_the_caps_too():
    """On the capsule (radius r = 16 mm, cylinder L = 30 mm, centred) the hemispheres hold
    2r / (2r + L) of the area; sampled starts and goals (the same sampler) land there at
    that rate (binomial: 20000 draws, std 0.0035; 0.015 allows 4 std plus the flat mesh's
    area bias, < 0.2 % at its 2 mm edges) and are not the same contacts."""
    engine = _env("capsule").unwrapped.engine
    starts, goals = engine._sample(20_000, np.random.default_rng(0))
    for states in (starts, goals):
        points, _, _ = contact_frames(
            engine.config, states[:, 0].astype(np.int64), states[:, 1], states[:, 2]
        )
        on_caps = np.mean(np.abs(points[:, 2]) > 0.015)
        assert abs(on_caps - 32 / 62) < 0.015
        # every chart is used, the caps' charts included
        assert set(np.unique(states[:, 0]).astype(int)) == {0, 1, 2}
    assert not np.any(np.all(starts[:, :3] == goals[:, :3], axis=1))
    # goals are spread over the surface, not a few sites: (almost) all distinct points
    assert len(np.unique(goals[:, 1:3], axis=0)) == len(goals)


@pytest.mark.parametrize("object_name", ["capsule", "torus", "egg"])
def test_long_random_runs_stay_in_bounds_without_nan(object_name):
    from rolling_env.envs.vector_env import RollingContactVectorEnv

    venv = RollingContactVectorEnv(32, seed=1, object=object_name, task="full", **V2)
    obs, _ = venv.reset(seed=1)
    space = venv.single_observation_space
    rng = np.random.default_rng(2)
    switches = 0
    for _ in range(300):
        obs, reward, _, _, info = venv.step(rng.uniform(-1, 1, (32, 3)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert np.all(obs >= space.low) and np.all(obs <= space.high)
        assert not np.any(info["left_surface"])  # a closed surface has no edge
        switches += int(info["chart_switches"].sum())
    if object_name != "torus":  # the one-chart torus never switches
        assert switches > 0


def _points(atlas, states):
    """Contacts of state rows ``[chart, a, b, ...]`` with points and normals from the numpy
    charts (rolling_env.kinematics.exact: independent of the env's compiled chart jets)."""
    chart = states[:, 0].astype(np.int64)
    point, normal = np.empty((len(states), 3)), np.empty((len(states), 3))
    for k in np.unique(chart):
        mine = chart == k
        g = contact_geometry(atlas.charts[k], states[mine, 1], states[mine, 2])
        point[mine], normal[mine] = g.point, g.frame[:, 2]
    return Contacts(chart, states[:, 1], states[:, 2], point, normal=normal)


def test_compute_reward_is_the_step_reward():
    env = _env("capsule", goal=True, task="full")
    unwrapped = env.unwrapped
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(40):
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, 3))
        again = unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert again == reward
    # a goal at the achieved contact succeeds: the same located contact, so the object term
    # is the local arc of a zero chord, 0; the sphere and spin terms of equal encodings are
    # atan2 of a cross product of rounding size (measured 7e-20 m in total; 1e-12 m bound)
    achieved = np.stack([obs["achieved_goal"]] * 3)
    rewards = unwrapped.compute_reward(achieved, achieved, [info] * 3)
    distance, success = unwrapped.engine.goal_distances(achieved, achieved)
    assert np.all(np.isfinite(rewards)) and np.all(success) and np.all(distance < 1e-12)


@pytest.mark.parametrize("task", ["object", "full"])
def test_relabelled_goals_get_the_step_reward_of_an_env_with_that_goal(task):
    """HER: two envs roll from one start with the same actions (the dynamics does not read
    the goal: the same poses bit for bit), one towards goal A, one towards goal B anywhere
    on the surface. compute_reward of the first env's achieved goal against B's desired
    goal is the second env's step reward exactly (one definition, encoded_terms, on the
    same float32 encodings), so a relabelled goal gets the true geodesic. Goals taken from
    the episode's own achieved goals (HER's "future") are as finite."""
    env_a, env_b = _env("capsule", goal=True, task=task), _env("capsule", goal=True, task=task)
    env_a.reset(seed=1)
    start = env_a.unwrapped.engine.state(0)
    env_b.reset(seed=2)
    goal_b = env_b.unwrapped.engine.goal_states[0].copy()
    env_a.reset(options={"initial_state": start})
    env_b.reset(options={"initial_state": start, "goal": goal_b})
    rng = np.random.default_rng(1)
    achieved_goals, infos = [], []
    for _ in range(40):
        action = rng.uniform(-1, 1, 3)
        obs_a, _, _, _, info_a = env_a.step(action)
        obs_b, reward_b, _, _, _ = env_b.step(action)
        np.testing.assert_array_equal(obs_a["achieved_goal"], obs_b["achieved_goal"])
        relabelled = env_a.unwrapped.compute_reward(
            obs_a["achieved_goal"], obs_b["desired_goal"], info_a
        )
        assert relabelled == reward_b
        achieved_goals.append(obs_a["achieved_goal"])
        infos.append(info_a)
    achieved = np.array(achieved_goals)
    future = achieved[::-1].copy()  # every step relabelled with another step's contact
    rewards = env_a.unwrapped.compute_reward(achieved, future, infos)
    distance, _ = env_a.unwrapped.engine.goal_distances(achieved, future)
    assert np.all(np.isfinite(rewards)) and np.all(np.isfinite(distance))
    assert distance.max() > 0.0


def test_the_object_distance_is_atlas_distance_between_the_contacts():
    """info["distance_object"] (the log map's length in the compiled pass) is the numpy
    atlas_distance between the contact and the goal contact, over the episode and from a
    goal on another chart. Tolerance 1e-12 m: the env's points come from the compiled chart
    jets, these from the numpy charts (rolling_env.kinematics.exact), the same formulas
    rounded differently (~1e-17 m on a 3 cm object); the lookup is continuous in the point
    (the interpolation weights move by ~1e-17 m / 2 mm edges times distances of centimetres);
    measured: identical here, the bound is for other platforms' rounding."""
    env = _env("capsule", task="object")
    engine = env.unwrapped.engine
    geo = engine.config.geometry.geodesics
    atlas = engine.config.atlas
    goal = np.array([1.0, 0.2, -0.1, 1.0, 0.0, 0.0, 0.0])  # on a cap: any contact
    _, info = env.reset(seed=3, options={"goal": goal})
    rng = np.random.default_rng(3)
    distances, expected = [], []
    for _ in range(40):
        state = engine.state(0)[None]
        d = atlas_distance(geo, _points(atlas, state), _points(atlas, goal[None]))[0]
        distances.append(float(info["distance_object"]))
        expected.append(d)
        _, _, _, _, info = env.step(rng.uniform(-1, 1, 3))
    np.testing.assert_allclose(distances, expected, rtol=0, atol=1e-12)
    assert max(expected) > 0.02  # far from the goal too (metres)


def test_a_goal_at_any_contact_and_the_start_there_succeeds():
    """options["goal"] takes any contact inside its chart: a start at the goal's contact is
    at distance 0 and succeeds; the same 3-D contact given in another chart is the same
    goal (the distance does not depend on the chart)."""
    env = _env("capsule", task="object")
    engine = env.unwrapped.engine
    goal = np.array([0.0, 1.3, 2.5, 1.0, 0.0, 0.0, 0.0])  # the tube chart, over the upper cap
    _, info = env.reset(options={"initial_state": goal, "goal": goal})
    assert float(info["distance_object"]) == 0.0 and info["is_success"]
    np.testing.assert_array_equal(engine.goal_states[0], goal)
    # the same point in the upper cap's chart (the atlas's inverse): the same distances
    atlas = engine.config.atlas
    point = contact_geometry(atlas.charts[0], np.array([1.3]), np.array([2.5])).point[0]
    coords = atlas.coordinates(2, point)
    assert coords.margin > 0.0  # the tube chart's end overlaps the cap's chart there
    other = np.array([2.0, coords.a, coords.b, 1.0, 0.0, 0.0, 0.0])
    start = np.array([1.0, 0.2, -0.1, 1.0, 0.0, 0.0, 0.0])  # on the lower cap
    _, info_1 = env.reset(options={"initial_state": start, "goal": goal})
    _, info_2 = env.reset(options={"initial_state": start, "goal": other})
    assert float(info_1["distance_object"]) > 0.03  # across the object (metres)
    # the two charts' points of one contact differ by rounding (~1e-17 m), which the
    # lookup passes on about unamplified: 1e-12 m
    assert float(info_1["distance_object"]) == pytest.approx(
        float(info_2["distance_object"]), abs=1e-12
    )


def test_the_goal_frame_errors_have_the_distances_lengths():
    """The object and sphere errors are as long as distance_object and distance_sphere in
    tolerances where not clipped (the same log map and arc as the distances)."""
    env = _env("ellipsoid", task="contacts")
    obs, info = env.reset(seed=9)
    rng = np.random.default_rng(9)
    g = 6
    for _ in range(60):
        block = obs[22 + g :]
        d_obj = float(info["distance_object"]) / 0.005
        if d_obj < 4.9:  # float32 observation: relative 1e-6
            assert np.hypot(*block[:2]) == pytest.approx(d_obj, rel=1e-5)
        d_sph = float(info["distance_sphere"]) / (0.01 * 0.3)
        if d_sph < 4.9:
            assert np.hypot(*block[2:4]) == pytest.approx(d_sph, rel=1e-5)
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, 3))


def _random_rotation(rng):
    return Rotation.random(random_state=rng).as_matrix()


def _transport(a, n, b):
    """``b`` turned by the smallest rotation taking unit ``a`` to unit ``n`` (scipy)."""
    axis = np.cross(a, n)
    angle = math.atan2(np.linalg.norm(axis), np.dot(a, n))
    if np.linalg.norm(axis) < 1e-15:
        return b
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).apply(b)


def test_spin_error_matches_an_independent_transport_with_another_tangent():
    """spin_error against scipy rotations, with a random tangent e at the goal's sphere
    contact (the kernel takes its own): the error does not depend on e."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        r_a, r_d = _random_rotation(rng), _random_rotation(rng)
        ns_a, ns_d = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        n_a, n_d = -r_a @ ns_a, -r_d @ ns_d
        e = np.cross(ns_d, rng.normal(size=3))
        e /= np.linalg.norm(e)
        s = r_a @ _transport(ns_d, ns_a, e)
        w = _transport(n_d, n_a, r_d @ e)
        expected = math.atan2(np.dot(n_a, np.cross(w, s)), np.dot(w, s))
        got = ak.spin_error(tuple(r_a.ravel()), tuple(n_a), tuple(ns_a), tuple(r_d.ravel()),
                            tuple(n_d), tuple(ns_d))  # fmt: skip
        assert got == pytest.approx(expected, abs=1e-9)


def test_spin_error_at_the_goal_contact_is_the_turn_about_the_normal():
    """Start at the goal's contacts with the sphere turned by beta about the normal: the
    full task's spin_error is |beta| and nothing else differs."""
    env = _env("capsule", task="full")
    site = np.array([1.0, 0.25, -0.15])  # any contact (here on the lower cap)
    q = Rotation.from_euler("xz", [170, 20], degrees=True)
    beta = 0.4
    turned = Rotation.from_euler("z", beta) * q  # A' = R_z(beta) A: about z_g
    goal = np.array([*site, *q.as_quat(scalar_first=True)])
    start = np.array([*site, *turned.as_quat(scalar_first=True)])
    _, info = env.reset(options={"initial_state": start, "goal": goal})
    assert float(info["spin_error"]) == pytest.approx(beta, abs=1e-9)
    assert float(info["distance_sphere"]) < 1e-9
    assert float(info["distance_object"]) == 0.0  # the same contact: the local arc, 0


def test_single_env_equals_a_vector_row():
    from rolling_env.envs.vector_env import RollingContactVectorEnv

    seeds = [11, 12, 13]
    venv = RollingContactVectorEnv(3, object="capsule", task="full", **V2)
    v_obs, _ = venv.reset(seed=seeds)
    singles = [_env("capsule", task="full") for _ in seeds]
    s_obs = [env.reset(seed=s)[0] for env, s in zip(singles, seeds, strict=True)]
    rng = np.random.default_rng(0)
    for _ in range(50):
        np.testing.assert_array_equal(v_obs, np.stack(s_obs))
        actions = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
        v_obs, v_rew, v_term, v_trunc, _ = venv.step(actions)
        outs = [env.step(a) for env, a in zip(singles, actions, strict=True)]
        s_obs = [o[0] for o in outs]
        np.testing.assert_array_equal(v_rew, [o[1] for o in outs])
        if np.any(v_term | v_trunc):
            break


def test_reset_options_are_checked():
    env = _env("capsule")
    with pytest.raises(EnvConfigurationError, match="initial_state"):
        env.reset(options={"initial_state": [9, 0, 0, 1, 0, 0, 0]})
    with pytest.raises(EnvConfigurationError, match=r"goal.*index in \[0, 2\].*5\.0"):
        env.reset(options={"goal": [5, 0.1, 0.0, 1, 0, 0, 0]})
    with pytest.raises(EnvConfigurationError, match=r"goal.*trusted region.*chart 1.*40\.0"):
        env.reset(options={"goal": [1, 40.0, 0.0, 1, 0, 0, 0]})  # far outside the cap
    with pytest.raises(EnvConfigurationError, match="no chart of the atlas holds"):
        env.unwrapped.engine.goal_distances(np.zeros(6), np.full(6, 0.5))  # the centre


def test_sb3_vec_env_and_pickling_run_the_atlas_engine():
    import pickle

    pytest.importorskip("stable_baselines3")
    from rolling_env.envs import RollingContactSB3VecEnv

    venv = RollingContactSB3VecEnv(4, seed=0, goal_conditioned=True, object="capsule", **V2)
    assert isinstance(venv.engine, AtlasEngine)
    obs = venv.reset()
    venv.step_async(np.zeros((4, 3)))
    obs, reward, _, infos = venv.step_wait()
    rewards = venv.env_method("compute_reward", obs["achieved_goal"], obs["desired_goal"], infos)
    np.testing.assert_array_equal(np.float32(rewards[0]), reward)  # SB3 rewards: float32
    again = venv.env_method("relabel_observations", obs["observation"], obs["desired_goal"])
    np.testing.assert_allclose(again[0], obs["observation"], rtol=0, atol=2e-5)
    engine = pickle.loads(pickle.dumps(venv.engine))
    engine.set_actions(np.zeros((4, 3)))
    venv.engine.set_actions(np.zeros((4, 3)))
    engine.advance()
    venv.engine.advance()
    np.testing.assert_array_equal(engine.block, venv.engine.block)


@pytest.mark.parametrize("object_name", ["capsule", "ellipsoid"])
def test_rolling_along_the_object_error_reaches_the_goal_over_the_caps(object_name):
    """The goal-frame object error is the direction to roll in, in the action's frame: the
    law ``w_x = e_y, w_y = -e_x`` (rolling about x_g moves the contact along y_g, about
    y_g along -x_g) takes the contact to goals anywhere on the surface, across charts, and
    holds it there (task "object": success within the 5 mm tolerance)."""
    env = _env(object_name, task="object")
    reached = 0
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        for _ in range(200):
            e_x, e_y = obs[22 + 3 : 22 + 5]
            action = np.clip(np.array([e_y, -e_x, 0.0]) / 2.0, -1.0, 1.0)
            obs, _, terminated, _, info = env.step(action)
            assert not terminated
        reached += bool(info["is_success"])
        assert float(info["distance_object"]) < 0.005
    assert reached == 6


def test_an_atlas_with_a_boundary_ends_the_episode_as_left_surface():
    """The capsule without its lower cap has a boundary: rolling down over the tube's open
    end ends the episode with left_surface (and the penalty); the closed capsule never
    does (test_long_random_runs_...)."""
    from rolling_env.atlas import Atlas, capsule_atlas

    closed = capsule_atlas(16e-3, 30e-3, centre=(0.0, 0.0, -15e-3))
    tube, _, upper = closed.charts
    atlas = Atlas([tube, upper], closed.enter_margin, closed.leave_margin)
    env = gym.make("RollingContact-v2", object=atlas, task="object")
    engine = env.unwrapped.engine
    q = Rotation.from_euler("x", 180, degrees=True).as_quat(scalar_first=True)
    lo, hi = tube.trusted
    env.reset(seed=0, options={"initial_state": [0.0, 0.5 * math.pi, 0.5 * (lo + hi), *q]})
    for _ in range(200):
        s = engine.state(0)
        _, frame, _ = contact_frames(engine.config, np.array([int(s[0])]), s[1:2], s[2:3])
        # about -x: the contact on the +y side runs down (towards -z), to the open end
        _, reward, terminated, _, info = env.step(frame[0] @ np.array([-4.0, 0.0, 0.0]) / 5.0)
        if terminated:
            break
    assert terminated and info["left_surface"] and not info["singular"]
    assert reward < -100.0  # off_surface_penalty (200) subtracted


def test_set_tolerances_changes_success_not_the_observation_units():
    env = _env("capsule", task="object")
    obs, info = env.reset(seed=4)
    d = float(info["distance_object"])
    assert not info["is_success"]
    env.unwrapped.set_tolerances(object_tolerance=1.5 * d)
    obs2, _, _, _, info2 = env.step(np.zeros(3, np.float32))  # no motion: same contact
    assert info2["is_success"]
    np.testing.assert_array_equal(obs2[25:27], obs[25:27])  # goal-frame units kept


def test_the_torus_inner_side_is_singular_for_a_large_sphere():
    """A 25 mm sphere on the torus (tube radius 14 mm, inner equator curvature -1/21 mm):
    1 + R_s k_1 = -0.19 on the inner equator, so random rolling reaches the stop margin
    0.02 there; those episodes end as singular, never as left_surface, never with NaN."""
    from rolling_env.envs.vector_env import RollingContactVectorEnv

    venv = RollingContactVectorEnv(
        64, seed=3, object="torus", task="object", sphere_radius=0.025, **V2
    )
    venv.reset(seed=3)
    rng = np.random.default_rng(3)
    singular = 0
    for _ in range(200):
        obs, reward, terminated, _, info = venv.step(rng.uniform(-1, 1, (64, 3)))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert not np.any(info["left_surface"])
        assert np.all(info["singular"] <= terminated)
        singular += int(np.sum(info["singular"]))
        # feature 17 is s = k / (1 + |k|), k = R_s k_1, so k = s / (1 - |s|): the rows
        # still running keep their margin 1 + k above the stop (float32: 1e-4)
        margin = 1.0 + obs[:, 17] / (1.0 - np.abs(obs[:, 17]))
        assert np.all(margin[~terminated] >= 0.02 - 1e-4)
    assert singular > 0


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_the_builtin_objects_roll_anywhere_on_their_blended_atlases(name: str) -> None:
    """RollingContact-{Carrot,Banana,Egg}-v2 (the shipped blended atlases): random full-speed
    actions for 400 steps of 64 envs (about 1.5-2.5 mm per step, more than the charts'
    overlap: the steps are split as atlas_rolling.SUBSTEP_SPLITS says) never leave the
    surface and never give a non-finite value; episodes end singular only on the carrot,
    whose fitted thin-end cap has dents a 10 mm sphere cannot follow
    (tests/geometry/test_fitted_atlas_curvature.py)."""
    venv = gym.make_vec(
        f"RollingContact-{name.capitalize()}-v2", num_envs=64,
        vectorization_mode="vector_entry_point",
    )  # fmt: skip
    venv.reset(seed=5)
    rng = np.random.default_rng(5)
    switches = singular = 0
    for _ in range(400):
        obs, reward, _, _, info = venv.step(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        assert not np.any(info["left_surface"])
        switches += int(np.sum(info["chart_switches"]))
        singular += int(np.sum(info["singular"]))
    assert switches > 50  # the contacts do cross between the tube and the caps
    if name != "carrot":
        assert singular == 0
    venv.close()


def test_a_scan_file_is_a_v2_object(tmp_path, monkeypatch) -> None:
    """A user's scan (here another 20k-point scan of the egg, seed 1, saved as .npy: not the
    shipped cloud, so it is fitted) as ``object=``: fitted as a blended atlas by
    resolve_atlas into the cache, then rolled like a built-in; the same file again in the
    process reuses the atlas (no second fit)."""
    from rolling_env.envs import atlas_config
    from rolling_env.geometry.cache import CACHE_ENV_VAR
    from rolling_env.geometry.objects import builtin_object

    monkeypatch.setenv(CACHE_ENV_VAR, str(tmp_path / "cache"))
    scan = tmp_path / "my_egg.npy"
    np.save(scan, builtin_object("egg", seed=1, n_points=20_000).points)
    env = gym.make("RollingContact-v2", object=str(scan))
    assert list((tmp_path / "cache").glob("atlas-*.npz"))  # the fit was cached
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward) and not info["left_surface"]
        if terminated or truncated:
            env.reset()
    atlas = env.unwrapped.engine.config.geometry.atlas
    assert atlas_config.resolve_atlas_object(scan)[0] is atlas
    env.close()
