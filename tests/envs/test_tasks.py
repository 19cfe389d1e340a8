"""Goal encodings and physical distances (rolling_env.envs.tasks)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from rolling_env.envs.tasks import TASKS, GoalSpace, ObjectMetric, get_task, sphere_point
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface


def _states(rng: np.random.Generator, n: int, surface: FourierSurface) -> np.ndarray:
    states = np.empty((n, 5))
    states[:, 0] = rng.uniform(-math.pi, math.pi, n)
    states[:, 1] = rng.uniform(*surface.v_range, n)
    states[:, 2] = rng.uniform(-1.5, 1.5, n)
    states[:, 3] = rng.uniform(-math.pi, math.pi, n)
    states[:, 4] = rng.uniform(-math.pi, math.pi, n)
    return states


def test_cylinder_distance_is_the_unrolled_plane_distance() -> None:
    radius, length = 0.02, 0.2
    metric = ObjectMetric(FourierSurface.cylinder(radius, length))
    alpha = length / math.pi
    u1, v1, u2, v2 = 3.0, 0.5, -3.0, 2.0  # the short way round crosses u = +-pi
    du = 2 * math.pi - 6.0
    expected = math.hypot(radius * du, alpha * 1.5)
    assert metric.distance(u1, v1, u2, v2) == pytest.approx(expected, rel=1e-9)


def test_prism_distance_matches_numerical_arc_length(prism: FourierSurface) -> None:
    metric = ObjectMetric(prism)

    def speed(u: float) -> float:
        r, r_u, _ = prism.radius_derivatives(u, 1.0)
        return math.sqrt(float(r) ** 2 + float(r_u) ** 2)

    u1, u2 = -0.4, 1.9
    arc = quad(speed, u1, u2, epsabs=1e-12)[0]
    perimeter = quad(speed, -math.pi, math.pi, epsabs=1e-12)[0]
    arc = min(arc, perimeter - arc)
    expected = math.hypot(arc, prism.alpha * 0.7)
    assert metric.distance(u1, 1.0, u2, 1.7) == pytest.approx(expected, rel=1e-4)
    assert metric.perimeter[0] == pytest.approx(perimeter, rel=1e-6)


def test_distance_is_a_symmetric_nonnegative_zero_on_diagonal(taper: FourierSurface) -> None:
    metric = ObjectMetric(taper)
    rng = np.random.default_rng(0)
    a, b = _states(rng, 500, taper), _states(rng, 500, taper)
    d_ab = metric.distance(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    d_ba = metric.distance(b[:, 0], b[:, 1], a[:, 0], a[:, 1])
    np.testing.assert_allclose(d_ab, d_ba, rtol=1e-12, atol=1e-15)
    assert np.all(d_ab >= 0)
    np.testing.assert_allclose(metric.distance(a[:, 0], a[:, 1], a[:, 0], a[:, 1]), 0, atol=1e-15)
    assert np.all(d_ab <= metric.max_distance + 1e-12)
    # wrapping u by 2 pi changes nothing
    d_wrapped = metric.distance(a[:, 0] + 2 * math.pi, a[:, 1], b[:, 0], b[:, 1])
    np.testing.assert_allclose(d_wrapped, d_ab, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("task", sorted(TASKS))
def test_scalar_encoded_and_batched_paths_agree(task: str, taper: FourierSurface) -> None:
    goals = GoalSpace(get_task(task), ObjectMetric(taper), sphere_radius=0.01, tolerance=0.01)
    rng = np.random.default_rng(1)
    a, b = _states(rng, 200, taper), _states(rng, 200, taper)
    enc_a, enc_b = goals.encode(a), goals.encode(b)
    assert enc_a.shape == (200, goals.goal_dim)
    assert np.all(np.abs(enc_a) <= 1.0)
    total, d_obj, d_sph, spin = goals.distances(enc_a, enc_b)
    # the terms, each from its definition on the states
    metric = goals.metric
    np.testing.assert_allclose(
        d_obj, metric.distance(a[:, 0], a[:, 1], b[:, 0], b[:, 1]), atol=1e-12
    )
    if goals.task.uses_sphere:
        n_a, n_b = sphere_point(a[:, 2], a[:, 3]), sphere_point(b[:, 2], b[:, 3])
        angle = np.arccos(np.clip(np.sum(n_a * n_b, axis=1), -1, 1))
        np.testing.assert_allclose(d_sph, 0.01 * angle, atol=1e-9)
    np.testing.assert_allclose(total, d_obj + d_sph + 0.01 * spin, rtol=1e-12)
    if not goals.task.uses_sphere:
        assert np.all(d_sph == 0)
    if not goals.task.uses_spin:
        assert np.all(spin == 0)
    # leading shapes broadcast
    total_3d = goals.distances(enc_a.reshape(10, 20, -1), enc_b[0])[0]
    assert total_3d.shape == (10, 20)


def test_sphere_distance_is_great_circle_and_spin_wraps(taper: FourierSurface) -> None:
    goals = GoalSpace(TASKS["full"], ObjectMetric(taper), sphere_radius=0.01, tolerance=0.01)
    a = np.array([0.0, 1.0, 0.0, 0.0, 3.1])
    b = np.array([0.0, 1.0, 0.0, math.pi / 2, -3.1])  # quarter turn on the equator
    total, d_obj, d_sph, spin = goals.distances(goals.encode(a), goals.encode(b))
    assert d_obj == pytest.approx(0.0, abs=1e-15)
    assert d_sph == pytest.approx(0.01 * math.pi / 2, rel=1e-12)
    assert spin == pytest.approx(2 * math.pi - 6.2, rel=1e-9)
    assert total == pytest.approx(d_sph + 0.01 * spin, rel=1e-12)
    # the poles are regular in the encoding: every v_s at u_s = pi/2 is the same point
    p1 = goals.encode(np.array([0.0, 1.0, math.pi / 2, 0.3, 0.0]))
    p2 = goals.encode(np.array([0.0, 1.0, math.pi / 2, -2.0, 0.0]))
    assert goals.distances(p1, p2)[2] == pytest.approx(0.0, abs=1e-9)


def test_bad_task_and_goal_shapes_raise() -> None:
    with pytest.raises(EnvConfigurationError, match="task must be one of"):
        get_task("everything")
    goals = GoalSpace(TASKS["object"], ObjectMetric(FourierSurface.cylinder(0.02)), 0.01, 0.01)
    with pytest.raises(EnvConfigurationError, match="last dimension 3"):
        goals.distances(np.zeros(6), np.zeros(6))
