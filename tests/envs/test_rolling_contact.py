"""The single envs: compliance, dynamics, episode ends, determinism and bad input."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rolling_env  # noqa: F401 - registers the ids
from rolling_env.envs import RollingContactEnv, RollingContactGoalEnv
from rolling_env.errors import EnvConfigurationError, RollingEnvError
from rolling_env.kinematics import poses_to_states
from rolling_env.surfaces import FourierSurface

from .conftest import convex_prism, peanut_prism

ENV_IDS = [
    f"{prefix}{suffix}-v0"
    for prefix in ("RollingContact", "RollingContactGoal")
    for suffix in ("", "-Carrot", "-Banana", "-Egg")
]
INFO_KEYS = {
    "is_success",
    "distance",
    "distance_object",
    "distance_sphere",
    "spin_error",
    "singular",
    "left_surface",
}


# ---------------------------------------------------------------------- compliance
@pytest.mark.parametrize("slip", [False, True])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id: str, slip: bool) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # gymnasium's notice that a -v1 id exists (v0 itself is unchanged and kept)
        warnings.filterwarnings("ignore", ".*is out of date", DeprecationWarning)
        env = gym.make(env_id, slip=slip)
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
        env.close()


@pytest.mark.parametrize("env_id", ["RollingContact-Egg-v0", "RollingContactGoal-v0"])
def test_checker_render_modes(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # gymnasium's notice that a -v1 id exists (v0 itself is unchanged and kept)
        warnings.filterwarnings("ignore", ".*is out of date", DeprecationWarning)
        env = gym.make(env_id, task="full", render_mode="rgb_array")
        gym_check_env(env.unwrapped)
        env.close()


@pytest.mark.parametrize("task", ["object", "contacts", "full"])
def test_spaces_and_info(task: str, prism: FourierSurface) -> None:
    goal_dim = {"object": 3, "contacts": 6, "full": 8}[task]
    env = RollingContactEnv(object=prism, task=task, slip=True)
    assert env.action_space.shape == (5,)
    assert env.observation_space.shape == (14 + goal_dim,)
    obs, info = env.reset(seed=0)
    assert set(info) >= INFO_KEYS
    assert obs in env.observation_space
    obs, reward, _, _, info = env.step(env.action_space.sample())
    assert set(info) >= INFO_KEYS and isinstance(reward, float)
    assert info["distance"] == pytest.approx(
        info["distance_object"] + info["distance_sphere"] + 0.01 * info["spin_error"]
    )
    goal_env = RollingContactGoalEnv(object=prism, task=task)
    obs, _ = goal_env.reset(seed=0)
    assert obs["achieved_goal"].shape == obs["desired_goal"].shape == (goal_dim,)
    assert obs["observation"].shape == (12,)


def test_import_of_env_module_keeps_rolling_env_import_light() -> None:
    """``import rolling_env`` loads neither matplotlib nor numba (the kernels load lazily).

    The import *time* is a benchmark figure (benchmarks/bench_import.py, BENCHMARKS.md), not
    a test: a wall-clock bound here failed whenever other jobs loaded the machine.
    """
    import subprocess
    import sys

    code = (
        "import sys; import rolling_env; print('matplotlib' in sys.modules, 'numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    mpl, numba = out.stdout.split()
    assert mpl == "False" and numba == "False"


# ---------------------------------------------------------------------- dynamics
def test_cylinder_step_matches_closed_form() -> None:
    """u_g-dot = -R_s w_y / (R_s + r), v_g-dot = R_s w_x / alpha (kinematics issue)."""
    r, length, rs = 0.02, 0.2, 0.01
    env = RollingContactEnv(object=FourierSurface.cylinder(r, length), task="object")
    start = np.array([0.3, 1.5, 0.2, 0.1, 0.4])
    env.reset(seed=0, options={"initial_state": start})
    action = np.array([0.5, -0.8, 0.3], dtype=np.float32)
    w_x, w_y, _ = action.astype(np.float64) * env.config.max_angular_speed
    _, _, _, _, info = env.step(action)
    dt = env.config.control_dt
    assert info["state"][0] == pytest.approx(0.3 - rs * w_y / (rs + r) * dt, rel=1e-12)
    assert info["state"][1] == pytest.approx(1.5 + rs * w_x / (length / math.pi) * dt, rel=1e-12)


def test_one_step_matches_independent_adaptive_integration(taper: FourierSurface) -> None:
    """The env's step is the kinematics: compare with solve_ivp on state_derivative.

    Also checks the order of the env's integrator: halving the RK4 step divides the
    one-step error by about 2^4 (two steps of local error O(h^5)).
    """
    from scipy.integrate import solve_ivp

    from rolling_env.kinematics import state_derivative

    start = np.array([0.7, 1.2, 0.4, -0.5, 1.1])
    for slip in (False, True):
        errors = {}
        for substeps in (1, 2, 16):
            env = RollingContactEnv(object=taper, slip=slip, substeps=substeps, task="full")
            env.reset(seed=0, options={"initial_state": start})
            action = np.array([0.6, -0.9, 0.4, 0.7, -0.5][: env.action_space.shape[0]], np.float32)
            _, _, _, _, info = env.step(action)
            omega = action[:3].astype(np.float64) * env.config.max_angular_speed
            v = action[3:].astype(np.float64) * env.config.max_slip_speed if slip else None

            def rhs(t: float, x: np.ndarray, omega=omega, v=v) -> np.ndarray:
                return state_derivative(x, omega, taper, 0.01, v)

            ref = solve_ivp(rhs, (0.0, env.config.control_dt), start, rtol=1e-12, atol=1e-13)
            diff = info["state"] - ref.y[:, -1]
            diff[2:] = (diff[2:] + math.pi) % (2 * math.pi) - math.pi  # chart angles wrap
            errors[substeps] = np.max(np.abs(diff))
        assert errors[1] < 2e-6 and errors[16] < 1e-9, errors  # the default is substeps=1
        assert 10.0 < errors[1] / errors[2] < 25.0, errors


def test_rolling_through_the_sphere_pole_stays_finite_and_smooth(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="contacts")
    # psi = 0: w_x drives u_s-dot = -sin(psi) w_x ... use psi = -pi/2 so u_s grows with w_x
    env.reset(seed=0, options={"initial_state": [0.0, 1.0, 1.3, 0.0, -math.pi / 2]})
    previous = env.unwrapped.state if hasattr(env, "unwrapped") else env.state
    crossed = False
    for _ in range(20):
        obs, reward, terminated, _, info = env.step(np.array([0.5, 0.0, 0.0], np.float32))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        assert obs in env.observation_space
        n_s = obs[3:6]
        assert abs(np.linalg.norm(n_s) - 1.0) < 1e-5
        crossed |= abs(info["state"][2]) > 1.5
        previous = info["state"]
        if terminated:
            break
    assert crossed, previous
    assert not info["singular"]


def test_leaving_the_v_range_terminates_with_penalty(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="object", off_surface_penalty=50.0)
    env.reset(seed=0, options={"initial_state": [0.0, 2.8, 0.0, 0.0, 0.0]})
    for _ in range(50):
        obs, reward, terminated, truncated, info = env.step(np.array([1, 0, 0], np.float32))
        if terminated:
            break
    assert terminated and info["left_surface"] and not truncated
    assert reward < -50.0
    assert obs in env.observation_space and np.all(np.isfinite(obs))


def test_curvature_singularity_ends_the_episode_without_nan() -> None:
    """A sphere almost as large as the concave flanks' curvature radius meets D = 0."""
    surface = peanut_prism()
    env = RollingContactEnv(object=surface, sphere_radius=0.0195, task="object")
    rng = np.random.default_rng(0)
    singular_seen = 0
    for episode in range(30):
        env.reset(seed=episode)
        for _ in range(200):
            obs, reward, terminated, _, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            assert np.all(np.isfinite(obs)) and math.isfinite(reward)
            assert obs in env.observation_space
            if terminated:
                singular_seen += info["singular"]
                break
    assert singular_seen > 0


