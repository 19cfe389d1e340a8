"""The environment arguments, defined once: defaults, units, ranges and meanings.

:class:`EnvArguments` is the single definition. Its field metadata drives

- validation (:meth:`EnvArguments.validated`: every error names the argument and its range),
- the ``## Arguments`` table of the env docstrings and of docs/environments.md
  (:func:`arguments_table`; tests/envs/test_arguments.py checks both match it).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from rolling_env import checks
from rolling_env.catalog import RANDOM_OBJECT, SET_PREFIX
from rolling_env.errors import EnvConfigurationError

REWARD_TYPES = ("dense", "sparse")
DENSE_SCALINGS = ("total", "per_term", "tolerance")
OBJECT_DISTANCES = ("chart", "geodesic")
OBSERVATIONS = ("default", "goal_frame")
GEOMETRIES = ("tube", "atlas")
RENDER_MODES = ("human", "rgb_array")


def _meta(unit: str, allowed: str, meaning: str, check: str) -> dict[str, str]:
    """Field metadata: documentation and the name of the argument's check."""
    return {"unit": unit, "allowed": allowed, "meaning": meaning, "check": check}


@dataclass(frozen=True)
class EnvArguments:
    """Keyword arguments of every rolling-contact env (single, goal, batched)."""

    object: Any = field(
        default="carrot",
        metadata=_meta(
            "-",
            "name, file, surface, list, random[-N]",
            "several: one per episode",
            "object",
        ),
    )
    random_objects: int = field(
        default=64,
        metadata=_meta("-", "1..10000", "object='random': shapes in the bank", "random_objects"),
    )
    random_seed: int = field(
        default=0,
        metadata=_meta("-", ">= 0", "object='random': first shape seed", "random_seed"),
    )
    sphere_radius: float = field(
        default=0.01, metadata=_meta("m", "> 0", "R_s, the rolling sphere's radius", "positive")
    )
    slip: bool = field(
        default=False, metadata=_meta("-", "bool", "add the slip velocities (v_x, v_y)", "bool")
    )
    task: Any = field(
        default="contacts",
        metadata=_meta("-", "object, contacts, full", "what the goal constrains", "task"),
    )
    reward_type: str = field(
        default="dense", metadata=_meta("-", "dense, sparse", "reward shape", "reward_type")
    )
    goal_tolerance: float | None = field(
        default=0.01,
        metadata=_meta(
            "m",
            "None, > 0",
            "v0: one threshold, all terms; None: 3 below",
            "goal_tolerance",
        ),
    )
    object_tolerance: float = field(
        default=0.005,
        metadata=_meta(
            "m", "> 0", "success radius on the object",
            "positive",
        ),
    )  # fmt: skip
    sphere_tolerance: float = field(
        default=0.3,
        metadata=_meta(
            "rad", "(0, pi]", "success angle on the sphere",
            "angle",
        ),
    )  # fmt: skip
    spin_tolerance: float = field(
        default=0.2,
        metadata=_meta("rad", "(0, pi]", "success spin error", "angle"),
    )
    object_distance: str = field(
        default="chart",
        metadata=_meta(
            "-",
            "chart, geodesic",
            "the object term's metric",
            "object_distance",
        ),
    )
    dense_scaling: str = field(
        default="total",
        metadata=_meta(
            "-",
            "total, per_term, tolerance",
            "dense term weights",
            "dense_scaling",
        ),
    )
    success_bonus: float = field(
        default=0.0,
        metadata=_meta("reward", ">= 0", "added at every step within tolerance", "non_negative"),
    )
    precision_bonus: float = field(
        default=0.0,
        metadata=_meta(
            "reward", ">= 0", "times mean(1 - d_i/t_i), within tolerance",
            "non_negative",
        ),
    )  # fmt: skip
    observation: str = field(
        default="default",
        metadata=_meta(
            "-", "default, goal_frame", "goal_frame: + action-frame errors",
            "observation",
        ),
    )  # fmt: skip
    control_dt: float = field(
        default=0.05, metadata=_meta("s", "> 0", "simulated time per step", "positive")
    )
    substeps: int = field(
        default=1, metadata=_meta("-", "1..1000", "RK4 steps per control step", "substeps")
    )
    step_tolerance: float | None = field(
        default=None,
        metadata=_meta(
            "m", "None, > 0", "adaptive steps (exact model): error per substep",
            "step_tolerance",
        ),
    )  # fmt: skip
    max_angular_speed: float = field(
        default=5.0, metadata=_meta("rad/s", "> 0", "angular velocity of action 1.0", "positive")
    )
    max_slip_speed: float = field(
        default=0.05, metadata=_meta("m/s", "> 0", "slip velocity of action 1.0", "positive")
    )
    action_cost: float = field(
        default=0.0,
        metadata=_meta("reward", ">= 0", "dense-reward weight of mean(a**2)", "non_negative"),
    )
    off_surface_penalty: float = field(
        default=200.0,
        metadata=_meta("reward", ">= 0", "subtracted when the episode fails", "non_negative"),
    )
    v_margin: float = field(
        default=0.1,
        metadata=_meta("-", "[0, 0.5)", "v-range fraction kept free at each end", "fraction"),
    )
    max_goal_distance: float | None = field(
        default=None,
        metadata=_meta(
            "m", "None, > tolerance", "goals this close to the start", "max_goal_distance"
        ),
    )
    terminate_on_success: bool = field(
        default=False, metadata=_meta("-", "bool", "end at the goal (Box only)", "bool")
    )
    render_mode: str | None = field(
        default=None,
        metadata=_meta("-", "None, rgb_array, human", "Gymnasium render mode", "render_mode"),
    )
    model: str = field(
        default="paper", metadata=_meta("-", "paper, exact", "rolling model", "model")
    )
    backend: str = field(
        default="auto", metadata=_meta("-", "auto, compiled, numpy", "kinematics path", "backend")
    )
    geometry: str = field(
        default="tube",
        metadata=_meta(
            "-", "tube, atlas", "atlas: the whole closed surface (v2)",
            "geometry",
        ),
    )  # fmt: skip
    # --- domain randomisation (issue 26; docs/environments.md "Domain randomisation") ----
    sphere_radius_range: tuple[float, float] | None = field(
        default=None,
        metadata=_meta(
            "m", "None, (lo, hi), 0 < lo <= hi", "per-episode R_s (levels)",
            "radius_range",
        ),
    )  # fmt: skip
    object_scale_range: tuple[float, float] | None = field(
        default=None,
        metadata=_meta(
            "-", "None, (lo, hi), 0 < lo <= hi", "per-episode object scale",
            "scale_range",
        ),
    )  # fmt: skip
    randomisation_levels: int = field(
        default=5,
        metadata=_meta("-", "1..32", "precomputed values per range above", "levels"),
    )
    observation_noise: Any = field(
        default=0.0,
        metadata=_meta(
            "obs", ">= 0, {group: >= 0}", "Gaussian std per step",
            "observation_noise",
        ),
    )  # fmt: skip
    action_noise: float = field(
        default=0.0,
        metadata=_meta("rad/s", ">= 0", "Gaussian std on omega per step", "non_negative"),
    )
    max_action_delay: int = field(
        default=0,
        metadata=_meta("steps", "0..100", "per-episode delay drawn in 0..k", "delay"),
    )
    slip_speed_range: tuple[float, float] | None = field(
        default=None,
        metadata=_meta(
            "m/s", "None, (lo, hi), 0 < lo <= hi", "slip: per-episode speed",
            "slip_range",
        ),
    )  # fmt: skip

    def validated(self) -> EnvArguments:
        """A copy with every value checked and normalised (floats, ints, bools)."""
        values = {f.name: _check(f, getattr(self, f.name)) for f in dataclasses.fields(self)}
        arguments = EnvArguments(**values)
        _check_step_tolerance(arguments)
        mgd = values["max_goal_distance"]
        smallest = min(arguments.term_tolerances_used())
        if mgd is not None and mgd <= smallest:
            which = (
                "goal_tolerance"
                if arguments.goal_tolerance is not None
                else "the smallest term tolerance of the task"
            )
            raise EnvConfigurationError(
                f"max_goal_distance must be > {which} = {checks.plain(smallest)} (metres; a "
                f"goal that close counts as reached at reset), got {checks.plain(mgd)}"
            )
        from rolling_env.envs.randomisation import check_slip_range

        check_slip_range(arguments)
        return arguments

    def term_tolerances(self) -> tuple[float, float, float]:
        """Success thresholds of the object, sphere and spin terms, in metres.

        ``goal_tolerance`` (v0) on every term; otherwise ``object_tolerance``,
        ``R_s sphere_tolerance`` and ``R_s spin_tolerance`` (the spin compared as
        ``R_s e_psi``, the sphere contact as its great-circle arc ``d_sph``).
        """
        if self.goal_tolerance is not None:
            tol = float(self.goal_tolerance)
            return tol, tol, tol
        rs = float(self.sphere_radius)
        return (
            float(self.object_tolerance),
            rs * float(self.sphere_tolerance),
            rs * float(self.spin_tolerance),
        )

    def term_tolerances_used(self) -> tuple[float, ...]:
        """:meth:`term_tolerances` of the terms the task uses (task validated)."""
        from rolling_env.envs.tasks import TERMS, get_task

        used = get_task(self.task).terms
        return tuple(
            t for t, name in zip(self.term_tolerances(), TERMS, strict=True) if name in used
        )


