"""The exact model at the env seam: engine rows = single env = RK4 of the numpy reference."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs.kernels import X_LEFT
from rolling_env.envs.registration import VERSIONS
from rolling_env.envs.sampling import curvature_margin
from rolling_env.kinematics import exact
from rolling_env.kinematics.compiled_surface import TERM_MARGIN

STEPS = 6
ROWS = 3


def _wrapped(u: np.ndarray) -> np.ndarray:
    return (u + np.pi) % (2.0 * np.pi) - np.pi


@pytest.mark.parametrize("obj", ["carrot", "banana", "egg"])
def test_engine_rows_single_env_and_numpy_reference_agree(obj: str) -> None:
    """B rows of the batched v1 engine, the single v1 env and ``exact.rk4_step_pose``
    (numpy backend: the reference, no shared kernel code) step for step."""
    env_id = f"RollingContact-{obj.capitalize()}-v1"
    vec = gym.make_vec(env_id, num_envs=ROWS)
    engine = vec.unwrapped.engine
    cfg = engine.config
    assert engine.stepper.compiled and cfg.model == "exact"
    seeds = [11, 12, 13]
    vec.reset(seed=seeds)
    singles = [gym.make(env_id) for _ in range(ROWS)]
    for env, seed in zip(singles, seeds):
        env.reset(seed=seed)
    rng = np.random.default_rng(0)
    reference = engine.poses.copy()
    for _ in range(STEPS):
        actions = rng.uniform(-1.0, 1.0, (ROWS, 3)).astype(np.float32)
        vec.step(actions)
        for i, env in enumerate(singles):
            env.step(actions[i])
            np.testing.assert_allclose(env.unwrapped.engine.poses[0], engine.poses[i], atol=1e-12)
        omega = actions.astype(np.float64) * cfg.max_angular_speed
        reference = exact.rk4_step_pose(
            reference, omega, cfg.surface, cfg.sphere_radius, cfg.control_dt, cfg.substeps,
            check_range=False, backend="numpy",
        )  # fmt: skip
        reference[:, 0] = _wrapped(reference[:, 0])
        np.testing.assert_allclose(engine.poses, reference, atol=1e-9)
        # the carried singularity margin is the exact model's smallest principal curvature
        k = exact.principal_curvatures(cfg.surface, engine.poses[:, 0], engine.poses[:, 1])
        np.testing.assert_allclose(
            engine.terms[:, TERM_MARGIN], cfg.sphere_radius * k[:, 0], rtol=1e-9, atol=1e-12
        )
    # the paper model from the same starts and actions moves elsewhere (the seam is live)
    paper = gym.make_vec(f"RollingContact-{obj.capitalize()}-v0", num_envs=ROWS)
    paper.reset(seed=seeds)
    rng = np.random.default_rng(0)
    for _ in range(STEPS):
        paper.step(rng.uniform(-1.0, 1.0, (ROWS, 3)).astype(np.float32))
    assert np.max(np.abs(paper.unwrapped.engine.poses - engine.poses)) > 1e-6


def test_exact_margin_drives_sampling_and_termination() -> None:
    """Start sampling and the singular flag use ``exact.singularity_margin`` for v1."""
    env = gym.make("RollingContact-Egg-v1")
    cfg = env.unwrapped.config
    u = np.linspace(-np.pi, np.pi, 7)
    v = np.full(7, np.mean(cfg.v_range))
    states = np.stack([u, v, np.zeros(7), np.zeros(7), np.zeros(7)], axis=-1)
    expected = exact.singularity_margin(states, cfg.surface, cfg.sphere_radius).curvature
    np.testing.assert_allclose(curvature_margin(cfg, u, v), expected, rtol=1e-10)
    numpy_cfg = gym.make("RollingContact-Egg-v1", backend="numpy").unwrapped.config
    np.testing.assert_allclose(curvature_margin(numpy_cfg, u, v), expected, rtol=1e-12)
    paper_cfg = gym.make("RollingContact-Egg-v0").unwrapped.config
    assert not np.allclose(curvature_margin(paper_cfg, u, v), expected)
    # the observation kernel's singular flag reads the carried margin for v1 only
    for env_id, flags in (
        ("RollingContact-Egg-v1", (True, False)),
        ("RollingContact-Egg-v0", (False, False)),
    ):
        engine = gym.make(env_id).unwrapped.engine
        engine.reset(rng=np.random.default_rng(0))
        for margin, expected_flag in zip((-0.99, 0.5), flags):
            engine.terms[0, TERM_MARGIN] = margin  # 1 + margin vs SINGULARITY_STOP (0.02)
            engine._observe_all()
            assert bool(engine.infos()["singular"][0]) is expected_flag, (env_id, margin)


@pytest.mark.parametrize("env_id", ["RollingContact-Banana-v1", "RollingContactGoal-Egg-v1"])
def test_v1_ids_pass_the_env_checker(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.spec is not None and env.spec.kwargs["model"] == "exact"
    check_env(env.unwrapped, skip_render_check=True)


def test_v0_ids_keep_the_paper_model() -> None:
    for env_id in ("RollingContact-v0", "RollingContactGoal-Carrot-v0"):
        assert gym.spec(env_id).kwargs["model"] == "paper"
        assert gym.make(env_id).unwrapped.config.model == "paper"
    assert gym.spec("RollingContact-v1").kwargs == VERSIONS["v1"]
    assert VERSIONS["v1"]["model"] == "exact"


def test_sb3_vec_env_and_goal_vector_env_take_the_exact_model() -> None:
    from rolling_env.envs import RollingContactSB3VecEnv

    sb3 = RollingContactSB3VecEnv(2, seed=0, object="banana", model="exact")
    assert sb3.engine.config.model == "exact" and sb3.engine.stepper.model.name == "exact"
    sb3.reset()
    obs, reward, _, _ = sb3.step(np.zeros((2, 3), np.float32))
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    goal = gym.make_vec("RollingContactGoal-Banana-v1", num_envs=2)
    assert goal.unwrapped.engine.stepper.model.name == "exact"


def test_numpy_backend_engine_equals_the_compiled_one() -> None:
    """The exact model's numpy path in the engine (RK4 and carried margin) = its kernels."""
    envs = [
        gym.make_vec("RollingContact-Carrot-v1", num_envs=2, backend=backend)
        for backend in ("compiled", "numpy")
    ]
    assert [env.unwrapped.engine.stepper.compiled for env in envs] == [True, False]
    for env in envs:
        env.reset(seed=[3, 4])
    actions = np.random.default_rng(1).uniform(-1.0, 1.0, (3, 2, 3)).astype(np.float32)
    for batch in actions:
        for env in envs:
            env.step(batch)
        compiled, numpy_path = (env.unwrapped.engine for env in envs)
        np.testing.assert_allclose(numpy_path.poses, compiled.poses, atol=1e-11)
        np.testing.assert_allclose(numpy_path.terms, compiled.terms, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_v1_curvature_features_are_the_principal_curvatures_of_x(backend: str) -> None:
    """v1 features 10, 11 = squashed R_s k_1, R_s k_2 of exact.principal_curvatures at the
    contacts (after resets and steps, both engine paths); v0 keeps the paper's features."""
    vec = gym.make_vec("RollingContact-Banana-v1", num_envs=8, backend=backend)
    engine = vec.unwrapped.engine
    rs = engine.config.sphere_radius
    obs, _ = vec.reset(seed=3)
    rng = np.random.default_rng(2)
    for step in range(4):
        if step:
            obs, *_ = vec.step(rng.uniform(-1.0, 1.0, (8, 3)).astype(np.float32))
        live = engine.extras[X_LEFT] == 0.0  # rows still on the surface
        k = rs * exact.principal_curvatures(engine.config.surface, *engine.poses[:, :2].T)
        expected = k / (1.0 + np.abs(k))
        np.testing.assert_allclose(engine.block[live, 10:12], expected[live], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(obs[:, 10:12], engine.block[:, 10:12].astype(np.float32))
        assert np.all(np.abs(obs[:, 10:12]) <= 1.0)
    # v0: feature 10 is the paper's section curvature, 11 the constant length scale
    paper = gym.make_vec("RollingContact-Banana-v0", num_envs=8, backend=backend)
    paper.reset(seed=3)
    cfg = paper.unwrapped.engine.config
    block = paper.unwrapped.engine.block
    r, r_u, r_uu = paper.unwrapped.engine.terms[:, :3].T
    s1 = r * r + r_u * r_u
    k_nu = rs * (r * r - r * r_uu + 2.0 * r_u * r_u) / s1**1.5
    np.testing.assert_allclose(block[:, 10], k_nu / (1.0 + np.abs(k_nu)), rtol=1e-12)
    np.testing.assert_array_equal(block[:, 11], rs / (rs + cfg.surface.alpha))
