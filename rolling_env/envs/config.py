"""The validated configuration of a rolling-contact env (no Gymnasium here).

:func:`make_config` checks the keyword arguments (:class:`~.arguments.EnvArguments`, one
definition), resolves the object to a surface (memoised per file / built-in name) and
derives what the engine needs: the surface metric, the goal space and the kernel constants.
"""

from __future__ import annotations

import functools
import os
import warnings
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.catalog import RANDOM_OBJECT, SET_PREFIX, random_shape_name, random_shape_seed
from rolling_env.envs import kernels
from rolling_env.envs.arguments import EnvArguments
from rolling_env.envs.tasks import GoalSpace, ObjectMetric, Task
from rolling_env.errors import (
    EnvConfigurationError,
    GeometryError,
    ObjectSetWarning,
    UnknownEnvArgumentError,
)
from rolling_env.kinematics.models import get_model
from rolling_env.surfaces import FourierSurface

FloatArray = NDArray[np.float64]

# Starts and goals are sampled where the sphere chart is far from its poles ...
SAMPLE_MAX_ABS_U_S = 1.2
# ... and where D / S1^(3/2) = 1 + R_s k_nu is at least this (D = 0 is singular).
SINGULARITY_MARGIN = 0.25
# The episode ends (flag "singular") below this margin, long before D = 0.
SINGULARITY_STOP = 0.02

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

    :param obj: a :class:`FourierSurface` (used as is), a built-in name, a random shape's
        name ``"random-<seed>"`` or a file path (fitted through
        :func:`rolling_env.geometry.resolve_surface` and its disk cache).
    :raises GeometryError: (a subclass) for a random shape whose fit the quality check
        rejects, with the check's reason.
    """
    if isinstance(obj, FourierSurface):
        return obj, getattr(obj, "name", None) or type(obj).__name__
    seed = random_shape_seed(obj)
    if seed is not None:
        return _random_shape(seed), random_shape_name(seed)
    if isinstance(obj, (str, os.PathLike)):
        from rolling_env.geometry import resolve_surface

        key = _memo_key(obj)
        surface = _SURFACES.get(key) if key is not None else None
        if surface is None:
            surface = resolve_surface(obj)
            if key is not None:
                _SURFACES[key] = surface
        return surface, os.path.basename(os.fspath(obj))
    raise EnvConfigurationError(
        "object must be a built-in name ('carrot', 'banana', 'egg'), a point-cloud/mesh file "
        f"path or a FourierSurface, got {obj!r}"
    )


class ArgumentsView:
    """The validated arguments read as attributes of a configuration (``config.sphere_radius``,
    ...), its task and action width: shared by the tube and atlas configurations."""

    arguments: EnvArguments

    def __getattr__(self, name: str) -> Any:
        if name != "arguments" and name in EnvArguments.__dataclass_fields__:
            return getattr(self.arguments, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def task(self) -> Task:
        """The task (a :class:`Task`)."""
        task: Task = self.arguments.task
        return task

    @property
    def action_dim(self) -> int:
        """3 without slip, 5 with slip."""
        return 5 if self.arguments.slip else 3


@dataclass(frozen=True)
class RollingContactConfig(ArgumentsView):
    """Validated arguments of a rolling-contact environment and what follows from them."""

    arguments: EnvArguments
    surface: FourierSurface
    object_name: str
    metric: ObjectMetric
    goals: GoalSpace

    @property
    def v_range(self) -> tuple[float, float]:
        """Valid v-range of the surface (radians)."""
        return self.surface.v_range

    @property
    def distance_scale(self) -> float:
        """Largest task distance on this object (metres): dense rewards are divided by it."""
        return self.goals.max_distance

    @functools.cached_property
    def distance_tables(self) -> tuple[FloatArray, FloatArray, kernels.GeodesicArrays]:
        """The kernels' distance arguments ``arc, perimeter, geodesic``: the chart metric's
        tables and the geodesic table's ``(rho, metric, params)`` (placeholders for
        ``object_distance="chart"``, which the kernels then do not read)."""
        table = self.goals.geodesic
        if table is None:
            geodesic = (np.zeros((1, 1, 1, 1), np.float32), np.zeros((1, 1, 3)), np.zeros(1))
        else:
            geodesic = (table.rho, table.metric, table.params)
        return self.metric.arc_length, self.metric.perimeter, geodesic

    @property
    def feature_constant(self) -> float:
        """Feature 11, ``R_s / (R_s + alpha)``."""
        rs: float = self.arguments.sphere_radius
        return rs / (rs + self.surface.alpha)

    @functools.cached_property
    def kernel_consts(self) -> FloatArray:
        """Constants of the compiled kernels (:func:`make_consts`, Box variant)."""
        return make_consts(self)


def make_consts(
    config: RollingContactConfig,
    *,
    goal_reward: bool = False,
    terminate_on_success: bool = False,
    max_episode_steps: int | None = None,
    clamp_terms: bool = True,
    observation_tolerances: tuple[float, float, float] | None = None,
) -> FloatArray:
    """The ``consts`` array of :mod:`rolling_env.envs.kernels` for a config.

    :param goal_reward: the step reward is the goal variant's (compute_reward of the float32
        observation).
    :param terminate_on_success: the episode ends at the goal (Box variant).
    :param max_episode_steps: truncation length, None for none (the single envs: the
        ``TimeLimit`` wrapper truncates).
    :param clamp_terms: :func:`kernels.observe` evaluates the coefficient tables for rows
        outside the v-range (False: the caller passes clamped terms).
    :param observation_tolerances: the units of the goal-frame errors
        (``observation="goal_frame"``): object, sphere (metres) and spin (``R_s e_psi``,
        metres) thresholds; None: the configuration's own (:meth:`EnvArguments.term_tolerances`).
        An engine whose success tolerances change during training (a curriculum) keeps
        the units it was built with, so the observation does not change meaning.
    """
    args = config.arguments
    metric = config.metric
    consts = task_consts(
        args,
        length_scale=metric.max_distance,
        distance_scale=config.distance_scale,
        goal_reward=goal_reward,
        terminate_on_success=terminate_on_success,
        max_episode_steps=max_episode_steps,
        observation_tolerances=observation_tolerances,
    )
    consts[kernels.C_V_MIN], consts[kernels.C_V_MAX] = metric.v_min, metric.v_max
    consts[kernels.C_H_V], consts[kernels.C_N_V] = metric.h_v, metric.n_v
    consts[kernels.C_H_U], consts[kernels.C_N_U] = metric.h_u, metric.n_u
    consts[kernels.C_ALPHA] = metric.alpha
    consts[kernels.C_FEATURE_11] = config.feature_constant
    consts[kernels.C_GEODESIC] = float(args.object_distance == "geodesic")
    consts[kernels.C_CLAMP_TERMS] = float(clamp_terms)
    consts[kernels.C_MODEL_MARGIN] = float(get_model(args.model).numpy_margin is not None)
    return consts


def task_consts(
    args: EnvArguments,
    *,
    length_scale: float,
    distance_scale: float,
    goal_reward: bool = False,
    terminate_on_success: bool = False,
    max_episode_steps: int | None = None,
    observation_tolerances: tuple[float, float, float] | None = None,
) -> FloatArray:
    """The surface-free part of the kernels' ``consts`` (task, tolerances, reward, actions,
    episode ends, goal-frame units), shared by every engine: the arguments of
    :func:`make_consts`, with the object's surface length scale ``length_scale`` (metres,
    :func:`term_weights`) and the ``dense_scaling="total"`` divisor ``distance_scale``
    (metres). The surface fields (``C_V_*``, ``C_H_*``, ``C_ALPHA``, ...) stay 0."""
    consts = np.zeros(kernels.N_CONSTS)
    consts[kernels.C_RS] = args.sphere_radius
    slots = args.task.slots
    consts[kernels.C_SLOT_OBJECT], consts[kernels.C_SLOT_SPHERE] = slots[0], slots[1]
    consts[kernels.C_SLOT_SPIN] = slots[2]
    tol_object, tol_sphere, tol_spin = args.term_tolerances()
    consts[kernels.C_TOLERANCE] = tol_object
    consts[kernels.C_TOL_SPHERE] = tol_sphere
    consts[kernels.C_TOL_SPIN] = tol_spin
    consts[kernels.C_PER_TERM] = float(args.dense_scaling != "total")
    weights = term_weights(args, length_scale)
    consts[kernels.C_W_OBJECT], consts[kernels.C_W_SPHERE], consts[kernels.C_W_SPIN] = weights
    consts[kernels.C_BONUS] = args.success_bonus
    consts[kernels.C_STOP] = SINGULARITY_STOP
    consts[kernels.C_GOAL_REWARD] = float(goal_reward)
    consts[kernels.C_DENSE] = float(args.reward_type == "dense")
    consts[kernels.C_SCALE] = distance_scale
    consts[kernels.C_PENALTY] = args.off_surface_penalty
    consts[kernels.C_ACTION_COST] = args.action_cost
    consts[kernels.C_TERMINATE_ON_SUCCESS] = float(terminate_on_success)
    consts[kernels.C_MAX_STEPS] = 0.0 if max_episode_steps is None else float(max_episode_steps)
    consts[kernels.C_W_SCALE] = args.max_angular_speed
    consts[kernels.C_V_SCALE] = args.max_slip_speed
    consts[kernels.C_SLIP] = float(args.slip)
    consts[kernels.C_PRECISION] = args.precision_bonus
    consts[kernels.C_GOAL_FRAME] = float(args.observation == "goal_frame")
    units = args.term_tolerances() if observation_tolerances is None else observation_tolerances
    consts[kernels.C_OBS_OBJECT], consts[kernels.C_OBS_SPHERE] = units[0], units[1]
    consts[kernels.C_OBS_SPIN] = units[2] / args.sphere_radius  # radians
    return consts


TOLERANCE_ARGUMENTS = ("goal_tolerance", "object_tolerance", "sphere_tolerance", "spin_tolerance")
"""The arguments :func:`with_tolerances` may change (the success thresholds)."""


def with_tolerances(config: RollingContactConfig, **tolerances: Any) -> RollingContactConfig:
    """The configuration with other success tolerances (the arguments of
    :data:`TOLERANCE_ARGUMENTS`; every other argument, the surface and its tables kept),
    validated like the env's arguments: a tolerance curriculum's setter.

    :raises EnvConfigurationError: an argument outside :data:`TOLERANCE_ARGUMENTS`, or a
        value the argument refuses.
    """
    unknown = sorted(set(tolerances) - set(TOLERANCE_ARGUMENTS))
    if unknown:
        raise EnvConfigurationError(
            f"with_tolerances changes only {list(TOLERANCE_ARGUMENTS)}, got {unknown}"
        )
    values = {f: getattr(config.arguments, f) for f in EnvArguments.__dataclass_fields__}
    values.update(tolerances)
    arguments = EnvArguments(**values).validated()
    return _surface_config(arguments, config.surface, config.object_name)


def dense_weights(config: RollingContactConfig) -> tuple[float, float, float]:
    """Weights of ``d_obj`` (1/m), ``d_sph`` (1/m) and ``e_psi`` (1/rad) in the
    per-term dense rewards (docs/environments.md "Rewards"); 0 for unused terms.

    With the term ranges ``s = (L, pi R_s, pi)`` (``L`` the object's surface length scale)
    and the tolerances ``t`` in the same units: ``"per_term"`` weighs each used term by
    ``1 / (n s_i)`` (each term over its range, averaged); ``"tolerance"`` by
    ``(1 / t_i) / sum_j (s_j / t_j)`` (each term in tolerances, the sum scaled to [0, 1]).
    """
    return term_weights(config.arguments, config.metric.max_distance)


def term_weights(args: EnvArguments, length_scale: float) -> tuple[float, float, float]:
    """:func:`dense_weights` of validated arguments on an object whose surface length scale
    (the largest object distance) is ``length_scale`` metres."""
    task = args.task
    rs = float(args.sphere_radius)
    used = np.array([task.uses_object, task.uses_sphere, task.uses_spin], dtype=float)
    ranges = np.array([length_scale, np.pi * rs, np.pi])
    tol_object, tol_sphere, tol_spin = args.term_tolerances()
    tolerances = np.array([tol_object, tol_sphere, tol_spin / rs])
    if args.dense_scaling == "tolerance":
        weights = used / tolerances / float(np.sum(used * ranges / tolerances))
    else:
        weights = used / (ranges * float(np.sum(used)))
    return float(weights[0]), float(weights[1]), float(weights[2])


def _arguments(kwargs: dict[str, Any]) -> EnvArguments:
    """Validated :class:`EnvArguments` of env keyword arguments; errors name the argument."""
    unknown = sorted(set(kwargs) - set(EnvArguments.__dataclass_fields__))
    if unknown:
        # Python's own wording for each name, which argument-probing wrappers match on
        unexpected = "; ".join(f"unexpected keyword argument {name!r}" for name in unknown)
        raise UnknownEnvArgumentError(
            f"unknown argument(s) {unknown} ({unexpected}); allowed: "
            f"{sorted(EnvArguments.__dataclass_fields__)}"
        )
    return EnvArguments(**kwargs).validated()


def is_multi_object(obj: Any) -> bool:
    """Whether an ``object`` argument names several objects (a list, ``"random"`` or an
    object set ``"set:<folder>[@split]"``)."""
    return isinstance(obj, list | tuple) or (
        isinstance(obj, str) and (obj == RANDOM_OBJECT or obj.startswith(SET_PREFIX))
    )


def make_config(**kwargs: Any) -> RollingContactConfig:
    """Validate environment arguments (:class:`EnvArguments`) of one object; errors name the
    argument. A list or ``object="random"`` is refused here: :func:`make_configs`."""
    arguments = _arguments(kwargs)
    if is_multi_object(arguments.object):
        raise EnvConfigurationError(
            f"object={arguments.object!r} names several objects; make_config builds the "
            "configuration of one (use make_configs, as the envs do)"
        )
    surface, name = resolve_object(arguments.object)
    return _surface_config(arguments, surface, name)


def make_configs(**kwargs: Any) -> tuple[RollingContactConfig, ...]:
    """The configurations of every object of the ``object`` argument, in bank order.

    One object gives one configuration (:func:`make_config`); a list gives one per item
    (duplicates allowed: they weigh the uniform per-episode draw); ``"random"`` the bank of
    ``random_objects`` random shapes from seed ``random_seed`` (:func:`random_bank`). All
    share every other argument.
    """
    arguments = _arguments(kwargs)
    obj = arguments.object
    if isinstance(obj, tuple):
        resolved = [resolve_object(item) for item in obj]
    elif isinstance(obj, str) and obj == RANDOM_OBJECT:
        resolved = random_bank(arguments.random_objects, arguments.random_seed)
    elif isinstance(obj, str) and obj.startswith(SET_PREFIX):
        resolved = object_set_bank(obj)
    else:
        resolved = [resolve_object(obj)]
    if arguments.object_distance == "geodesic" and len(resolved) > 1:  # built with progress
        from rolling_env.geometry.geodesic import surface_geodesic_tables

        surface_geodesic_tables([surface for surface, _ in resolved])
    return tuple(_surface_config(arguments, surface, name) for surface, name in resolved)


def object_set_bank(source: str) -> list[tuple[FourierSurface, str]]:
    """The fitted objects of an object set (``"set:<folder>[@split]"``), named by the set.

    An object whose fit is refused is left out with an :class:`ObjectSetWarning` naming it
    and the reason (a real set holds objects the tube fit cannot describe yet); a set of
    which no object can be fitted is an error listing every reason.

    :raises EnvConfigurationError: no object of the selection could be fitted.
    """
    from rolling_env.geometry.object_sets import set_objects

    bank: list[tuple[FourierSurface, str]] = []
    refused: list[str] = []
    for name, path in set_objects(source):
        try:
            bank.append((resolve_object(path)[0], name))
        except GeometryError as exc:
            refused.append(f"{name}: {type(exc).__name__}: {exc}")
    if not bank:
        raise EnvConfigurationError(
            f"object={source!r}: no object of the set could be fitted:\n  " + "\n  ".join(refused)
        )
    for reason in refused:
        warnings.warn(f"object={source!r}: left out {reason}", ObjectSetWarning, stacklevel=3)
    return bank


RANDOM_SEED_ATTEMPTS = 4
"""``random_bank`` tries at most this many seeds per requested shape (then gives up)."""
# seed -> fitted surface, or the GeometryError of a fit the quality check rejects
_RANDOM: dict[int, FourierSurface | GeometryError] = {}


def _random_shape_or_error(seed: int) -> FourierSurface | GeometryError:
    """Random shape ``seed`` fitted once per process (the fit cache holds it across them)."""
    from rolling_env.geometry.random_shapes import random_surface

    if seed not in _RANDOM:
        try:
            _RANDOM[seed] = random_surface(seed)
        except GeometryError as exc:
            _RANDOM[seed] = exc.with_traceback(None)  # keep the message, not the frames
    return _RANDOM[seed]


def _random_shape(seed: int) -> FourierSurface:
    """``object="random-<seed>"``: the shape, or the quality check's error for its fit."""
    entry = _random_shape_or_error(seed)
    if isinstance(entry, GeometryError):
        raise entry
    return entry


def random_bank(count: int, first_seed: int) -> list[tuple[FourierSurface, str]]:
    """``count`` fitted random shapes (:func:`rolling_env.geometry.random_shapes.random_surface`,
    the fit cache): seeds ``first_seed, first_seed + 1, ...``, skipping the few seeds whose
    fit the pipeline's quality check rejects (deterministically: the bank depends only on
    ``count`` and ``first_seed``). Names are ``"random-<seed>"``."""
    bank: list[tuple[FourierSurface, str]] = []
    seed = first_seed
    limit = first_seed + RANDOM_SEED_ATTEMPTS * count + 8
    while len(bank) < count:
        if seed >= limit:
            raise EnvConfigurationError(
                f"object='random': only {len(bank)} of random_objects={count} shapes from "
                f"random_seed={first_seed} passed the fit check within seeds "
                f"[{first_seed}, {limit})"
            )
        entry = _random_shape_or_error(seed)
        if not isinstance(entry, GeometryError):  # a rejected fit is not in the bank
            bank.append((entry, random_shape_name(seed)))
        seed += 1
    return bank


def _surface_config(
    arguments: EnvArguments, surface: FourierSurface, name: str, check_fit: bool = True
) -> RollingContactConfig:
    """The configuration of one resolved surface (its metric and goal space, memoised);
    ``check_fit=False`` skips the sphere-fit check (a caller that checks with its own
    message: the domain randomisation's variants)."""
    metric = _METRICS.get(surface)
    if metric is None:  # tabulated once per surface object, shared by its envs
        metric = ObjectMetric(surface)
        _METRICS[surface] = metric
    geodesic = None
    if arguments.object_distance == "geodesic":
        from rolling_env.geometry.geodesic import surface_geodesic_table

        geodesic = surface_geodesic_table(surface)  # cached with the fitted surface
    goals = GoalSpace(
        arguments.task, metric, arguments.sphere_radius, arguments.term_tolerances(), geodesic
    )
    config = RollingContactConfig(
        arguments=arguments, surface=surface, object_name=name, metric=metric, goals=goals
    )
    from rolling_env.envs.sphere_fit import check_sphere_fits  # imports this module

    if check_fit:
        check_sphere_fits(config)  # refuses only a radius that cannot work on the object
    return config
