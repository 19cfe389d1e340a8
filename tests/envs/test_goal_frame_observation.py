"""``observation="goal_frame"``: the goal errors in the contact frame the action uses, and
the precision reward and tolerance setter that go with it (issue 22).

The compiled block (``kernels.goal_frame_features``) is checked against a numpy reference
written here from independent pieces: the numpy contact geometry of the exact model
(``exact.contact_geometry``), the validated numpy geodesic distance, quaternion matrices
from ``kinematics.orientation`` and scipy rotations; and against the kinematics itself
(engine steps of a roll and of a spin).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs import kernels
from rolling_env.envs.registration import VERSIONS
from rolling_env.envs.sb3_vec_env import RollingContactSB3VecEnv
from rolling_env.envs.tasks import sphere_point
from rolling_env.errors import EnvConfigurationError
from rolling_env.geometry.geodesic import geodesic_distance
from rolling_env.kinematics import exact
from rolling_env.kinematics.orientation import quaternion_to_rotation, sphere_frame

# Wide tolerances: the errors are then never clipped (5 units exceed every distance on the
# carrot: 0.25 m on the object, the whole sphere), so their lengths can be compared.
WIDE = {"object_tolerance": 0.05, "sphere_tolerance": math.pi, "spin_tolerance": math.pi}
UNITS_WIDE = np.array([0.05, 0.05, 0.01 * math.pi, 0.01 * math.pi, math.pi])
F32 = 2.0**-23  # float32 rounding of the observation, relative


def _env(task: str = "full", env_id: str = "RollingContact-Carrot-v1", **kwargs: Any) -> Any:
    return gym.make(env_id, task=task, observation="goal_frame", **kwargs)


def _block(obs: np.ndarray, task: str = "full") -> np.ndarray:
    """The goal-frame block of a Box observation (after the 14 + goal_dim values)."""
    g = {"object": 3, "contacts": 6, "full": 8}[task]
    return np.asarray(obs[kernels.N_FEATURES + g + 2 :], dtype=np.float64)


# ----------------------------------------------------------------------------- reference
def _reference(env: Any) -> dict[str, Any]:
    """The goal-frame quantities of the env's current row in numpy (metres / radians)."""
    base = env.unwrapped
    config = base.config
    surface = config.surface
    rs = config.sphere_radius
    u, v = base.pose[:2]
    goal = base.goal_state
    table = config.goals.geodesic
    geometry = exact.contact_geometry(surface, u, v)
    m11, m12, m22 = geometry.metric
    jacobian = np.array([[m11, m12], [0.0, m22]])

    def distance(a: float, b: float) -> float:
        return float(geodesic_distance(table, a, b, goal[0], goal[1]))

    d = distance(u, v)
    # the kernel's steps (0.1 mm on X along each chart line): the table's interpolated
    # distance has a piecewise gradient, so only equal steps give the same numbers; the
    # direction's meaning is tested on its own (test_object_error_points_down_...)
    h_u, h_v = kernels.GOAL_FRAME_STEP / m11, kernels.GOAL_FRAME_STEP / m22
    grad = np.array(
        [
            (distance(u + h_u, v) - distance(u - h_u, v)) / (2 * h_u),
            (distance(u, v + h_v) - distance(u, v - h_v)) / (2 * h_v),
        ]
    )
    frame_grad = np.linalg.solve(jacobian.T, grad)  # J^-T g
    object_error = -frame_grad / np.linalg.norm(frame_grad) * d
    rotation = quaternion_to_rotation(base.pose[2:])
    n = -rotation[2]
    g = sphere_point(goal[2], goal[3])
    theta = math.atan2(np.linalg.norm(np.cross(n, g)), n @ g)
    tangent = g - (n @ g) * n
    sphere_error = (rotation @ (rs * theta * tangent / np.linalg.norm(tangent)))[:2]
    axis = np.cross(g, n)
    transport = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.acos(np.clip(g @ n, -1, 1)))
    x_goal = sphere_frame(goal[2], goal[3])[0]
    image = rotation @ transport.apply(x_goal)
    phi = math.atan2(-image[1], image[0])
    spin = (goal[4] - phi + math.pi) % (2 * math.pi) - math.pi
    return {
        "object": object_error,
        "d_obj": d,
        "sphere": sphere_error,
        "spin": spin,
        "shape": rs * geometry.shape,
        "jacobian": jacobian,
        "table": table,
        "goal": goal,
    }


