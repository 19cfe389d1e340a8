"""Sphere radii that cannot work are refused, naming the largest that works (issue 25)."""

from __future__ import annotations

import dataclasses
import math
import re

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs.config import SINGULARITY_MARGIN, make_config
from rolling_env.envs.sampling import curvature_margin
from rolling_env.envs.sphere_fit import (
    GRID,
    MAX_STEP_SHARE,
    MIN_USABLE_SHARE,
    largest_sphere_radius,
    margin_limit,
    step_limit,
)
from rolling_env.errors import EnvConfigurationError

from .conftest import peanut_prism


@pytest.mark.parametrize(
    ("env_id", "radius"),
    [
        ("RollingContact-Egg-v0", 0.2),
        ("RollingContact-Egg-v1", 0.5),
        ("RollingContact-Carrot-v0", 0.5),
        ("RollingContact-Carrot-v1", 5.0),
        ("RollingContactGoal-Banana-v1", 5.0),
    ],
)
def test_impossible_spheres_on_the_builtins_are_refused(env_id: str, radius: float) -> None:
    name = env_id.split("-")[1].lower()
    with pytest.raises(EnvConfigurationError) as info:
        gym.make(env_id, sphere_radius=radius)
    message = str(info.value)
    assert f"sphere_radius={radius} m cannot work on '{name}'" in message
    largest = float(re.search(r"largest sphere_radius that works .* is ([0-9.e-]+) m", message)[1])
    gym.make(env_id, sphere_radius=0.99 * largest).close()  # the named radius does work
    with pytest.raises(EnvConfigurationError, match="cannot work"):
        gym.make(env_id, sphere_radius=1.02 * largest)
    gym.make(env_id).close()  # the registered default is far below


def _share(config, radius: float) -> float:
    """Usable share of the start region, evaluated with the sphere itself (no use of the
    margin's linearity in R_s, on which margin_limit relies)."""
    arguments = dataclasses.replace(config.arguments, sphere_radius=radius)
    resized = dataclasses.replace(config, arguments=arguments)
    v_min, v_max = config.v_range
    pad = config.v_margin * (v_max - v_min)
    u = np.linspace(-math.pi, math.pi, GRID, endpoint=False)
    v = np.linspace(v_min + pad, v_max - pad, GRID)
    grid_u, grid_v = np.meshgrid(u, v)
    return float(np.mean(curvature_margin(resized, grid_u, grid_v) >= SINGULARITY_MARGIN))


@pytest.mark.parametrize(
    "make",
    [
        lambda: make_config(object=peanut_prism(), model="paper", sphere_radius=0.005),
        lambda: make_config(object=peanut_prism(), model="exact", sphere_radius=0.005),
        lambda: gym.make("RollingContact-Carrot-v1").unwrapped.engine.config,
    ],
    ids=["peanut-paper", "peanut-exact", "carrot-v1"],
)
def test_the_margin_limit_is_where_half_the_start_region_turns_singular(make) -> None:
    config = make()
    limit = margin_limit(config)
    if math.isinf(limit):  # convex on at least half the region: any sphere fits there
        assert _share(config, 100.0) >= MIN_USABLE_SHARE
        return
    # 1e-6 relative: the limit is one grid point's own threshold, met up to rounding
    assert _share(config, limit * (1 - 1e-6)) >= MIN_USABLE_SHARE
    assert _share(config, limit * (1 + 1e-3)) < MIN_USABLE_SHARE


def test_the_step_limit_is_three_quarters_of_the_start_region_per_step() -> None:
    surface = peanut_prism()  # an extrusion 0.12 m long over v in (0.1, 3.0)
    config = make_config(object=surface, max_angular_speed=2.0, control_dt=0.1, v_margin=0.2)
    start_length = 0.12 / math.pi * (3.0 - 0.1) * (1 - 2 * 0.2)  # alpha = length / pi
    assert step_limit(config) == pytest.approx(MAX_STEP_SHARE * start_length / (2.0 * 0.1))
    assert largest_sphere_radius(config) == min(step_limit(config), margin_limit(config))
    fast = dict(object=surface, max_angular_speed=40.0, control_dt=0.1, sphere_radius=0.02)
    with pytest.raises(
        EnvConfigurationError, match=r"one full-speed step rolls the sphere 0.08 m.*largest"
    ):
        make_config(**fast)