TOLERANCE_TIERS: dict[str, dict[str, Any]] = {
    "tight": {
        "goal_tolerance": None,
        "object_tolerance": 0.005,
        "sphere_tolerance": 0.3,
        "spin_tolerance": 0.2,
    },
    "loose": {
        "goal_tolerance": None,
        "object_tolerance": 0.01,
        "sphere_tolerance": 1.0,
        "spin_tolerance": 1.0,
    },
}
"""The two tolerance tiers results are reported at (issue 13), as env keyword arguments:
"tight" = the v1 defaults (5 mm on the object, 0.3 rad on the sphere, 0.2 rad of spin; the
headline), "loose" = 10 mm, 1 rad, 1 rad (what v0's single 1 cm meant with the 10 mm
sphere). :func:`tier_tolerances` converts one to metres."""


def tier_tolerances(tier: str, sphere_radius: float) -> tuple[float, float, float]:
    """The ``(object, sphere, spin)`` thresholds in metres of a tier of
    :data:`TOLERANCE_TIERS` for a sphere of radius ``sphere_radius`` (metres)."""
    if tier not in TOLERANCE_TIERS:
        raise EnvConfigurationError(
            f"tolerance tier must be one of {list(TOLERANCE_TIERS)}, got {checks.plain(tier)}"
        )
    arguments = EnvArguments(sphere_radius=float(sphere_radius), **TOLERANCE_TIERS[tier])
    return arguments.validated().term_tolerances()