def test_terminate_on_success_and_sparse_reward(prism: FourierSurface) -> None:
    start = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
    env = RollingContactEnv(
        object=prism, task="object", reward_type="sparse", terminate_on_success=True
    )
    _, info = env.reset(seed=0, options={"initial_state": start, "goal": start})
    assert info["is_success"] and info["distance"] == pytest.approx(0.0, abs=1e-12)
    _, reward, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert terminated and reward == 0.0 and info["is_success"]
    env.reset(seed=0, options={"initial_state": start, "goal": start + np.array([2.0, 0, 0, 0, 0])})
    _, reward, terminated, _, _ = env.step(np.zeros(3, np.float32))
    assert reward == -1.0 and not terminated


def test_dense_reward_is_normalised_distance_plus_action_cost(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="contacts", action_cost=0.1)
    env.reset(seed=1)
    action = np.array([0.5, -0.5, 1.0], np.float32)
    _, reward, _, _, info = env.step(action)
    expected = -info["distance"] / env.config.distance_scale - 0.1 * np.mean(action**2)
    assert reward == pytest.approx(expected, rel=1e-6)
    assert -1.2 < reward < 0.0


def test_goals_reachable_and_sampled_inside_the_valid_region(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="object", max_goal_distance=0.03)
    v_min, v_max = prism.v_range
    for seed in range(20):
        _, info = env.reset(seed=seed)
        goal = env.goal_state
        assert v_min < goal[1] < v_max and abs(goal[2]) <= 1.2
        assert info["distance"] <= 0.03 + 1e-12


