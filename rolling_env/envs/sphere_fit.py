"""Which sphere radii can work on an object: the check that refuses impossible ones.

Two things make a sphere radius ``R_s`` unusable on an object whatever the policy does:

- **the start region is mostly singular**: the contact is sampled (and must stay) where the
  model's margin ``1 + R_s k`` is at least ``SINGULARITY_MARGIN`` (``k`` the curvature the
  model uses: the paper's ``k_nu``, or the exact model's smaller principal curvature). The
  margin is linear in ``R_s``, so the share of the start region that is usable falls as the
  sphere grows; below :data:`MIN_USABLE_SHARE` the sphere does not fit the object's concave
  parts (an empty start region is the extreme case).
- **one step crosses the object**: a full-speed step rolls the sphere's surface by
  ``R_s * max_angular_speed * control_dt``; when that is more than three quarters of the
  start region's length along the skeleton (:data:`MAX_STEP_SHARE`), the contact leaves it
  within a step or two from any start.

:func:`largest_sphere_radius` is the largest radius that passes both; the envs refuse a
larger one (:func:`check_sphere_fits`) with an error that names it. Only configurations
that cannot work are refused: every accepted one behaves exactly as before.
"""

from __future__ import annotations

import math

import numpy as np

from rolling_env.checks import plain
from rolling_env.envs.config import SINGULARITY_MARGIN, RollingContactConfig
from rolling_env.errors import EnvConfigurationError

MIN_USABLE_SHARE = 0.5
"""Smallest share of the start region (by the sampler's measure: u_g uniform, v_g uniform)
where ``1 + R_s k >= SINGULARITY_MARGIN``: at least half the region must be usable."""

MAX_STEP_SHARE = 0.75
"""Largest share of the start region's length along the skeleton one full-speed step may
roll the sphere's surface."""

GRID = 64
"""Grid points per axis on which the start region's margin is evaluated."""


def _curvature_slopes(config: RollingContactConfig) -> np.ndarray:
    """``k`` on a GRID x GRID grid of the start region: the margin is ``1 + R_s k``."""
    from rolling_env.envs.sampling import curvature_margin

    v_min, v_max = config.v_range
    margin = config.v_margin * (v_max - v_min)
    u = np.linspace(-math.pi, math.pi, GRID, endpoint=False)
    v = np.linspace(v_min + margin, v_max - margin, GRID)
    grid_u, grid_v = np.meshgrid(u, v)
    rs = float(config.sphere_radius)
    slopes: np.ndarray = (curvature_margin(config, grid_u, grid_v).ravel() - 1.0) / rs
    return slopes


def margin_limit(config: RollingContactConfig) -> float:
    """Largest ``R_s`` with at least :data:`MIN_USABLE_SHARE` of the start region usable
    (inf if the object is convex enough that every radius is), metres."""
    k = _curvature_slopes(config)
    n = k.size
    always = int(np.count_nonzero(k >= 0.0))  # convex there: usable at any radius
    needed = math.ceil(MIN_USABLE_SHARE * n) - always
    if needed <= 0:
        return math.inf
    concave = k[k < 0.0]  # NaN (a degenerate section) is never usable
    limits = np.sort((1.0 - SINGULARITY_MARGIN) / -concave)[::-1]  # usable while R_s <= these
    return float(limits[needed - 1]) if needed <= limits.size else 0.0


def start_length(config: RollingContactConfig) -> float:
    """Length of the start region along the skeleton (metres): the v-range less the
    sampler's margins at both ends."""
    v_min, v_max = config.v_range
    return float(config.surface.alpha) * (v_max - v_min) * (1.0 - 2.0 * config.v_margin)


def step_limit(config: RollingContactConfig) -> float:
    """Largest ``R_s`` whose full-speed step rolls at most :data:`MAX_STEP_SHARE` of the
    start region's length along the skeleton (metres)."""
    length = start_length(config)
    per_radius = float(config.max_angular_speed) * float(config.control_dt)  # m per m of R_s
    return MAX_STEP_SHARE * length / per_radius


def largest_sphere_radius(config: RollingContactConfig) -> float:
    """The largest sphere radius that can work on ``config``'s object (metres), with its
    model, speed and step settings (see the module docstring)."""
    return min(margin_limit(config), step_limit(config))


def check_sphere_fits(config: RollingContactConfig) -> None:
    """Refuse a sphere radius that cannot work on the object (see the module docstring).

    :raises EnvConfigurationError: naming the radius, the reason and the largest radius
        that works for the object.
    """
    rs = float(config.sphere_radius)
    by_step, by_margin = step_limit(config), margin_limit(config)
    largest = min(by_step, by_margin)
    if rs <= largest:
        return
    if rs > by_margin:
        reason = (
            f"less than {MIN_USABLE_SHARE:.0%} of the start region is away from the "
            f"singularity (1 + R_s k >= {SINGULARITY_MARGIN} with the {config.model!r} model): "
            "the sphere does not fit the object's concave parts"
        )
    else:
        length = start_length(config)
        step = rs * float(config.max_angular_speed) * float(config.control_dt)
        reason = (
            f"one full-speed step rolls the sphere {step:.3g} m (sphere_radius x "
            f"max_angular_speed x control_dt), more than {MAX_STEP_SHARE:.0%} of the start "
            f"region's {length:.3g} m along the object: from any start, a step or two at full "
            "speed leave it"
        )
    raise EnvConfigurationError(
        f"sphere_radius={plain(config.sphere_radius)} m cannot work on "
        f"{config.object_name!r}: {reason}; the largest sphere_radius that works for this "
        f"object is {largest:.3g} m (with max_angular_speed="
        f"{plain(config.max_angular_speed)}, control_dt={plain(config.control_dt)})"
    )
