"""Start and goal configurations: sampling, and checks of user-given ones (reset options)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.checks import plain
from rolling_env.envs import kernels
from rolling_env.envs.config import (
    SAMPLE_MAX_ABS_U_S,
    SINGULARITY_MARGIN,
    SINGULARITY_STOP,
    RollingContactConfig,
)
from rolling_env.envs.tasks import sphere_point
from rolling_env.errors import EnvConfigurationError, GoalSamplingError
from rolling_env.kinematics.compiled_surface import N_TERMS, TERM_MARGIN, surface_data
from rolling_env.kinematics.models import get_model

FloatArray = NDArray[np.float64]
REJECTION_ROUNDS = 50
"""Rounds of redrawing goals farther than ``max_goal_distance`` from the whole object."""
GOAL_REDRAWS = 200
"""Rounds of drawing goals near the start (:func:`sample_goals_near`) before giving up."""


def curvature_margin(config: RollingContactConfig, u: Any, v: Any) -> FloatArray:
    """The model's distance to the singularity D = 0 at (u, v).

    The paper model: ``D / S1^(3/2) = 1 + R_s k_nu``; the exact model: ``min_i (1 + R_s
    k_i)`` over both principal curvatures of X (``exact.singularity_margin``). NaN where the
    section is degenerate (``S1 = R^2 + R_u^2 = 0``); callers treat NaN as singular.
    """
    model = get_model(config.model)
    with np.errstate(divide="ignore", invalid="ignore"):
        if model.numpy_margin is None:
            margin: FloatArray = 1.0 + config.sphere_radius * config.surface.curvature(u, v)
            return margin
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        surface, rs = config.surface, config.sphere_radius
        data = surface_data(surface)
        kernels_ = model.compiled
        if config.backend == "numpy" or kernels_ is None or not kernels_.supports(surface, data):
            return 1.0 + model.numpy_margin(surface, u, v, rs)
        # the model's compiled contact terms carry the same margin (the sampler's hot part)
        poses = np.zeros((u.size, 6))
        poses[:, 0], poses[:, 1], poses[:, 2] = u.ravel(), v.ravel(), 1.0
        terms = np.empty((u.size, N_TERMS))
        kernels_.contact_terms(poses, kernels_.pack(surface, data, rs, config.control_dt), terms)
        margin = 1.0 + terms[:, TERM_MARGIN].reshape(u.shape)
        return margin


def sample_configurations(
    config: RollingContactConfig, rng: np.random.Generator, n: int
) -> FloatArray:
    """``n`` chart states away from the v-range ends, D = 0 and the sphere-chart poles.

    u_g, v_s, psi uniform; v_g uniform on the v-range shrunk by ``v_margin`` at each end;
    the sphere contact uniform (by area) on the band ``|u_s| <= 1.2 rad``; candidates
    with ``1 + R_s k_nu < 0.25`` are redrawn.

    :return: shape (n, 5).
    """
    v_min, v_max = config.v_range
    margin = config.v_margin * (v_max - v_min)
    out = np.empty((n, 5))
    filled = 0
    for _ in range(100):
        m = max(2 * (n - filled), 16)
        cand = np.empty((m, 5))
        cand[:, 0] = rng.uniform(-math.pi, math.pi, m)
        cand[:, 1] = rng.uniform(v_min + margin, v_max - margin, m)
        sin_max = math.sin(SAMPLE_MAX_ABS_U_S)
        cand[:, 2] = np.arcsin(rng.uniform(-sin_max, sin_max, m))
        cand[:, 3] = rng.uniform(-math.pi, math.pi, m)
        cand[:, 4] = rng.uniform(-math.pi, math.pi, m)
        ok = curvature_margin(config, cand[:, 0], cand[:, 1]) >= SINGULARITY_MARGIN
        good = cand[ok][: n - filled]
        out[filled : filled + len(good)] = good
        filled += len(good)
        if filled == n:
            return out
    raise EnvConfigurationError(
        f"could not sample contact configurations away from the singularity D = 0 on "
        f"{config.object_name!r} with sphere_radius={config.sphere_radius!r}: the surface is "
        "almost everywhere concave with curvature radius near the sphere radius; use a "
        "smaller sphere_radius"
    )


def task_distances(config: RollingContactConfig, a: FloatArray, b: FloatArray) -> FloatArray:
    """Task distances (metres) between chart states a, b (n, 5), by the compiled kernel."""
    goals = config.goals
    out = np.empty((a.shape[0], 5))
    kernels.goal_distances(
        goals.encode(a), goals.encode(b), *config.distance_tables, config.kernel_consts, out,
    )  # fmt: skip
    return out[:, 0]


def sample_goals(
    config: RollingContactConfig, rng: np.random.Generator, starts: FloatArray
) -> FloatArray:
    """Goal chart states for starts (n, 5); within ``max_goal_distance`` if that is set.

    Goals farther than ``max_goal_distance`` are redrawn from the whole object (rejection
    sampling, :data:`REJECTION_ROUNDS` rounds); rows still without a goal (a limit far
    below the typical distance) get goals drawn near their start by
    :func:`sample_goals_near`. A goal is never silently set to the start;
    :class:`~rolling_env.errors.GoalSamplingError` if no valid goal is found.
    """
    n = starts.shape[0]
    goals = sample_configurations(config, rng, n)
    limit = config.max_goal_distance
    if limit is None:
        return goals
    todo = np.arange(n)
    for _ in range(REJECTION_ROUNDS):
        todo = todo[task_distances(config, starts[todo], goals[todo]) > limit]
        if todo.size == 0:
            return goals
        goals[todo] = sample_configurations(config, rng, todo.size)
    goals[todo] = sample_goals_near(config, rng, starts[todo], goals[todo])
    return goals


def sample_goals_near(
    config: RollingContactConfig, rng: np.random.Generator, starts: FloatArray, goals: FloatArray
) -> FloatArray:
    """Goals within ``max_goal_distance`` of ``starts`` (n, 5), drawn near each start.

    The limit is split evenly between the task's terms: the object contact moves by a
    uniform displacement in a disc of that radius (metres along the section and the
    skeleton), the sphere contact turns by up to that arc about a random tangent axis,
    psi by up to that arc over R_s; terms the task ignores keep ``goals``' values.
    Candidates must be valid starts (v-range margin, ``1 + R_s k_nu >= 0.25``,
    ``|u_s| <= 1.2``) and within the limit, else they are redrawn.
    """
    limit = float(config.max_goal_distance or 0.0)
    task = config.task
    share = limit / len(task.terms)
    rs = config.sphere_radius
    v_min, v_max = config.v_range
    margin = config.v_margin * (v_max - v_min)
    out = goals.copy()
    todo = np.arange(starts.shape[0])
    for _ in range(GOAL_REDRAWS):
        x, cand = starts[todo], out[todo].copy()
        m = todo.size
        if task.uses_object:
            radius = share * np.sqrt(rng.uniform(0.0, 1.0, m))
            angle = rng.uniform(-math.pi, math.pi, m)
            r, r_u, _ = config.surface.radius_derivatives(x[:, 0], x[:, 1])
            speed = np.maximum(np.sqrt(r * r + r_u * r_u), 1e-12)
            cand[:, 0] = x[:, 0] + radius * np.cos(angle) / speed
            cand[:, 0] = (cand[:, 0] + math.pi) % (2.0 * math.pi) - math.pi
            cand[:, 1] = x[:, 1] + radius * np.sin(angle) / config.surface.alpha
        if task.uses_sphere:
            n = sphere_point(x[:, 2], x[:, 3])
            axis = rng.normal(size=(m, 3))
            axis -= np.sum(axis * n, axis=1, keepdims=True) * n  # tangent at n
            axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-300)
            theta = (share / rs) * rng.uniform(0.0, 1.0, (m, 1))
            turned = np.cos(theta) * n + np.sin(theta) * axis
            cand[:, 2] = np.arcsin(np.clip(turned[:, 2], -1.0, 1.0))
            cand[:, 3] = np.arctan2(-turned[:, 1], turned[:, 0])
        if task.uses_spin:
            cand[:, 4] = x[:, 4] + rng.uniform(-share / rs, share / rs, m)
        valid = (
            (cand[:, 1] >= v_min + margin)
            & (cand[:, 1] <= v_max - margin)
            & (np.abs(cand[:, 2]) <= SAMPLE_MAX_ABS_U_S)
            & (curvature_margin(config, cand[:, 0], cand[:, 1]) >= SINGULARITY_MARGIN)
        )
        valid[valid] = task_distances(config, x[valid], cand[valid]) <= limit
        out[todo[valid]] = cand[valid]
        todo = todo[~valid]
        if todo.size == 0:
            return out
    raise GoalSamplingError(
        f"could not sample goals within max_goal_distance={plain(limit)} m of the start on "
        f"{config.object_name!r}: no valid contact (away from the v-range ends and D = 0) is "
        "that close to some starts; raise max_goal_distance"
    )


def validate_configuration(value: Any, name: str, config: RollingContactConfig) -> FloatArray:
    """Check a user-given chart state ``[u_g, v_g, u_s, v_s, psi]`` (reset option).

    :return: the state as float64, ``u_g`` wrapped to [-pi, pi).
    """
    try:
        x = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise EnvConfigurationError(
            f"options[{name!r}] must be 5 numbers [u_g, v_g, u_s, v_s, psi], got {value!r}"
        ) from None
    if x.shape != (5,):
        raise EnvConfigurationError(
            f"options[{name!r}] must have shape (5,) = [u_g, v_g, u_s, v_s, psi], got shape "
            f"{x.shape}"
        )
    if not np.all(np.isfinite(x)):
        raise EnvConfigurationError(f"options[{name!r}] must be finite, got {x.tolist()}")
    v_min, v_max = config.v_range
    if not (v_min < x[1] < v_max):
        raise EnvConfigurationError(
            f"options[{name!r}]: v_g must lie in the open valid range ({v_min:.6g}, "
            f"{v_max:.6g}), got {plain(x[1])}"
        )
    if not abs(x[2]) < 0.5 * math.pi:
        raise EnvConfigurationError(
            f"options[{name!r}]: u_s must lie in (-pi/2, pi/2), got {plain(x[2])}"
        )
    margin = float(curvature_margin(config, x[0], x[1]))
    if not margin > SINGULARITY_STOP:  # NaN (a degenerate section) is singular too
        raise EnvConfigurationError(
            f"options[{name!r}]: (u_g, v_g) = ({plain(x[0])}, {plain(x[1])}) is at or beyond "
            f"the singularity D = 0 for sphere_radius={config.sphere_radius!r} "
            f"(1 + R_s k_nu = {margin:.3g}, must be > {SINGULARITY_STOP})"
        )
    if not -math.pi <= x[0] < math.pi:  # the compiled kernels take u_g in [-pi, pi)
        x = x.copy()
        x[0] = (x[0] + math.pi) % (2.0 * math.pi) - math.pi
    return x