# ---------------------------------------------------------------------- reproducibility
@pytest.mark.parametrize("env_id", ["RollingContact-Banana-v0", "RollingContactGoal-Egg-v0"])
def test_same_seed_same_actions_same_trajectory(env_id: str) -> None:
    def rollout() -> list:
        env = gym.make(env_id, slip=True, task="full")
        env.action_space.seed(3)
        obs, _ = env.reset(seed=7)
        out = [obs]
        for _ in range(60):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            out.append((obs, reward))
            if terminated or truncated:
                obs, _ = env.reset()
                out.append(obs)
        return out

    first, second = rollout(), rollout()
    assert repr(first) == repr(second)


def test_pickle_round_trip_and_subproc_vec_env(prism: FourierSurface) -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    env = RollingContactEnv(object=prism, task="full", slip=True)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    action = np.array([0.2, -0.4, 0.1, 0.3, -0.3], np.float32)
    np.testing.assert_array_equal(env.step(action)[0], clone.step(action)[0])

    venv = SubprocVecEnv([lambda: gym.make("RollingContact-Carrot-v0")] * 2, start_method="fork")
    try:
        venv.seed(0)
        obs = venv.reset()
        obs, rewards, _, _ = venv.step(np.zeros((2, 3), np.float32))
        assert obs.shape == (2, 20) and np.all(np.isfinite(rewards))
    finally:
        venv.close()


def test_make_vec_uses_the_native_batched_env_and_sync_works() -> None:
    from rolling_env.envs import RollingContactVectorEnv

    native = gym.make_vec("RollingContact-Carrot-v0", num_envs=3, task="object")
    assert isinstance(native.unwrapped, RollingContactVectorEnv)
    sync = gym.make_vec("RollingContactGoal-Carrot-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = sync.reset(seed=0)
    assert obs["desired_goal"].shape == (2, 6)
    obs, _ = native.reset(seed=0)
    assert obs.shape == (3, 17)
    native.close()
    sync.close()


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sphere_radius": -0.01}, "sphere_radius must be a finite number > 0"),
        ({"sphere_radius": float("nan")}, "sphere_radius"),
        ({"goal_tolerance": 0.0}, "goal_tolerance must be None or a finite number > 0"),
        ({"sphere_tolerance": 4.0}, r"sphere_tolerance must be an angle in \(0, pi\]"),
        ({"object_distance": "euclid"}, "object_distance must be one of"),
        ({"control_dt": -1}, "control_dt must be a finite number > 0"),
        ({"substeps": 0}, r"substeps must be an integer in \[1, 1000\]"),
        ({"substeps": 2.5}, "substeps must be an integer"),
        ({"max_angular_speed": float("inf")}, "max_angular_speed"),
        ({"max_slip_speed": 0}, "max_slip_speed"),
        ({"action_cost": -1}, "action_cost must be a finite number >= 0"),
        ({"off_surface_penalty": "a lot"}, "off_surface_penalty"),
        ({"v_margin": 0.5}, r"v_margin must be a fraction in \[0, 0.5\)"),
        ({"max_goal_distance": -1}, "max_goal_distance"),
        ({"task": "juggle"}, "task must be one of"),
        ({"reward_type": "shaped"}, "reward_type must be one of"),
        ({"slip": "yes"}, "slip must be True or False"),
        ({"render_mode": "ascii"}, "render_mode must be None or one of"),
        ({"object": 42}, "object must be a built-in name"),
        ({"terminate_on_success": 1}, "terminate_on_success must be True or False"),
    ],
)
def test_invalid_arguments_name_the_argument_and_range(kwargs: dict, match: str) -> None:
    kwargs = {"object": convex_prism(), **kwargs}
    with pytest.raises(EnvConfigurationError, match=match):
        RollingContactEnv(**kwargs)


