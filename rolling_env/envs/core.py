"""Configuration, observation features and sampling shared by every rolling-contact env.

Nothing here knows about Gymnasium's ``Env`` class: :class:`RollingContactConfig` is the
validated bundle of arguments (surface, sphere, task, control), and the functions below
turn kinematic states into the observation features and sample start/goal configurations.
Both the single envs and the batched envs are thin layers over this module, so their
dynamics and observations are the same by construction.

Observation features of a configuration (12 values, all in [-1, 1]):

=====  ============================  =====================================================
index  feature                       meaning
=====  ============================  =====================================================
0, 1   ``cos u_g, sin u_g``          polar angle of the contact on the object's section
2      ``v_n``                       ``v_g`` mapped linearly from ``v_range`` to [-1, 1]
3-5    ``n_s``                       unit contact point on the sphere (sphere body frame)
6, 7   ``cos psi, sin psi``          spin angle between the contact frames
8      ``R_s / (R_s + R_g)``         size of the section relative to the sphere
9      ``R_g,u / sqrt(S1)``          slope of the section radius (sine of the normal tilt)
10     ``k / (1 + |k|)``             ``k = R_s k_nu``: section curvature in sphere units
11     ``R_s / (R_s + alpha)``       skeleton length scale relative to the sphere
=====  ============================  =====================================================
"""

from __future__ import annotations

import functools
import math
import os
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.envs.tasks import GoalSpace, ObjectMetric, Task, get_task, sphere_point
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface

FloatArray = NDArray[np.float64]

N_FEATURES = 12
REWARD_TYPES = ("dense", "sparse")
# Starts and goals are sampled where the sphere chart is far from its poles ...
SAMPLE_MAX_ABS_U_S = 1.2
# ... and where D / S1^(3/2) = 1 + R_s k_nu is at least this (D = 0 is singular).
SINGULARITY_MARGIN = 0.25
# The episode ends (flag "singular") below this margin, long before D = 0.
SINGULARITY_STOP = 0.02