@pytest.fixture(scope="module")
def wide_env() -> Any:
    return _env(**WIDE)


def _random_rows(env: Any, count: int, seed: int) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """Observations and infos at ``count`` random steps of random episodes (the env is at
    that step while the caller holds it)."""
    rng = np.random.default_rng(seed)
    done = 0
    obs, info = env.reset(seed=seed)
    while done < count:
        for _ in range(int(rng.integers(1, 6))):  # a few steps apart
            obs, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 3))
            if terminated or truncated:
                obs, info = env.reset(seed=int(rng.integers(2**31)))
        done += 1
        yield obs, info


def test_block_matches_the_numpy_reference(wide_env: Any) -> None:
    env = wide_env
    for obs, info in _random_rows(env, 25, seed=3):
        ref = _reference(env)
        block = _block(obs) * np.array([*UNITS_WIDE, 1.0, 1.0, 1.0])
        # lengths: the same distances (float32 rounding of values up to ~0.25 m / 0.03 m)
        assert np.hypot(*block[:2]) == pytest.approx(info["distance_object"], rel=4 * F32)
        assert np.hypot(*block[:2]) == pytest.approx(ref["d_obj"], rel=4 * F32, abs=1e-9)
        assert np.hypot(*block[2:4]) == pytest.approx(info["distance_sphere"], rel=4 * F32)
        # object direction: J^-T of the table's chart gradient (float32 rounding)
        angle = math.atan2(
            block[0] * ref["object"][1] - block[1] * ref["object"][0], block[:2] @ ref["object"]
        )
        assert abs(angle) < 1e-5 or info["distance_object"] < 4 * kernels.GOAL_FRAME_STEP
        # sphere error and spin: the same formulas, independent code (float32 rounding)
        np.testing.assert_allclose(block[2:4], ref["sphere"], rtol=0, atol=1e-6 * 0.0314 + 1e-9)
        assert block[4] == pytest.approx(ref["spin"], abs=1e-5)
        # shape operator in the frame, squashed as k / (1 + |k|)
        shape = ref["shape"]
        np.testing.assert_allclose(block[5:], shape / (1 + np.abs(shape)), atol=1e-6)


def test_object_error_points_down_the_geodesic_distance(wide_env: Any) -> None:
    """Moving the contact by eps along the error shortens the geodesic distance by eps
    (the direction is the steepest descent and the distance a distance: |grad d| = 1)."""
    env = wide_env
    eps = 1e-3  # metres: small against the distances (> 1 cm here), over several table cells
    checked = 0
    for obs, info in _random_rows(env, 20, seed=5):
        if info["distance_object"] < 0.01:
            continue
        ref = _reference(env)
        error = _block(obs)[:2] * 0.05
        step = np.linalg.solve(ref["jacobian"], eps * error / np.linalg.norm(error))
        u, v = env.unwrapped.pose[:2]
        goal = ref["goal"]
        before = geodesic_distance(ref["table"], u, v, goal[0], goal[1])
        after = geodesic_distance(ref["table"], u + step[0], v + step[1], goal[0], goal[1])
        # |grad d| of the tabulated distance is 1 only up to its interpolation: rho is
        # multilinear between nodes 2-6 mm apart, measured 0.96-1.06 on the carrot
        assert (before - after) / eps == pytest.approx(1.0, abs=0.08)
        normal = np.array([-error[1], error[0]]) / np.linalg.norm(error)
        side = np.linalg.solve(ref["jacobian"], eps * normal)
        plus = geodesic_distance(ref["table"], u + side[0], v + side[1], goal[0], goal[1])
        minus = geodesic_distance(ref["table"], u - side[0], v - side[1], goal[0], goal[1])
        # perpendicular: no first-order change (measured <= 0.01 of eps): steepest descent
        assert abs(plus - minus) / (2 * eps) < 0.02
        checked += 1
    assert checked >= 10