def _check_step_tolerance(arguments: EnvArguments) -> None:
    """``step_tolerance`` needs a model with error-controlled kernels on the compiled path."""
    if arguments.step_tolerance is None:
        return
    from rolling_env.kinematics.models import get_model

    kernels = get_model(arguments.model).compiled
    if kernels is None or kernels.error_controlled is None or arguments.backend == "numpy":
        raise EnvConfigurationError(
            f"step_tolerance={checks.plain(arguments.step_tolerance)} needs the compiled "
            f"error-controlled steps of model='exact' (got model={arguments.model!r}, "
            f"backend={arguments.backend!r})"
        )


def _check(spec: dataclasses.Field[Any], value: Any) -> Any:
    """Check one argument by the ``check`` of its field metadata."""
    name, meta = spec.name, spec.metadata
    kind = meta["check"]
    err = EnvConfigurationError
    if kind == "positive":
        return checks.positive_number(value, name, f"a finite number > 0 ({meta['unit']})", err)
    if kind == "non_negative":
        requirement = f"a finite number >= 0 ({meta['unit']} units)"
        return checks.finite_number(value, name, requirement, err, low=0.0)
    if kind == "fraction":
        return checks.finite_number(
            value, name, "a fraction in [0, 0.5)", err, low=0.0, high=0.5, high_inclusive=False
        )
    if kind == "substeps":
        return checks.integer(value, name, "an integer in [1, 1000]", err, low=1, high=1000)
    if kind == "step_tolerance":
        if value is None:
            return None
        return checks.positive_number(value, name, "None or a finite number > 0 (metres)", err)
    if kind == "bool":
        return checks.boolean(value, name, err)
    if kind == "goal_tolerance":
        if value is None:
            return None
        return checks.positive_number(value, name, "None or a finite number > 0 (metres)", err)
    if kind == "angle":
        return checks.finite_number(
            value, name, "an angle in (0, pi] (radians)", err, low=0.0, high=math.pi,
            low_inclusive=False,
        )  # fmt: skip
    if kind in ("object_distance", "dense_scaling", "observation", "geometry"):
        allowed = {
            "object_distance": OBJECT_DISTANCES,
            "dense_scaling": DENSE_SCALINGS,
            "observation": OBSERVATIONS,
            "geometry": GEOMETRIES,
        }[kind]
        if value not in allowed:
            raise err(f"{name} must be one of {list(allowed)}, got {checks.plain(value)}")
        return value
    if kind == "max_goal_distance":
        if value is None:
            return None
        return checks.positive_number(value, name, "None or a finite number > 0 (metres)", err)
    if kind == "reward_type":
        if value not in REWARD_TYPES:
            raise err(f"reward_type must be one of {list(REWARD_TYPES)}, got {checks.plain(value)}")
        return value
    if kind == "render_mode":
        if value is not None and value not in RENDER_MODES:
            raise err(
                f"render_mode must be None or one of {list(RENDER_MODES)}, got "
                f"{checks.plain(value)}"
            )
        return value
    if kind == "task":
        from rolling_env.envs.tasks import get_task

        return get_task(value)
    if kind == "model":
        from rolling_env.errors import KinematicsError
        from rolling_env.kinematics.models import get_model

        try:
            return get_model(value).name
        except KinematicsError as exc:
            raise err(str(exc)) from None
    if kind == "backend":
        from rolling_env.kinematics.compiled_surface import BACKENDS

        if value not in BACKENDS:
            raise err(f"backend must be one of {list(BACKENDS)}, got {checks.plain(value)}")
        return value
    if kind == "random_objects":
        return checks.integer(value, name, "an integer in [1, 10000]", err, low=1, high=10000)
    if kind == "random_seed":
        return checks.integer(value, name, "an integer >= 0 (a shape seed)", err, low=0)
    if kind == "object":
        return _check_object(value)
    if kind in RANGE_CHECKS:
        return check_range(value, name, meta["unit"])
    if kind == "levels":
        return checks.integer(value, name, "an integer in [1, 32]", err, low=1, high=32)
    if kind == "delay":
        return checks.integer(value, name, "an integer in [0, 100] (steps)", err, low=0, high=100)
    if kind == "observation_noise":
        from rolling_env.envs.randomisation import check_observation_noise

        return check_observation_noise(value)
    return value


