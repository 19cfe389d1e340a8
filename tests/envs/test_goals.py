"""What a v1 goal, success and reward mean (issue 13; the object distance of issue 11).

- the v1 object term is the geodesic on X: the env's numbers are
  :func:`rolling_env.geometry.geodesic.geodesic_distance` and within 2 % of an exact
  polyhedral (MMP) geodesic on a fine triangulation, for env-sampled pairs;
- separate tolerances (object metres, sphere and spin radians) decide success;
- success means holding: ``is_success`` is the step's own test, episodes go on after it;
- the per-term dense reward and the success bonus, recomputed here from the info terms.
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs import RollingContactEnv, RollingContactGoalEnv
from rolling_env.envs.registration import VERSIONS
from rolling_env.errors import EnvConfigurationError
from rolling_env.geometry.geodesic import chart_mesh, geodesic_distance
from rolling_env.surfaces import FourierSurface

REFERENCE_GRID = 96  # vertices round the section and along v of the MMP reference mesh


def _episodes(env: gym.Env, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Env-sampled starts, goals (count, 5) and the env's d_obj at reset."""
    starts, goals, d_obj = [], [], []
    for seed in range(count):
        _, info = env.reset(seed=seed)
        starts.append(info["state"])
        goals.append(env.unwrapped.goal_state.copy())
        d_obj.append(info["distance_object"])
    return np.array(starts), np.array(goals), np.array(d_obj)


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_v1_object_distance_is_the_geodesic_on_x(name: str) -> None:
    env = gym.make(f"RollingContact-{name.capitalize()}-v1", task="object")
    config = env.unwrapped.config
    table = config.goals.geodesic
    assert config.object_distance == "geodesic" and table is not None
    starts, goals, d_env = _episodes(env, 40)
    expected = geodesic_distance(table, starts[:, 0], starts[:, 1], goals[:, 0], goals[:, 1])
    np.testing.assert_allclose(d_env, expected, rtol=1e-12, atol=1e-15)
    assert np.all(d_env > 0.0)

    # against MMP on a fine triangulation of X: env-sampled pairs snapped to its vertices
    geodesic = pytest.importorskip("pygeodesic.geodesic")
    surface = config.surface
    points, faces, u_grid, v_grid = chart_mesh(surface, REFERENCE_GRID, REFERENCE_GRID)
    solver = geodesic.PyGeodesicAlgorithmExact(points, faces)

    def snap(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows = np.abs(v_grid[None, :] - states[:, 1:2]).argmin(axis=1)
        cols = np.rint((states[:, 0] % (2 * np.pi)) / (2 * np.pi) * REFERENCE_GRID)
        return rows, cols.astype(int) % REFERENCE_GRID

    engine = env.unwrapped.engine
    errors = []
    for k in range(2):  # two sources, every env-sampled goal as a target
        row, col = (int(x[k]) for x in snap(starts))
        reference, _ = solver.geodesicDistances(np.array([row * REFERENCE_GRID + col]), None)
        rows, cols = snap(goals)
        target = np.column_stack([u_grid[cols], v_grid[rows], np.zeros((rows.size, 3))])
        source = np.array([[u_grid[col], v_grid[row], 0.0, 0.0, 0.0]])
        encode = config.goals.encode
        ours, _ = engine.goal_distances(encode(np.repeat(source, rows.size, 0)), encode(target))
        exact = reference.reshape(REFERENCE_GRID, REFERENCE_GRID)[rows, cols]
        keep = exact > 1e-6
        errors.append(ours[keep] / exact[keep] - 1.0)
    errors = np.concatenate(errors)
    assert errors.size > 50
    assert np.max(np.abs(errors)) < 0.02, (name, errors.min(), errors.max())
    env.close()


def test_chart_and_geodesic_coincide_on_a_cylinder() -> None:
    """On a prism both metrics are the unrolled straight line (two derivations agree)."""
    surface = _cylinder()
    envs = [
        RollingContactEnv(object=surface, task="object", object_distance=kind)
        for kind in ("chart", "geodesic")
    ]
    rng = np.random.default_rng(4)
    a = np.column_stack([rng.uniform(-3, 3, 200), rng.uniform(0.5, 2.6, 200), np.zeros((200, 3))])
    b = np.column_stack([rng.uniform(-3, 3, 200), rng.uniform(0.5, 2.6, 200), np.zeros((200, 3))])
    du = np.abs((a[:, 0] - b[:, 0] + np.pi) % (2 * np.pi) - np.pi)
    analytic = np.hypot(0.02 * du, 0.2 / np.pi * (a[:, 1] - b[:, 1]))
    for env in envs:
        goals = env.config.goals
        total, _ = env.engine.goal_distances(goals.encode(a), goals.encode(b))
        np.testing.assert_allclose(total, analytic, rtol=0.01)


@functools.cache
def _cylinder() -> FourierSurface:
    return FourierSurface.cylinder(0.02, 0.2)  # one object: its geodesic table built once


def _cylinder_env(cls: type = RollingContactEnv, **kwargs) -> RollingContactEnv:
    kwargs = {"object": _cylinder(), **VERSIONS["v1"], **kwargs}
    kwargs["model"] = "paper"  # a prism: both models are exact there
    return cls(**kwargs)


@pytest.mark.parametrize(
    ("term", "inside", "outside"),
    [("object", 0.004, 0.006), ("sphere", 0.27, 0.33), ("spin", 0.18, 0.22)],
)
def test_each_term_has_its_own_tolerance(term: str, inside: float, outside: float) -> None:
    """v1 defaults: 5 mm on the object, 0.3 rad on the sphere, 0.2 rad of spin."""
    env = _cylinder_env(task="full")
    alpha = env.config.surface.alpha
    goal = np.array([0.3, 1.5, 0.2, -0.4, 0.5])
    for offset, success in ((inside, True), (outside, False)):
        start = goal.copy()
        if term == "object":
            start[1] += offset / alpha  # along the skeleton: d_obj = alpha dv exactly
        elif term == "sphere":
            start[2] += offset  # along a meridian of the sphere: the angle itself
        else:
            start[4] += offset
        _, info = env.reset(options={"initial_state": start, "goal": goal})
        assert bool(info["is_success"]) is success, (term, offset, info)
    # v0's single metre tolerance (1 cm) accepts all of these offsets but the object's 6 mm
    legacy = _cylinder_env(task="full", goal_tolerance=0.01)
    start = goal.copy()
    start[2] += 0.33
    start[4] += 0.9  # R_s e_psi = 9 mm < 1 cm
    _, info = legacy.reset(options={"initial_state": start, "goal": goal})
    assert info["is_success"]


@pytest.mark.parametrize("goal_conditioned", [False, True])
def test_success_means_holding(goal_conditioned: bool) -> None:
    """At the goal with zero actions the episode goes on, success at every step; a step's
    success is that step's own test of the distances (no memory of an earlier touch)."""
    cls = RollingContactGoalEnv if goal_conditioned else RollingContactEnv
    env = _cylinder_env(cls, task="contacts")
    goals = env.config.goals
    goal = np.array([0.3, 1.5, 0.2, -0.4, 0.5])
    env.reset(options={"initial_state": goal, "goal": goal})
    for _ in range(5):
        *_, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        assert info["is_success"] and not terminated and not truncated
    # roll away: success ends as soon as a term leaves its tolerance
    seen = []
    for _ in range(30):
        *_, terminated, _, info = env.step(np.array([1.0, 0.0, 0.0], np.float32))
        _, d_obj, d_sph, spin = goals.distances(
            goals.encode(info["state"]), goals.encode(env.goal_state)
        )
        assert info["is_success"] == bool(goals.success(d_obj, d_sph, spin))
        seen.append(info["is_success"])
        if terminated:
            break
    assert seen[0] and not seen[-1]


def test_terminate_on_success_is_the_box_reach_option() -> None:
    env = _cylinder_env(task="contacts", terminate_on_success=True)
    goal = np.array([0.3, 1.5, 0.2, -0.4, 0.5])
    env.reset(options={"initial_state": goal, "goal": goal})
    *_, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert terminated and info["is_success"]
    with pytest.raises(EnvConfigurationError, match="terminate_on_success=True applies to the Box"):
        _cylinder_env(RollingContactGoalEnv, terminate_on_success=True)


def _expected_mean_term(info: dict, config, scaling: str) -> float:
    """The per-term dense reward's distance part, from the info terms (independent of the
    kernels' weights): over the ranges (L, pi R_s, pi) or in tolerances."""
    task = config.task
    terms = np.array([info["distance_object"], info["distance_sphere"], info["spin_error"]])
    used = np.array([task.uses_object, task.uses_sphere, task.uses_spin])
    ranges = np.array([config.metric.max_distance, math.pi * 0.01, math.pi])
    if scaling == "per_term":
        return float(np.sum(used * terms / ranges) / used.sum())
    tolerances = np.array([0.005, 0.3 * 0.01, 0.2])  # v1 defaults: m, m on the sphere, rad
    return float(np.sum(used * terms / tolerances) / np.sum(used * ranges / tolerances))


@pytest.mark.parametrize("scaling", ["per_term", "tolerance"])
@pytest.mark.parametrize("task", ["object", "contacts", "full"])
@pytest.mark.parametrize("goal_conditioned", [False, True])
def test_per_term_reward_and_bonus(task: str, goal_conditioned: bool, scaling: str) -> None:
    """r = -(weighted terms) + bonus * success - cost, the weights derived independently."""
    cls = RollingContactGoalEnv if goal_conditioned else RollingContactEnv
    env = _cylinder_env(cls, task=task, action_cost=0.1, success_bonus=2.5, dense_scaling=scaling)
    goal = np.array([0.3, 1.5, 0.2, -0.4, 0.5])
    start = goal + np.array([0.05, 0.03, 0.05, 0.05, 0.05])  # inside every tolerance
    env.reset(seed=0, options={"initial_state": start, "goal": goal})
    rng = np.random.default_rng(0)
    successes = 0
    for _ in range(40):
        # drifting along the skeleton: from inside every tolerance to outside
        action = (rng.uniform(-0.3, 0.3, 3) + np.array([0.4, 0.0, 0.0])).astype(np.float32)
        obs, reward, terminated, _, info = env.step(action)
        expected = -_expected_mean_term(info, env.config, scaling)
        expected -= 0.1 * np.mean(np.clip(action, -1, 1) ** 2)
        expected += 2.5 * info["is_success"]
        # the goal variant's reward is compute_reward of the float32 goals
        assert reward == pytest.approx(expected, rel=1e-5, abs=1e-6)
        if goal_conditioned:
            assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        successes += info["is_success"]
        if terminated:
            break
    assert 0 < successes < 40  # both branches ran


def test_sparse_reward_with_bonus() -> None:
    env = _cylinder_env(task="contacts", reward_type="sparse", success_bonus=1.5)
    goal = np.array([0.3, 1.5, 0.2, -0.4, 0.5])
    env.reset(options={"initial_state": goal, "goal": goal})
    assert env.step(np.zeros(3, np.float32))[1] == 1.5
    far = goal.copy()
    far[1] += 0.5
    env.reset(options={"initial_state": far, "goal": goal})
    assert env.step(np.zeros(3, np.float32))[1] == -1.0


def test_tolerance_errors_name_the_argument_and_value() -> None:
    with pytest.raises(EnvConfigurationError, match=r"spin_tolerance must be an angle .* got 0\.0"):
        _cylinder_env(spin_tolerance=0.0)
    with pytest.raises(EnvConfigurationError, match=r"object_tolerance .* got -0\.005"):
        _cylinder_env(object_tolerance=-0.005)
    # v1: max_goal_distance must exceed the smallest term tolerance (R_s 0.3 rad = 3 mm)
    with pytest.raises(
        EnvConfigurationError,
        match=r"max_goal_distance must be > the smallest term tolerance .* = 0\.003.* got 0\.002",
    ):
        _cylinder_env(task="contacts", max_goal_distance=0.002)
    _cylinder_env(task="object", max_goal_distance=0.006)  # > 5 mm: fine for "object"


def test_v1_ids_set_the_v1_goal_defaults() -> None:
    config = gym.make("RollingContactGoal-v1").unwrapped.config
    assert config.goal_tolerance is None and config.object_distance == "geodesic"
    assert config.dense_scaling == "tolerance" and config.success_bonus > 0.0
    assert config.goals.tolerances == pytest.approx((0.005, 0.003, 0.002))
    legacy = gym.make("RollingContactGoal-v0").unwrapped.config
    assert legacy.goal_tolerance == 0.01 and legacy.object_distance == "chart"
    assert legacy.dense_scaling == "total" and legacy.success_bonus == 0.0