def _positive(name: str, value: Any, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise EnvConfigurationError(
            f"{name} must be a finite number > 0 ({unit}), got {value!r}"
        ) from None
    if not (math.isfinite(x) and x > 0.0):
        raise EnvConfigurationError(f"{name} must be a finite number > 0 ({unit}), got {value!r}")
    return x


def _non_negative(name: str, value: Any, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise EnvConfigurationError(
            f"{name} must be a finite number >= 0 ({unit}), got {value!r}"
        ) from None
    if not (math.isfinite(x) and x >= 0.0):
        raise EnvConfigurationError(f"{name} must be a finite number >= 0 ({unit}), got {value!r}")
    return x


# In-process memo of resolved surfaces (the geometry layer's disk cache already makes a
# load cheap; this also shares one surface, and its distance table, between envs).
_SURFACES: dict[tuple[Any, ...], FourierSurface] = {}
_METRICS: weakref.WeakKeyDictionary[FourierSurface, ObjectMetric] = weakref.WeakKeyDictionary()


def _memo_key(obj: str | os.PathLike[str]) -> tuple[Any, ...] | None:
    from rolling_env.geometry.names import builtin_name

    # Built-in names win over same-named files in the working directory: test them first.
    name = builtin_name(obj)
    if name is not None:
        return ("builtin", name)
    path = os.fspath(obj)
    if os.path.isfile(path):
        stat = os.stat(path)
        return ("file", os.path.abspath(path), stat.st_mtime_ns, stat.st_size)
    return None


def resolve_object(obj: Any) -> tuple[FourierSurface, str]:
    """Turn the ``object`` argument into a surface and a display name.

    :param obj: a :class:`FourierSurface` (used as is), a built-in name or a file path
        (fitted through :func:`rolling_env.geometry.resolve_surface` and its disk cache).
    """
    if isinstance(obj, FourierSurface):
        return obj, getattr(obj, "name", None) or type(obj).__name__
    if isinstance(obj, (str, os.PathLike)):
        from rolling_env import geometry

        resolve = getattr(geometry, "resolve_surface", None)
        if resolve is None:  # pragma: no cover - only while the geometry layer is incomplete
            raise EnvConfigurationError(
                f"object={obj!r} needs rolling_env.geometry.resolve_surface, which is not "
                "available; pass a FourierSurface instead"
            )
        key = _memo_key(obj)
        surface = _SURFACES.get(key) if key is not None else None
        if surface is None:
            surface = resolve(obj)
            if key is not None:
                _SURFACES[key] = surface
        return surface, os.path.basename(os.fspath(obj))
    raise EnvConfigurationError(
        "object must be a built-in name ('carrot', 'banana', 'egg'), a point-cloud/mesh file "
        f"path or a FourierSurface, got {obj!r}"
    )


@dataclass(frozen=True)
class RollingContactConfig:
    """Validated arguments of a rolling-contact environment (see the env docstrings)."""

    surface: FourierSurface
    object_name: str
    sphere_radius: float
    slip: bool
    task: Task
    reward_type: str
    goal_tolerance: float
    control_dt: float
    substeps: int
    max_angular_speed: float
    max_slip_speed: float
    action_cost: float
    off_surface_penalty: float
    v_margin: float
    max_goal_distance: float | None
    metric: ObjectMetric
    goals: GoalSpace

    @property
    def action_dim(self) -> int:
        """3 without slip, 5 with slip."""
        return 5 if self.slip else 3

    @property
    def v_range(self) -> tuple[float, float]:
        """Valid v-range of the surface (radians)."""
        return self.surface.v_range

    @property
    def distance_scale(self) -> float:
        """Largest task distance on this object (metres): dense rewards are divided by it."""
        return self.goals.max_distance

    @property
    def feature_constant(self) -> float:
        """Feature 11, ``R_s / (R_s + alpha)``."""
        return self.sphere_radius / (self.sphere_radius + self.surface.alpha)

    @functools.cached_property
    def kernel_consts(self) -> FloatArray:
        """Scalars of the compiled observation/distance kernels (:mod:`._kernels`)."""
        from rolling_env.envs._kernels import make_consts

        return make_consts(self)


def make_config(
    *,
    object: Any = "carrot",
    sphere_radius: float = 0.01,
    slip: bool = False,
    task: str = "contacts",
    reward_type: str = "dense",
    goal_tolerance: float = 0.01,
    control_dt: float = 0.05,
    substeps: int = 1,
    max_angular_speed: float = 5.0,
    max_slip_speed: float = 0.05,
    action_cost: float = 0.0,
    off_surface_penalty: float = 200.0,
    v_margin: float = 0.1,
    max_goal_distance: float | None = None,
) -> RollingContactConfig:
    """Validate environment arguments; every error names the argument and its range."""
    if not isinstance(slip, (bool, np.bool_)):
        raise EnvConfigurationError(f"slip must be True or False, got {slip!r}")
    task_obj = get_task(task)
    if reward_type not in REWARD_TYPES:
        raise EnvConfigurationError(
            f"reward_type must be one of {list(REWARD_TYPES)}, got {reward_type!r}"
        )
    sphere_radius = _positive("sphere_radius", sphere_radius, "metres")
    goal_tolerance = _positive("goal_tolerance", goal_tolerance, "metres")
    control_dt = _positive("control_dt", control_dt, "seconds")
    if isinstance(substeps, (bool, np.bool_)) or not isinstance(substeps, (int, np.integer)):
        raise EnvConfigurationError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
    if not 1 <= int(substeps) <= 1000:
        raise EnvConfigurationError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
    max_angular_speed = _positive("max_angular_speed", max_angular_speed, "rad/s")
    max_slip_speed = _positive("max_slip_speed", max_slip_speed, "m/s")
    action_cost = _non_negative("action_cost", action_cost, "reward units")
    off_surface_penalty = _non_negative("off_surface_penalty", off_surface_penalty, "reward units")
    try:
        v_margin_f = float(v_margin)
    except (TypeError, ValueError):
        v_margin_f = float("nan")
    if not (0.0 <= v_margin_f < 0.5):
        raise EnvConfigurationError(f"v_margin must be a fraction in [0, 0.5), got {v_margin!r}")
    if max_goal_distance is not None:
        max_goal_distance = _positive("max_goal_distance", max_goal_distance, "metres")
    surface, name = resolve_object(object)
    metric = _METRICS.get(surface)
    if metric is None:  # tabulated once per surface object, shared by its envs
        metric = ObjectMetric(surface)
        _METRICS[surface] = metric
    goals = GoalSpace(task_obj, metric, sphere_radius, goal_tolerance)
    return RollingContactConfig(
        surface=surface,
        object_name=name,
        sphere_radius=sphere_radius,
        slip=bool(slip),
        task=task_obj,
        reward_type=reward_type,
        goal_tolerance=goal_tolerance,
        control_dt=control_dt,
        substeps=int(substeps),
        max_angular_speed=max_angular_speed,
        max_slip_speed=max_slip_speed,
        action_cost=action_cost,
        off_surface_penalty=off_surface_penalty,
        v_margin=v_margin_f,
        max_goal_distance=max_goal_distance,
        metric=metric,
        goals=goals,
    )


# ---------------------------------------------------------------------- features
def geometry_features(
    r: FloatArray, r_u: FloatArray, r_uu: FloatArray, sphere_radius: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Features 8-10 from ``R, R_u, R_uu`` at the contact (any shape, numpy)."""
    r = np.maximum(r, 0.0)
    s1 = np.maximum(r * r + r_u * r_u, 1e-300)
    s2 = r * r - r * r_uu + 2.0 * r_u * r_u
    k = sphere_radius * s2 / (s1 * np.sqrt(s1))
    return (
        sphere_radius / (sphere_radius + r),
        np.clip(r_u / np.sqrt(s1), -1.0, 1.0),
        k / (1.0 + np.abs(k)),
    )


def state_features(
    config: RollingContactConfig,
    states: FloatArray,
    sphere_points: FloatArray,
    r: FloatArray,
    r_u: FloatArray,
    r_uu: FloatArray,
    out: FloatArray | None = None,
) -> FloatArray:
    """The 12 observation features of chart states (..., 5), float64 in [-1, 1]."""
    if out is None:
        out = np.empty((*states.shape[:-1], N_FEATURES))
    out[..., 0] = np.cos(states[..., 0])
    out[..., 1] = np.sin(states[..., 0])
    out[..., 2] = config.goals.v_normalised(states[..., 1])
    out[..., 3:6] = np.clip(sphere_points, -1.0, 1.0)
    out[..., 6] = np.cos(states[..., 4])
    out[..., 7] = np.sin(states[..., 4])
    out[..., 8], out[..., 9], out[..., 10] = geometry_features(r, r_u, r_uu, config.sphere_radius)
    out[..., 11] = config.feature_constant
    return out


def curvature_margin(config: RollingContactConfig, u: FloatArray, v: FloatArray) -> FloatArray:
    """``D / S1^(3/2) = 1 + R_s k_nu`` at (u, v): the distance to the singularity D = 0.

    NaN where the section is degenerate (``S1 = R^2 + R_u^2 = 0``); callers treat NaN as
    singular.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1.0 + config.sphere_radius * config.surface.curvature(u, v)


# ---------------------------------------------------------------------- sampling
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


def sample_goals(
    config: RollingContactConfig, rng: np.random.Generator, starts: FloatArray
) -> FloatArray:
    """Goal chart states for starts (n, 5); within ``max_goal_distance`` if that is set."""
    n = starts.shape[0]
    goals = sample_configurations(config, rng, n)
    if config.max_goal_distance is None:
        return goals
    start_enc = config.goals.encode(starts)
    todo = np.arange(n)
    for _ in range(50):
        dist = config.goals.distances(start_enc[todo], config.goals.encode(goals[todo]))[0]
        todo = todo[dist > config.max_goal_distance]
        if todo.size == 0:
            return goals
        goals[todo] = sample_configurations(config, rng, todo.size)
    # Only for a max_goal_distance far below the typical distance: use the start itself
    # (distance 0) rather than loop forever.
    goals[todo] = starts[todo]
    return goals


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
            f"{v_max:.6g}), got {x[1]!r}"
        )
    if not abs(x[2]) < 0.5 * math.pi:
        raise EnvConfigurationError(
            f"options[{name!r}]: u_s must lie in (-pi/2, pi/2), got {x[2]!r}"
        )
    margin = float(curvature_margin(config, x[0], x[1]))
    if not margin > SINGULARITY_STOP:  # NaN (a degenerate section) is singular too
        raise EnvConfigurationError(
            f"options[{name!r}]: (u_g, v_g) = ({x[0]!r}, {x[1]!r}) is at or beyond the "
            f"singularity D = 0 for sphere_radius={config.sphere_radius!r} (1 + R_s k_nu = "
            f"{margin:.3g}, must be > {SINGULARITY_STOP})"
        )
    if not -math.pi <= x[0] < math.pi:  # the compiled kernels take u_g in [-pi, pi)
        x = x.copy()
        x[0] = (x[0] + math.pi) % (2.0 * math.pi) - math.pi
    return x


def sphere_points_of(states: FloatArray) -> FloatArray:
    """Unit sphere contact points of chart states (..., 5)."""
    return sphere_point(states[..., 2], states[..., 3])