def test_near_the_goal_the_error_is_the_metric_log_map() -> None:
    """Within a few mm the direction is the chart metric's M (wrap du, dv) (first-order
    log map) and the length the geodesic distance."""
    env = _env(**WIDE)
    rng = np.random.default_rng(0)
    for _ in range(10):
        x0 = np.array([rng.uniform(-3, 3), rng.uniform(0.8, 2.0), 0.2, 0.1, 0.0])
        offset = rng.normal(size=2)
        offset *= 0.02 / np.linalg.norm(offset)  # ~ 1 mm on the carrot
        goal = x0 + np.array([offset[0], offset[1], 0.0, 0.0, 0.0])
        obs, info = env.reset(seed=0, options={"initial_state": x0, "goal": goal})
        m = exact.contact_geometry(env.unwrapped.config.surface, x0[0], x0[1]).metric
        metric = np.array([m[0] * offset[0] + m[1] * offset[1], m[2] * offset[1]])
        error = _block(obs)[:2]
        angle = math.atan2(error[0] * metric[1] - error[1] * metric[0], error @ metric)
        assert abs(angle) < 0.02  # second order in the 1-2 mm offset (curvature ~ 1/10 mm)
        assert np.hypot(*error) * 0.05 == pytest.approx(info["distance_object"], rel=4 * F32)


# ----------------------------------------------------------------------------- kinematics
X0 = np.array([0.5, 1.2, 0.3, 0.4, 0.2])
GOAL = X0 + np.array([0.05, 0.03, 0.2, -0.1, 0.3])  # ~2 mm away on both bodies


@pytest.mark.parametrize("axis", [0, 1])
def test_a_roll_moves_both_contact_errors_alike(wide_env: Any, axis: int) -> None:
    """Rolling moves both contact points by the same vector of the contact plane, so the
    object and sphere errors change alike: a roll about x_g shifts both y-components (and
    not x), a roll about y_g both x-components."""
    env = wide_env
    obs0, _ = env.reset(seed=0, options={"initial_state": X0, "goal": GOAL})
    action = np.zeros(3, np.float32)
    action[axis] = 0.2  # 1 rad/s for 0.05 s: the contacts move ~0.5 mm
    obs1, *_ = env.step(action)
    change = (_block(obs1) - _block(obs0))[:4] * UNITS_WIDE[:4]
    d_object, d_sphere = change[:2], change[2:4]
    moved = np.linalg.norm(d_object)
    assert moved > 1e-4
    # equal to first order in the step: the errors are ~2 mm long and turn with the
    # frame and the log maps' Jacobians over the 0.5 mm step, a few % of it
    np.testing.assert_allclose(d_object, d_sphere, atol=0.03 * moved)
    along, across = (1, 0) if axis == 0 else (0, 1)
    assert abs(d_object[across]) < 0.03 * abs(d_object[along])
    assert abs(d_sphere[across]) < 0.03 * abs(d_sphere[along])


