"""Domain randomisation of the rolling-contact envs (issue 26): what is drawn, from what.

Every randomisation is off by default; off, the envs compute exactly what they did before
(no draw is made, no code of this module runs in a step). The per-episode values are drawn
at reset from the generator that samples the episode (a single env's ``np_random``, a
batched row's own generator after ``reset(seed=[...])``, else the engine's pooled
generator), so seeding stays deterministic and rows are independent draws:

- **geometry** (``sphere_radius_range``, ``object_scale_range``): the sphere radius and
  the object's scale enter the compiled kernel parameters (the packed surface), the
  distance tables, the success thresholds and the reward constants, i.e. everything
  ``compute_reward`` needs to relabel a goal exactly. So each range is sampled on
  ``randomisation_levels`` evenly spaced values including both ends (a precomputed set:
  :func:`variant_configs` builds one configuration per object x scale x radius, once, and
  the engine rolls every row on its variant through the multi-object bank kernels). The
  episode's variant is drawn uniformly (each range uniform on its levels, independently).
- **action delay** (``max_action_delay = k``): an integer ``d`` in ``0..k`` per episode;
  the action applied at step ``t`` is the one commanded at step ``t - d`` (zero velocity
  for the first ``d`` steps of the episode).
- **slip** (``slip_speed_range``, with ``slip=True``): the slip velocity of a unit slip
  action (``max_slip_speed``, m/s) per episode, uniform in the range: how strongly the
  commanded slip actually moves the contact.
- **per-step noise**: ``action_noise`` (Gaussian std, rad/s) on the applied angular
  velocity, clipped to ``+-max_angular_speed`` (the action bounds); ``observation_noise``
  (Gaussian std per element group, :data:`NOISE_GROUPS`, in the observation's own units)
  on the measured elements of the observation, clipped to the observation space. Noise
  never enters ``achieved_goal`` or ``desired_goal``: ``compute_reward`` of the goal env
  stays exact for HER relabelling, and the step reward is that of the true state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from rolling_env import checks
from rolling_env.envs.kernels import _jit
from rolling_env.errors import DomainRandomisationError

if TYPE_CHECKING:  # config imports arguments, which imports this module lazily
    from rolling_env.envs.arguments import EnvArguments
    from rolling_env.envs.config import RollingContactConfig

FloatArray = NDArray[np.float64]

NOISE_GROUPS: dict[str, str] = {
    "object_contact": "features 0-2: cos u_g, sin u_g, v_n",
    "sphere_contact": "features 3-5: n_s",
    "spin": "features 6-7: cos psi, sin psi",
    "shape": "features 8-11: size, slope, curvature, skeleton scale",
    "goal_offset": "Box only: the two goal offsets (wrapped du / pi, dv / v-range)",
    "goal_frame": "observation='goal_frame': the goal-frame block (errors in tolerances)",
}
"""Element groups of ``observation_noise`` (a dict ``{group: std}``; a number sets every
group). Units: those of the elements, which are dimensionless (features and offsets in
[-1, 1]; goal-frame errors in tolerances, its curvatures squashed to [-1, 1]). The goal
encodings (desired and achieved goal) are never noised."""

INFO_KEYS: dict[str, str] = {
    "domain_index": "the episode's variant in the precomputed set (geometry ranges only)",
    "sphere_radius": "the episode's sphere radius R_s (m)",
    "object_scale": "the episode's object scale factor",
    "action_delay": "the episode's action delay (control steps)",
    "slip_speed": "the episode's slip velocity of a unit slip action (m/s)",
}
"""The per-episode draws in ``info`` (only the keys of active randomisations)."""


def check_observation_noise(value: Any) -> float | tuple[tuple[str, float], ...]:
    """``observation_noise``: a std >= 0 for every group, or ``{group: std}`` (returned as
    sorted pairs, hashable).

    :raises DomainRandomisationError: a negative or non-finite std, an unknown group.
    """
    name = "observation_noise"
    requirement = "a finite std >= 0 (observation units)"
    if not isinstance(value, dict):
        return checks.finite_number(value, name, requirement, DomainRandomisationError, low=0.0)
    unknown = sorted(str(k) for k in value if k not in NOISE_GROUPS)
    if unknown:
        raise DomainRandomisationError(
            f"observation_noise: unknown group(s) {unknown}; the groups are {list(NOISE_GROUPS)}"
        )
    return tuple(
        (group, checks.finite_number(
            std, f"observation_noise[{group!r}]", requirement, DomainRandomisationError,
            low=0.0,
        ))
        for group, std in sorted(value.items())
    )  # fmt: skip


def levels(bounds: tuple[float, float] | None, count: int) -> tuple[float, ...] | None:
    """The precomputed values of a range: ``count`` evenly spaced values from ``low`` to
    ``high`` (both included; one value if ``low == high``); None for no range."""
    if bounds is None:
        return None
    low, high = bounds
    if low == high:
        return (low,)
    return tuple(float(x) for x in np.linspace(low, high, count))


@dataclass(frozen=True)
class Randomisation:
    """The randomisation settings of validated env arguments (:meth:`of`)."""

    radii: tuple[float, ...] | None
    scales: tuple[float, ...] | None
    noise: tuple[tuple[str, float], ...]
    action_noise: float
    max_delay: int
    slip_range: tuple[float, float] | None

    @classmethod
    def of(cls, arguments: EnvArguments) -> Randomisation:
        """The settings of ``arguments`` (validated :class:`~.arguments.EnvArguments`)."""
        count = int(arguments.randomisation_levels)
        noise = arguments.observation_noise
        pairs = (
            tuple((group, float(noise)) for group in NOISE_GROUPS)
            if not isinstance(noise, tuple)
            else noise
        )
        return cls(
            radii=levels(arguments.sphere_radius_range, count),
            scales=levels(arguments.object_scale_range, count),
            noise=tuple((g, s) for g, s in pairs if s > 0.0),
            action_noise=float(arguments.action_noise),
            max_delay=int(arguments.max_action_delay),
            slip_range=arguments.slip_speed_range,
        )

    @property
    def geometric(self) -> bool:
        """The sphere radius or the object scale varies (a precomputed variant set)."""
        return self.radii is not None or self.scales is not None

    @property
    def acts(self) -> bool:
        """The applied action differs from the commanded one (delay, noise, slip speed)."""
        return self.max_delay > 0 or self.action_noise > 0.0 or self.slip_range is not None

    @property
    def observes(self) -> bool:
        """The observation carries noise."""
        return bool(self.noise)

    @property
    def active(self) -> bool:
        """Any randomisation is on."""
        return self.geometric or self.acts or self.observes

    def info_keys(self) -> tuple[str, ...]:
        """The keys of :data:`INFO_KEYS` that this randomisation puts in ``info``."""
        on = {
            "domain_index": self.geometric,
            "sphere_radius": self.radii is not None,
            "object_scale": self.scales is not None,
            "action_delay": self.max_delay > 0,
            "slip_speed": self.slip_range is not None,
        }
        return tuple(key for key in INFO_KEYS if on[key])


def noise_std(
    noise: Sequence[tuple[str, float]], goal_conditioned: bool, goal_dim: int, frame: int
) -> FloatArray:
    """The std of every element of the noised observation array: the Box observation
    (14 + g + frame,) or the Dict's ``observation`` (12 + frame,); 0 on the goal
    encoding."""
    std = dict(noise)
    spans = [
        ("object_contact", 3), ("sphere_contact", 3), ("spin", 2), ("shape", 4),
    ]  # fmt: skip
    if not goal_conditioned:
        spans += [("", goal_dim), ("goal_offset", 2)]
    spans.append(("goal_frame", frame))
    return np.concatenate([np.full(width, std.get(group, 0.0)) for group, width in spans])


def check_radius_fits(
    config: RollingContactConfig, radius: float, scale: float, argument: str
) -> None:
    """Refuse a sphere radius (the top of the radius range, or the fixed radius) that
    exceeds the largest usable radius (:func:`.sphere_fit.largest_sphere_radius`) of a
    (scaled) object.

    :raises DomainRandomisationError: naming the argument, the value, the object, the scale
        and the largest radius.
    """
    from rolling_env.envs.sphere_fit import largest_sphere_radius

    largest = largest_sphere_radius(config)
    if radius <= largest:
        return
    at = "" if scale == 1.0 else f" at object scale {scale:.4g}"
    raise DomainRandomisationError(
        f"{argument}: sphere radius {checks.plain(radius)} m exceeds the largest sphere "
        f"radius that works on {config.object_name!r}{at}, {largest:.3g} m "
        "(rolling_env.envs.sphere_fit: start region mostly singular, or one full-speed step "
        "crosses it)"
    )


@dataclass(frozen=True)
class Variants:
    """The precomputed variant set: one configuration per object x scale x radius, in that
    nesting (variant ``(k S + s) R + r``), with each variant's object, radius and scale."""

    configs: tuple[RollingContactConfig, ...]
    object_of: NDArray[np.int64]
    radius_of: FloatArray
    scale_of: FloatArray

    @property
    def per_object(self) -> int:
        """Variants per object (``S R``)."""
        return len(self.configs) // (int(self.object_of.max()) + 1)