def test_unknown_object_and_unreadable_file_raise_project_errors(tmp_path) -> None:
    with pytest.raises(RollingEnvError, match="pineapple"):
        gym.make("RollingContact-v0", object="pineapple")
    missing = tmp_path / "missing.ply"
    with pytest.raises(RollingEnvError, match=r"missing\.ply"):
        gym.make("RollingContact-v0", object=missing)
    garbage = tmp_path / "garbage.xyz"
    garbage.write_text("not a point cloud\n")
    with pytest.raises(RollingEnvError):
        gym.make("RollingContact-v0", object=str(garbage))


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan, 0, 0], np.float32), "action must be finite"),
        (np.array([0, np.inf, 0], np.float32), "action must be finite"),
        (np.zeros(5, np.float32), r"action must have shape \(3,\)"),
        (np.zeros((1, 3), np.float32), r"action must have shape \(3,\)"),
        (np.array(["a", "b", "c"]), "action must be a real"),
        (np.zeros(3, complex), "action must be a real"),
        ([True, False, True], "action must be a real"),
    ],
)
def test_bad_actions_raise(action, match: str, prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism)
    env.reset(seed=0)
    with pytest.raises(EnvConfigurationError, match=match):
        env.step(action)


def test_out_of_range_actions_are_clipped(prism: FourierSurface) -> None:
    a, b = RollingContactEnv(object=prism), RollingContactEnv(object=prism)
    a.reset(seed=0)
    b.reset(seed=0)
    np.testing.assert_array_equal(a.step([3.0, -7.0, 0.5])[0], b.step([1.0, -1.0, 0.5])[0])


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"initial_state": [0.0, 5.0, 0.0, 0.0, 0.0]}, "v_g must lie in the open valid range"),
        ({"goal": [0.0, 1.0, 1.7, 0.0, 0.0]}, r"u_s must lie in \(-pi/2, pi/2\)"),
        ({"initial_state": [0.0, 1.0, 0.0]}, r"must have shape \(5,\)"),
        ({"initial_state": [np.nan, 1.0, 0.0, 0.0, 0.0]}, "must be finite"),
        ({"start": [0.0, 1.0, 0.0, 0.0, 0.0]}, "unknown reset option"),
    ],
)
def test_bad_reset_options_raise(options: dict, match: str, prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism)
    with pytest.raises(EnvConfigurationError, match=match):
        env.reset(seed=0, options=options)


def test_reset_option_at_the_curvature_singularity_raises() -> None:
    surface = peanut_prism()
    # u = pi/2 is the middle of a concave flank (b_2 cos 2u is -0.006 there)
    env = RollingContactEnv(object=surface, sphere_radius=0.0196)
    with pytest.raises(EnvConfigurationError, match="singularity D = 0"):
        env.reset(options={"initial_state": [math.pi / 2, 1.0, 0.0, 0.0, 0.0]})


def test_pose_read_off_matches_the_kinematics(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="full")
    env.reset(seed=4)
    for _ in range(10):
        *_, info = env.step(env.action_space.sample())
    expected = poses_to_states(env.pose)
    np.testing.assert_allclose(info["state"], expected, atol=1e-12)


def test_a_real_scan_file_works_as_object() -> None:
    """A user's own scan (the YCB banana mesh) through ``object=<path>`` and the disk cache."""
    from pathlib import Path

    scan = (
        Path(__file__).resolve().parents[3] / "shared" / "data" / "ycb_banana" / "banana_scan.obj"
    )
    if not scan.is_file():
        pytest.skip(f"real scan not found at {scan} (../shared/data is absent)")
    env = gym.make("RollingContact-v0", object=str(scan), task="object")
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and not info["left_surface"]
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs in env.observation_space and math.isfinite(reward)
        if terminated or truncated:
            break


def test_reset_options_angles_outside_a_turn_are_wrapped(prism: FourierSurface) -> None:
    """u_g given as any angle means the same contact as its value in [-pi, pi)."""
    v = float(np.mean(prism.v_range))
    wrapped = RollingContactEnv(object=prism)
    plain = RollingContactEnv(object=prism)
    obs_a, info_a = wrapped.reset(
        options={"initial_state": [0.4 + 4 * math.pi, v, 0.1, 0.2, 0.3],
                 "goal": [-1.0 - 2 * math.pi, v, 0.0, 0.0, 0.0]}
    )  # fmt: skip
    obs_b, info_b = plain.reset(
        options={"initial_state": [0.4, v, 0.1, 0.2, 0.3], "goal": [-1.0, v, 0.0, 0.0, 0.0]}
    )
    assert -math.pi <= wrapped.goal_state[0] < math.pi
    np.testing.assert_allclose(wrapped.goal_state, plain.goal_state, atol=1e-14)
    np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
    assert info_a["distance"] == pytest.approx(info_b["distance"], rel=1e-12, abs=1e-15)