def test_a_spin_turns_only_the_sphere_error(wide_env: Any) -> None:
    env = wide_env
    obs0, _ = env.reset(seed=0, options={"initial_state": X0, "goal": GOAL})
    spin = 0.2 * 5.0 * 0.05  # action 0.2 of 5 rad/s for 0.05 s (radians)
    obs1, *_ = env.step(np.array([0.0, 0.0, 0.2], np.float32))
    b0, b1 = (
        _block(obs0) * np.array([*UNITS_WIDE, 1, 1, 1]),
        _block(obs1) * np.array([*UNITS_WIDE, 1, 1, 1]),
    )
    np.testing.assert_array_equal(b1[:2], b0[:2])  # the contact on the object stays
    # the sphere error turns by -spin about z_g (the sphere turns at -w_z relative to the
    # object, so the goal point on it turns back): exact up to float32 and the RK4 (1e-9)
    c, s = math.cos(-spin), math.sin(-spin)
    turned = np.array([c * b0[2] - s * b0[3], s * b0[2] + c * b0[3]])
    np.testing.assert_allclose(b1[2:4], turned, atol=1e-6 * 0.0314 + 1e-8)
    assert b1[4] - b0[4] == pytest.approx(-spin, abs=1e-5)  # the spin error by the angle


def test_spin_error_at_the_goal_contact_is_the_task_spin_error(wide_env: Any) -> None:
    env = wide_env
    rng = np.random.default_rng(1)
    for _ in range(10):
        x0 = np.array([rng.uniform(-3, 3), rng.uniform(0.8, 2.0), rng.uniform(-1.2, 1.2),
                       rng.uniform(-3, 3), rng.uniform(-3, 3)])  # fmt: skip
        goal = x0.copy()
        goal[0] += 0.3
        goal[4] = rng.uniform(-3, 3)
        obs, info = env.reset(seed=0, options={"initial_state": x0, "goal": goal})
        assert info["distance_sphere"] < 1e-12  # the same point (rounding)
        spin = _block(obs)[4] * math.pi
        assert abs(spin) == pytest.approx(info["spin_error"], abs=1e-6)


def test_spin_error_is_continuous_through_the_sphere_chart_pole(wide_env: Any) -> None:
    """Roll the sphere contact over u_s = pi/2 (where the chart's psi jumps by pi): the
    goal-centred spin error moves smoothly."""
    env = wide_env
    x0 = np.array([0.5, 1.5, 1.35, 0.0, 0.0])
    goal = np.array([0.5, 1.5, 0.0, 0.0, 0.4])
    obs, _ = env.reset(seed=0, options={"initial_state": x0, "goal": goal})
    spins, psis = [], []
    for _ in range(16):
        # w_y < 0 moves the contacts along +x_g, which is +x_s (u_s up) at psi = 0
        obs, _, terminated, _, info = env.step(np.array([0.0, -0.3, 0.0], np.float32))
        assert not terminated
        spins.append(_block(obs)[4] * math.pi)
        psis.append(info["state"][4])
    u_s = env.unwrapped.state[2]
    jumps_psi = np.abs(np.diff(np.unwrap(psis, period=10.0)))  # raw jumps
    jumps_spin = np.abs(np.diff(spins))
    assert jumps_psi.max() > 2.0, "the roll did not cross the chart pole; move the start"
    assert jumps_spin.max() < 0.1, (jumps_spin, u_s)


# ----------------------------------------------------------------------------- layout
@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("RollingContact-Carrot-v1", {"task": "contacts"}),
        ("RollingContact-Carrot-v1", {"task": "full", "slip": True}),
        ("RollingContact-Banana-v1", {"task": "object"}),
        ("RollingContact-Egg-v0", {"task": "full"}),
    ],
)
def test_default_columns_unchanged_and_block_in_bounds(env_id: str, kwargs: dict[str, Any]) -> None:
    """The goal-frame env's first columns are the default observation bit for bit (same
    rewards and infos); the block is finite and inside the declared bounds."""
    plain = gym.make(env_id, **kwargs)
    framed = gym.make(env_id, observation="goal_frame", **kwargs)
    space = framed.observation_space
    width = plain.observation_space.shape[0]
    rng = np.random.default_rng(7)
    obs_a, _ = plain.reset(seed=11)
    obs_b, _ = framed.reset(seed=11)
    for _ in range(60):
        np.testing.assert_array_equal(obs_b[:width], obs_a)
        assert space.contains(obs_b) and np.all(np.isfinite(obs_b))
        action = rng.uniform(-1, 1, plain.action_space.shape)
        obs_a, r_a, term_a, trunc_a, info_a = plain.step(action)
        obs_b, r_b, term_b, _, info_b = framed.step(action)
        assert r_a == r_b and term_a == term_b
        assert info_a["distance"] == info_b["distance"]
        if term_a or trunc_a:
            seed = int(rng.integers(1000))
            obs_a, _ = plain.reset(seed=seed)
            obs_b, _ = framed.reset(seed=seed)
    task = kwargs["task"]
    uses = {"object": (False, False), "contacts": (True, False), "full": (True, True)}[task]
    assert space.shape[0] == width + kernels.goal_frame_width(*uses)
    assert np.all(space.high[width:-3] == kernels.GOAL_FRAME_CLIP)
    assert np.all(space.high[-3:] == 1.0)