MAX_VARIANTS = 256
"""Most variants (objects x scales x radii) an env may hold: the bank stacks every variant's
tables (about 1.9 MB each with the geodesic distance), so 256 is about 0.5 GB."""


def variant_configs(
    configs: Sequence[RollingContactConfig], randomisation: Randomisation
) -> Variants:
    """The variant set of the objects ``configs`` (:class:`Variants`); each variant's
    largest radius is checked first (:func:`check_radius_fits`).

    A scaled object is the fitted surface magnified (:func:`.geometry.scaling.scale_surface`,
    no refit); its metric is tabulated again, its geodesic table is the original's scaled.
    """
    from rolling_env.envs.config import _surface_config
    from rolling_env.geometry.scaling import scale_surface, share_scaled_geodesic_table

    scales = randomisation.scales or (1.0,)
    count = len(configs) * len(scales) * len(randomisation.radii or (1.0,))
    if count > MAX_VARIANTS:
        raise DomainRandomisationError(
            f"{len(configs)} objects x {len(scales)} scales x "
            f"{len(randomisation.radii or (1.0,))} radii = {count} variants, more than "
            f"{MAX_VARIANTS} (each holds its own tables, about 1.9 MB with the geodesic "
            "distance); lower randomisation_levels or use fewer objects"
        )
    out: list[RollingContactConfig] = []
    object_of: list[int] = []
    radius_of: list[float] = []
    scale_of: list[float] = []
    for k, config in enumerate(configs):
        arguments = config.arguments
        radii = randomisation.radii or (float(arguments.sphere_radius),)
        argument = (
            f"sphere_radius_range={arguments.sphere_radius_range!r}"
            if randomisation.radii is not None
            else f"sphere_radius={checks.plain(arguments.sphere_radius)} with "
            f"object_scale_range={arguments.object_scale_range!r}"
        )
        for scale in scales:
            surface = scale_surface(config.surface, scale)
            if surface is not config.surface and arguments.object_distance == "geodesic":
                share_scaled_geodesic_table(config.surface, surface, scale)
            top = dataclasses.replace(arguments, sphere_radius=max(radii))
            check_radius_fits(
                _surface_config(top, surface, config.object_name, check_fit=False),
                max(radii), scale, argument,
            )  # fmt: skip
            for radius in radii:
                variant = dataclasses.replace(arguments, sphere_radius=radius)
                out.append(_surface_config(variant, surface, config.object_name))
                object_of.append(k)
                radius_of.append(radius)
                scale_of.append(scale)
    return Variants(
        tuple(out),
        np.array(object_of, dtype=np.int64),
        np.array(radius_of),
        np.array(scale_of),
    )