RANGE_CHECKS = ("radius_range", "scale_range", "slip_range")
"""Check kinds of the per-episode ranges ``(low, high)`` (None: off)."""


def check_range(value: Any, name: str, unit: str) -> tuple[float, float] | None:
    """A per-episode range: None, or ``(low, high)`` of finite numbers with
    ``0 < low <= high`` (returned as a tuple of floats).

    :raises DomainRandomisationError: naming the argument and the offending value.
    """
    from rolling_env.errors import DomainRandomisationError

    if value is None:
        return None
    units = "" if unit == "-" else f" ({unit})"
    if isinstance(value, str) or not isinstance(value, list | tuple) or len(value) != 2:
        raise DomainRandomisationError(
            f"{name} must be None or a pair (low, high){units} with 0 < low <= high, got "
            f"{checks.plain(value)}"
        )
    low, high = (
        checks.finite_number(
            v, f"{name}[{i}]", f"a finite number > 0{units}", DomainRandomisationError,
            low=0.0, low_inclusive=False,
        )
        for i, v in enumerate(value)
    )  # fmt: skip
    if low > high:
        raise DomainRandomisationError(
            f"{name}=({checks.plain(value[0])}, {checks.plain(value[1])}) is reversed: low must "
            "be <= high"
        )
    return low, high


