"""The compiled paths agree with the numpy reference paths.

The backend is an explicit env argument (``backend="numpy"``: the kinematics' numpy RK4;
the observation kernel then gets terms clamped by the engine); the compiled distance
kernel is checked against :meth:`GoalSpace.distances` (numpy), and the quaternion read-off
against :func:`rolling_env.kinematics.poses_to_states`.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from rolling_env.envs import RollingContactEnv, RollingContactVectorEnv
from rolling_env.envs.kernels import sphere_read_off
from rolling_env.envs.tasks import OBJECT_AND_SPIN
from rolling_env.kinematics import states_to_poses
from rolling_env.surfaces import FourierSurface

from .conftest import tapered_surface


@pytest.mark.parametrize("task", ["object", "contacts", "full"])
def test_single_env_compiled_and_numpy_paths_agree(task: str) -> None:
    envs = [
        RollingContactEnv(object=tapered_surface(), task=task, slip=True, backend=backend)
        for backend in ("compiled", "numpy")
    ]
    assert envs[0].engine.compiled and not envs[1].engine.compiled
    results: list[list[tuple]] = [[], []]
    for k, env in enumerate(envs):
        env.reset(seed=3)
        actions = np.random.default_rng(1).uniform(-1, 1, (60, 5)).astype(np.float32)
        for action in actions:
            obs, reward, terminated, _, info = env.step(action)
            results[k].append((obs, reward, info["state"], info["distance"]))
            if terminated:
                break
    assert len(results[0]) == len(results[1])
    for (o1, r1, s1, d1), (o2, r2, s2, d2) in zip(*results):
        # the compiled RK4 advances v_g exactly and fuses multiply-adds: rounding only
        np.testing.assert_allclose(o1, o2, atol=1e-6)
        np.testing.assert_allclose(s1, s2, atol=1e-9)
        assert r1 == pytest.approx(r2, rel=1e-9, abs=1e-12)
        assert d1 == pytest.approx(d2, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("goal_conditioned", [False, True])
def test_batched_compiled_and_numpy_paths_agree(goal_conditioned: bool) -> None:
    vecs = [
        RollingContactVectorEnv(
            64,
            goal_conditioned=goal_conditioned,
            seed=0,
            object=tapered_surface(),
            task="full",
            backend=backend,
            max_angular_speed=40.0,
        )
        for backend in ("auto", "numpy")
    ]
    assert vecs[0].engine.compiled and not vecs[1].engine.compiled
    outputs: list[list[tuple]] = [[], []]
    for k, vec in enumerate(vecs):
        vec.reset(seed=0)
        for actions in np.random.default_rng(2).uniform(-1, 1, (15, 64, 3)).astype(np.float32):
            obs, rewards, terminated, _, info = vec.step(actions)
            outputs[k].append((obs, rewards, terminated, info["state"], info["distance"]))
    left = 0
    for step_a, step_b in zip(*outputs):
        obs_a, obs_b = step_a[0], step_b[0]
        if goal_conditioned:
            for key in obs_a:
                np.testing.assert_allclose(obs_a[key], obs_b[key], atol=1e-6)
        else:
            np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        np.testing.assert_allclose(step_a[1], step_b[1], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(step_a[2], step_b[2])
        np.testing.assert_allclose(step_a[3], step_b[3], atol=1e-9)
        np.testing.assert_allclose(step_a[4], step_b[4], rtol=1e-9, atol=1e-12)
        left += int(np.count_nonzero(step_a[2]))
    assert left > 0  # rows that left the surface: the clamped terms of both paths agree


@functools.cache
def _tapered() -> FourierSurface:
    return tapered_surface()  # one object: its geodesic table is built once


@pytest.mark.parametrize(
    "distance",
    [{"object_distance": "chart"}, {"object_distance": "geodesic", "goal_tolerance": None}],
    ids=["chart", "geodesic"],
)
@pytest.mark.parametrize("task", ["object", "contacts", "full", OBJECT_AND_SPIN])
def test_distance_kernel_matches_numpy_reference(task, distance) -> None:
    """Both object metrics; v0's single tolerance and the separate ones (geodesic case)."""
    env = RollingContactEnv(object=_tapered(), task=task, **distance)
    goals = env.config.goals
    rng = np.random.default_rng(5)
    states = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, 300),
            rng.uniform(*env.config.v_range, 300),
            rng.uniform(-1.5, 1.5, 300),
            rng.uniform(-np.pi, np.pi, 300),
            rng.uniform(-np.pi, np.pi, 300),
        ]
    )
    a, d = goals.encode(states[:150]), goals.encode(states[150:])
    total, success = env.engine.goal_distances(a, d)
    reference = goals.distances(a, d)
    np.testing.assert_allclose(total, reference[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(success, goals.success(*reference[1:]))
    # one pair at a time gives the batch's numbers bit for bit
    for i in range(0, 150, 29):
        single, _ = env.engine.goal_distances(a[i], d[i])
        assert single == total[i]


def _cardioid() -> FourierSurface:
    """R = 0.01 (1 - cos u): R = R_u = 0 exactly at u = 0, so S1 = D = 0 and the kinematics
    are not finite there (a degenerate section, used to provoke a failing row).

    The constructor refuses a radius that is not positive, so the degenerate b_1 is written
    into a valid surface's table afterwards: the kinematics must still fail cleanly."""
    surface = FourierSurface.extrusion(0.01, b=[-0.009], length=0.1)
    surface.coefficients[3, 0, 2] = -0.01  # [a_0, a_1, b_1]: b_1
    return surface


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_a_non_finite_row_is_isolated_in_a_batch(backend: str) -> None:
    """A row that reaches the degenerate section ends (singular) without NaN; the other
    rows step on exactly as alone."""
    vec = RollingContactVectorEnv(3, object=_cardioid(), sphere_radius=0.005, backend=backend)
    states = np.array(
        [[2.5, 1.0, 0.1, 0.2, 0.3], [0.05, 1.0, 0.1, 0.2, 0.3], [-2.5, 1.5, -0.2, 0.1, 0.0]]
    )
    goal = np.array([1.0, 1.5, 0.0, 0.0, 0.0])
    vec.reset(seed=0, options={"initial_state": states, "goal": goal})
    alone = [
        RollingContactEnv(object=_cardioid(), sphere_radius=0.005, backend=backend) for _ in (0, 2)
    ]
    for env, i in zip(alone, (0, 2)):
        env.reset(options={"initial_state": states[i], "goal": goal})
    # row 1 is put exactly on the degenerate section (no reset option may start there)
    engine = vec.engine
    engine.poses[1] = states_to_poses(np.array([0.0, 1.0, 0.1, 0.2, 0.3]))
    engine.stepper.contact_terms(engine.poses[1:2], engine.terms[1:2])
    actions = np.array([[0.2, -0.4, 0.1], [0.2, -1.0, 0.1], [-0.2, 0.2, 0.0]], np.float32)
    obs, rewards, terminated, _, info = vec.step(actions)
    assert np.isfinite(obs).all() and np.isfinite(rewards).all()
    assert terminated[1] and info["singular"][1] and not terminated[[0, 2]].any()
    np.testing.assert_array_equal(info["state"][1, :2], [0.0, 1.0])  # kept its pose
    for env, i in zip(alone, (0, 2)):
        o, r, *_ = env.step(actions[i])
        np.testing.assert_array_equal(o, obs[i])
        assert r == rewards[i]


def test_degenerate_start_is_rejected() -> None:
    from rolling_env.errors import EnvConfigurationError

    env = RollingContactEnv(object=_cardioid(), sphere_radius=0.005)
    with pytest.raises(EnvConfigurationError, match="singularity D = 0"):
        env.reset(options={"initial_state": [0.0, 1.0, 0.0, 0.0, 0.0]})


def test_quaternion_read_off_matches_the_kinematics() -> None:
    """The observation kernel's read-off of (u_s, v_s, psi) and n_s against
    kinematics.poses_to_states, including the sphere-chart poles."""
    from rolling_env.kinematics import poses_to_states, states_to_poses

    rng = np.random.default_rng(7)
    q = rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    poles = states_to_poses(np.array([[0.0, 1.0, np.pi / 2, 0.0, 0.4], [0, 1, -np.pi / 2, 0, 0]]))
    q = np.vstack([q, poles[:, 2:]])
    poses = np.column_stack([np.zeros((q.shape[0], 2)), q])
    expected = poses_to_states(poses)[:, 2:]
    values = np.array([sphere_read_off(*row) for row in q.tolist()])
    su, cu, n_x, n_y, n_z, cos_psi, sin_psi = values.T
    got = np.column_stack([np.arctan2(su, cu), np.arctan2(-n_y, n_x), np.arctan2(sin_psi, cos_psi)])

    def wrap(angle: np.ndarray) -> np.ndarray:
        return np.angle(np.exp(1j * angle))

    regular = np.abs(np.cos(expected[:, 0])) > 1e-6  # v_s, psi are arbitrary at a pole
    np.testing.assert_allclose(got[:, 0], expected[:, 0], atol=1e-12)
    np.testing.assert_allclose(wrap(got[regular, 1:] - expected[regular, 1:]), 0.0, atol=1e-9)
    u_s, v_s = expected[:, 0], expected[:, 1]
    n_expected = np.column_stack(
        [np.cos(u_s) * np.cos(v_s), -np.cos(u_s) * np.sin(v_s), np.sin(u_s)]
    )
    np.testing.assert_allclose(np.column_stack([n_x, n_y, n_z]), n_expected, atol=1e-12)