def test_errors_are_clipped_to_five_tolerances_keeping_direction() -> None:
    env = _env("contacts")
    wide = _env("contacts", **WIDE)
    obs, _ = env.reset(seed=2)
    obs_wide, _ = wide.reset(seed=2)
    for j, unit, wide_unit in ((0, 0.005, 0.05), (2, 0.003, 0.01 * math.pi)):
        tight, loose = _block(obs, "contacts")[j : j + 2], _block(obs_wide, "contacts")[j : j + 2]
        length = np.hypot(*loose) * wide_unit / unit
        expected = loose / np.hypot(*loose) * min(length, kernels.GOAL_FRAME_CLIP)
        np.testing.assert_allclose(tight, expected, rtol=1e-5)


def test_goal_variant_keeps_compute_reward_exact() -> None:
    env = gym.make(
        "RollingContactGoal-Carrot-v1", task="full", observation="goal_frame", precision_bonus=1.0
    )
    obs, _ = env.reset(seed=4)
    width = kernels.N_FEATURES + kernels.goal_frame_width(True, True)
    assert obs["observation"].shape == (width,)
    assert obs["achieved_goal"].shape == obs["desired_goal"].shape == (8,)
    assert env.observation_space.contains(obs)
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, reward, terminated, _, info = env.step(rng.uniform(-1, 1, 3))
        assert env.observation_space.contains(obs)
        again = env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert again == reward  # bit for bit: the goals carry all the reward needs
        if terminated:
            obs, _ = env.reset(seed=int(rng.integers(1000)))
    plain = gym.make("RollingContactGoal-Carrot-v1", task="full", precision_bonus=1.0)
    obs_p, _ = plain.reset(seed=4)
    obs_f, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs_f["observation"][: kernels.N_FEATURES], obs_p["observation"])
    np.testing.assert_array_equal(obs_f["desired_goal"], obs_p["desired_goal"])


def test_batched_and_multi_object_rows_equal_single_envs() -> None:
    single = _env("contacts", env_id="RollingContact-Egg-v1")
    obs_single, _ = single.reset(seed=9)
    venv = RollingContactSB3VecEnv(
        3, seed=0, object=["carrot", "egg"], task="contacts", observation="goal_frame",
        **VERSIONS["v1"],
    )  # fmt: skip
    engine = venv.engine
    engine.seed_rows([9, 9, 9])
    engine.reset(options={"object_index": 1})
    np.testing.assert_array_equal(engine.observations()[1], obs_single)
    action = np.array([0.3, -0.2, 0.1], np.float32)
    engine.set_actions(np.tile(action, (3, 1)))
    engine.step()
    obs_single, *_ = single.step(action)
    np.testing.assert_array_equal(engine.observations()[1], obs_single)


# ----------------------------------------------------------------------------- reward
def _precision(info: dict[str, Any], tolerances: tuple[float, float, float]) -> float:
    rs = 0.01
    terms = (info["distance_object"], info["distance_sphere"], rs * info["spin_error"])
    return float(np.mean([1.0 - d / t for d, t in zip(terms, tolerances, strict=True)]))