def _check_object(value: Any) -> Any:
    """``object``: one object (resolved by ``config.resolve_object``), ``"random"``, an
    object set ``"set:<folder>[@split]"`` (:mod:`rolling_env.geometry.object_sets`), or a
    non-empty list/tuple of objects (returned as a tuple)."""
    if isinstance(value, list | tuple):
        if len(value) == 0:
            raise EnvConfigurationError(
                "object must be a built-in name, a file, a FourierSurface, 'random' or a "
                "non-empty list of objects, got an empty list"
            )
        for item in value:
            if isinstance(item, list | tuple) or (isinstance(item, str) and item == RANDOM_OBJECT):
                raise EnvConfigurationError(
                    "object: a list holds single objects (built-in names, files, "
                    f"FourierSurfaces), not {item!r}"
                )
        return tuple(value)
    if isinstance(value, str) and value.startswith(SET_PREFIX):
        from rolling_env.geometry.object_sets import set_objects

        set_objects(value)  # an unreadable folder, empty split, ... named here, not at fit time
    return value


BOX_ONLY_ARGUMENTS = ("terminate_on_success",)
"""Arguments of the Box variant that the goal-conditioned variant refuses (other than at
their defaults): :func:`check_box_only` is the one refusal, the engine calls it."""


def check_box_only(values: dict[str, Any], goal_conditioned: bool) -> None:
    """Refuse a Box-only argument set away from its default on the goal variant.

    :param values: argument name -> value (names outside :data:`BOX_ONLY_ARGUMENTS` are
        ignored).
    :raises EnvConfigurationError: naming the argument and its value.
    """
    if not goal_conditioned:
        return
    defaults = {f.name: f.default for f in dataclasses.fields(EnvArguments)}
    for name in BOX_ONLY_ARGUMENTS:
        if name in values and values[name] != defaults[name]:
            raise EnvConfigurationError(
                f"{name}={checks.plain(values[name])} applies to the Box variant only "
                "(goal-conditioned episodes never end on success, the HER convention)"
            )


def argument_names(goal_conditioned: bool = False) -> tuple[str, ...]:
    """Names of the env keyword arguments, in definition order.

    :param goal_conditioned: for the Dict (goal) variant, which has no Box-only arguments.
    """
    names = tuple(f.name for f in dataclasses.fields(EnvArguments))
    return tuple(n for n in names if not (goal_conditioned and n in BOX_ONLY_ARGUMENTS))


def arguments_table() -> str:
    """The Markdown ``Arguments`` table (argument, v0 and v1 defaults, unit, allowed,
    meaning); the v0 default is the field's, the v1 column shows what the ``-v1`` ids set
    (:data:`rolling_env.envs.registration.VERSIONS`)."""
    from rolling_env.envs.registration import VERSIONS

    v1 = VERSIONS["v1"]
    lines = [
        "| Argument | Default (v0) | v1 | Unit | Allowed | Meaning |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for spec in dataclasses.fields(EnvArguments):
        meta = spec.metadata
        default = repr(spec.default)
        newer = repr(v1[spec.name]) if spec.name in v1 else "="
        lines.append(
            f"| {spec.name} | {default} | {newer} | {meta['unit']} | {meta['allowed']} "
            f"| {meta['meaning']} |"
        )
    return "\n".join(lines)


ARGUMENT_NAMES = tuple(f.name for f in dataclasses.fields(EnvArguments))
