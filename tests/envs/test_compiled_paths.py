"""The compiled kernels agree with the plain-Python / numpy reference paths.

FourierSurface objects take compiled paths (the kinematics' RK4 kernel, the env's
observation and distance kernels); any other surface object takes the reference paths. A
FourierSurface subclass that overrides the evaluation (with identical values) forces the
reference paths, so both can be compared on the same geometry.
"""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.envs import RollingContactEnv, RollingContactVectorEnv
from rolling_env.envs.rolling_contact_goal import goal_distances
from rolling_env.surfaces import FourierSurface

from .conftest import tapered_surface


class ReferenceSurface(FourierSurface):
    """The same surface, evaluated through an overridden (so numpy-only) method."""

    def radius_derivatives(self, u, v):  # type: ignore[override]
        return super().radius_derivatives(u, v)


def _reference_copy(surface: FourierSurface) -> ReferenceSurface:
    return ReferenceSurface(surface.breaks, surface.coefficients, surface.alpha, surface.v_range)


@pytest.mark.parametrize("task", ["object", "contacts", "full"])
def test_single_env_compiled_and_python_paths_agree(task: str) -> None:
    compiled_surface = tapered_surface()
    envs = [
        RollingContactEnv(object=s, task=task, slip=True)
        for s in (compiled_surface, _reference_copy(compiled_surface))
    ]
    assert envs[0]._kernel_args is not None and envs[1]._kernel_args is None
    results = [[], []]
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
        np.testing.assert_allclose(o1, o2, atol=1e-6)
        np.testing.assert_allclose(s1, s2, atol=1e-9)
        assert r1 == pytest.approx(r2, rel=1e-9, abs=1e-12)
        assert d1 == pytest.approx(d2, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("goal_conditioned", [False, True])
def test_batched_compiled_and_numpy_paths_agree(goal_conditioned: bool) -> None:
    compiled_surface = tapered_surface()
    vecs = [
        RollingContactVectorEnv(
            64, goal_conditioned=goal_conditioned, seed=0, object=s, task="full"
        )
        for s in (compiled_surface, _reference_copy(compiled_surface))
    ]
    assert vecs[0].engine._tables is not None and vecs[1].engine._tables is None
    outputs = [[], []]
    for k, vec in enumerate(vecs):
        vec.reset(seed=0)
        for actions in np.random.default_rng(2).uniform(-1, 1, (15, 64, 3)).astype(np.float32):
            obs, rewards, terminated, _, info = vec.step(actions)
            outputs[k].append((obs, rewards, terminated, info["state"], info["distance"]))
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


@pytest.mark.parametrize("task", ["object", "contacts", "full"])
def test_distance_kernel_matches_numpy_reference(task: str) -> None:
    env = RollingContactEnv(object=tapered_surface(), task=task)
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
    total, success = goal_distances(env.config, a, d)
    reference = goals.distances(a, d)
    np.testing.assert_allclose(total, reference[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(success, goals.success(*reference[1:]))
    # one pair at a time gives the batch's numbers bit for bit
    for i in range(0, 150, 29):
        single, _ = goal_distances(env.config, a[i], d[i])
        assert single == total[i]


def _cardioid() -> FourierSurface:
    """R = 0.01 (1 - cos u): R = R_u = 0 exactly at u = 0, so S1 = D = 0 and the kinematics
    are not finite there (a degenerate section, used to provoke a failing row).

    The constructor refuses a radius that is not positive, so the degenerate b_1 is written
    into a valid surface's table afterwards: the kinematics must still fail cleanly."""
    surface = FourierSurface.extrusion(0.01, b=[-0.009], length=0.1)
    surface.coefficients[3, 0, 2] = -0.01  # [a_0, a_1, b_1]: b_1
    return surface


@pytest.mark.parametrize("compiled", [True, False])
def test_a_non_finite_row_is_isolated_in_a_batch(compiled: bool) -> None:
    from rolling_env.envs.dynamics import PoseStepper
    from rolling_env.kinematics import states_to_poses

    stepper = PoseStepper(_cardioid(), 0.005, 0.05, 1, backend="auto" if compiled else "numpy")
    assert stepper._rk4.compiled is compiled
    states = np.array(
        [[2.5, 1.0, 0.1, 0.2, 0.3], [0.0, 1.0, 0.1, 0.2, 0.3], [-2.5, 1.5, -0.2, 0.1, 0.0]]
    )
    poses = states_to_poses(states)
    omega = np.array([[1.0, -2.0, 0.5], [1.0, -2.0, 0.5], [-1.0, 1.0, 0.0]])
    terms = np.empty((3, 5))
    stepper.contact_terms(poses, terms)
    start_terms = terms.copy()
    out = np.empty_like(poses)
    failed = stepper.step_batch(poses, omega, None, terms, out)
    np.testing.assert_array_equal(failed, [False, True, False])
    np.testing.assert_array_equal(out[1], poses[1])
    np.testing.assert_array_equal(terms[1], start_terms[1])  # a failed row keeps its terms
    for i in (0, 2):
        alone, alone_terms = np.empty((1, 6)), start_terms[i : i + 1].copy()
        assert not stepper.step_batch(poses[i : i + 1], omega[i : i + 1], None, alone_terms, alone)[
            0
        ]
        np.testing.assert_allclose(out[i], alone[0], atol=1e-15)
        np.testing.assert_allclose(terms[i], alone_terms[0], atol=1e-15)
    assert np.all(np.isfinite(out))
    # the carried terms are those of the new poses
    fresh = np.empty((3, 5))
    stepper.contact_terms(out, fresh)
    np.testing.assert_allclose(terms, fresh, rtol=1e-12, atol=1e-15)


def test_public_fallback_of_the_single_step_matches_the_fast_path(prism: FourierSurface) -> None:
    from rolling_env.envs.dynamics import PoseStepper

    fast, fallback = (
        RollingContactEnv(object=prism, slip=True),
        RollingContactEnv(object=prism, slip=True),
    )
    cfg = fallback.unwrapped.config
    fallback._stepper = PoseStepper(
        cfg.surface, cfg.sphere_radius, cfg.control_dt, cfg.substeps, backend="numpy"
    )
    assert fast._stepper._rk4.compiled and not fallback._stepper._rk4.compiled
    for env in (fast, fallback):
        env.reset(seed=0)
    for action in np.random.default_rng(0).uniform(-1, 1, (30, 5)).astype(np.float32):
        a, b = fast.step(action), fallback.step(action)
        # the compiled RK4 advances v_g exactly and fuses multiply-adds: rounding only
        np.testing.assert_allclose(a[0], b[0], atol=1e-6)
        assert a[1] == pytest.approx(b[1], rel=1e-12, abs=1e-14)
        np.testing.assert_allclose(a[4]["state"], b[4]["state"], rtol=1e-12, atol=1e-13)


def test_degenerate_start_is_rejected() -> None:
    from rolling_env.errors import EnvConfigurationError

    env = RollingContactEnv(object=_cardioid(), sphere_radius=0.005)
    with pytest.raises(EnvConfigurationError, match="singularity D = 0"):
        env.reset(options={"initial_state": [0.0, 1.0, 0.0, 0.0, 0.0]})


def test_quaternion_read_off_matches_the_kinematics() -> None:
    """The envs' read-off of (u_s, v_s, psi) and n_s, scalar and batched, against
    kinematics.poses_to_states, including the sphere-chart poles."""
    from rolling_env.envs.dynamics import (
        chart_from_quaternion_one,
        chart_from_quaternions,
        sphere_points_from_quaternions,
    )
    from rolling_env.kinematics import poses_to_states, states_to_poses

    rng = np.random.default_rng(7)
    q = rng.normal(size=(300, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    poles = states_to_poses(np.array([[0.0, 1.0, np.pi / 2, 0.0, 0.4], [0, 1, -np.pi / 2, 0, 0]]))
    q = np.vstack([q, poles[:, 2:]])
    poses = np.column_stack([np.zeros((q.shape[0], 2)), q])
    expected = poses_to_states(poses)[:, 2:]
    batched = np.column_stack(chart_from_quaternions(q))
    one = np.array([chart_from_quaternion_one(*row)[:3] for row in q.tolist()])

    def wrap(angle: np.ndarray) -> np.ndarray:
        return np.angle(np.exp(1j * angle))

    regular = np.abs(np.cos(expected[:, 0])) > 1e-6  # v_s, psi are arbitrary at a pole
    for got in (batched, one):
        np.testing.assert_allclose(got[:, 0], expected[:, 0], atol=1e-12)
        np.testing.assert_allclose(wrap(got[regular, 1:] - expected[regular, 1:]), 0.0, atol=1e-9)
    points = np.array([chart_from_quaternion_one(*row)[5:] for row in q.tolist()])
    np.testing.assert_allclose(points, sphere_points_from_quaternions(q), atol=1e-15)