def test_precision_bonus_grades_success_by_depth() -> None:
    """reward(precision_bonus=b) - reward(0) = b * mean(1 - d_i / t_i) at success steps,
    0 elsewhere; the default leaves the reward bit for bit."""
    kwargs = {"task": "full", "env_id": "RollingContact-Carrot-v1"}
    with_bonus = _env(**kwargs, precision_bonus=2.0)
    without = _env(**kwargs)
    x0 = np.array([0.5, 1.2, 0.3, 0.4, 0.2])
    goal = x0 + np.array([0.02, 0.01, 0.05, -0.05, 0.1])  # inside the tight tolerances
    tolerances = (0.005, 0.01 * 0.3, 0.01 * 0.2)
    rng = np.random.default_rng(3)
    successes = failures = 0
    with_bonus.reset(seed=0, options={"initial_state": x0, "goal": goal})
    without.reset(seed=0, options={"initial_state": x0, "goal": goal})
    for _ in range(40):
        action = rng.uniform(-0.3, 0.3, 3)
        _, r_b, _, _, info = with_bonus.step(action)
        _, r_0, _, _, info_0 = without.step(action)
        assert info["distance"] == info_0["distance"]
        if info["is_success"]:
            successes += 1
            assert 0.0 <= _precision(info, tolerances) <= 1.0
            # difference of two rewards ~1: float64 rounding
            assert r_b - r_0 == pytest.approx(2.0 * _precision(info, tolerances), abs=1e-12)
        else:
            failures += 1
            assert r_b == r_0
    assert successes > 3 and failures > 3


# ----------------------------------------------------------------------------- setter
def test_set_tolerances_changes_success_not_the_observation_units() -> None:
    env = _env("contacts")
    x0 = np.array([0.5, 1.2, 0.3, 0.4, 0.2])
    goal = x0 + np.array([0.2, 0.1, 0.2, 0.0, 0.0])  # ~ 8 mm / 2 mm: loose, not tight
    obs, info = env.reset(seed=0, options={"initial_state": x0, "goal": goal})
    assert not info["is_success"]
    env.unwrapped.set_tolerances(object_tolerance=0.01, sphere_tolerance=1.0)
    obs_loose, info = env.reset(seed=0, options={"initial_state": x0, "goal": goal})
    assert info["is_success"]
    np.testing.assert_array_equal(obs_loose, obs)  # the units stay the constructed ones
    assert env.unwrapped.config.object_tolerance == 0.01
    with pytest.raises(EnvConfigurationError, match="sphere_radius"):
        env.unwrapped.set_tolerances(sphere_radius=0.02)
    with pytest.raises(EnvConfigurationError, match="object_tolerance"):
        env.unwrapped.set_tolerances(object_tolerance=-1.0)


def test_sb3_env_method_sets_tolerances_for_all_rows() -> None:
    venv = RollingContactSB3VecEnv(4, seed=0, object="carrot", task="contacts", **VERSIONS["v1"])
    venv.reset()
    assert venv.env_method("set_tolerances", object_tolerance=0.02) == [None] * 4
    assert venv.get_attr("config")[0].object_tolerance == 0.02
    assert venv.engine.consts[kernels.C_TOLERANCE] == 0.02


def test_pickled_env_keeps_its_units_and_tolerances() -> None:
    import pickle

    env = _env("contacts").unwrapped
    env.reset(seed=1)
    env.set_tolerances(object_tolerance=0.01)
    copy = pickle.loads(pickle.dumps(env))
    action = np.array([0.2, -0.1, 0.3], np.float32)
    obs, reward, *_ = env.step(action)
    obs_copy, reward_copy, *_ = copy.step(action)
    np.testing.assert_array_equal(obs_copy, obs)
    assert reward_copy == reward
    assert copy.engine.consts[kernels.C_OBS_OBJECT] == 0.005  # the constructed units
    assert copy.engine.consts[kernels.C_TOLERANCE] == 0.01