def check_slip_range(arguments: EnvArguments) -> None:
    """``slip_speed_range`` needs ``slip=True`` (there is no slip to randomise otherwise).

    :raises DomainRandomisationError: naming the range.
    """
    if arguments.slip_speed_range is not None and not arguments.slip:
        raise DomainRandomisationError(
            f"slip_speed_range={arguments.slip_speed_range!r} needs slip=True (without slip "
            "the action has no slip velocity to randomise)"
        )


@_jit
def apply_actions(
    actions: FloatArray, history: FloatArray, elapsed: NDArray[np.int64],
    delay: NDArray[np.int64], noise: FloatArray, w_scale: float, slip_speed: FloatArray,
    omega: FloatArray, slip: FloatArray,
) -> None:  # fmt: skip
    """The applied velocities of the commanded (clipped) actions (B, A), row by row: the
    action of ``delay[b]`` steps ago (``history`` (B, k + 1, A), zero before the episode's
    first; this step's written into slot ``elapsed[b] % (k + 1)``), its angular velocity
    ``a w_scale + noise`` (rad/s) clipped to ``+-w_scale`` into ``omega`` (B, 3) and, for
    A = 5, its slip velocity ``a slip_speed[b]`` (m/s) into ``slip`` (B, 2). With no delay
    and zero noise ``omega`` is exactly ``a w_scale``, as :func:`.kernels.prepare_actions`
    writes it."""
    n, width = actions.shape
    slots = history.shape[1]
    for b in range(n):
        t = elapsed[b]
        for j in range(width):
            history[b, t % slots, j] = actions[b, j]
        source = (t - delay[b]) % slots  # Python's modulo: in [0, slots)
        for j in range(3):
            x = history[b, source, j] * w_scale + noise[b, j]
            omega[b, j] = min(max(x, -w_scale), w_scale)
        if width == 5:
            slip[b, 0] = history[b, source, 3] * slip_speed[b]
            slip[b, 1] = history[b, source, 4] * slip_speed[b]


@_jit
def add_noise(
    values: NDArray[np.float32], noise: FloatArray, low: FloatArray, high: FloatArray,
    out: NDArray[np.float32],
) -> None:  # fmt: skip
    """``out = clip(values + noise, low, high)`` (rows (n, W) against bounds (W,)), in
    float64 then rounded to float32 (bounds that are float32 values stay bounds)."""
    for b in range(values.shape[0]):
        for j in range(values.shape[1]):
            x = np.float64(values[b, j]) + noise[b, j]
            out[b, j] = min(max(x, low[j]), high[j])
