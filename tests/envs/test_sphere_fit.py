"""Sphere radii that cannot work are refused, naming the largest that works (issue 25)."""

from __future__ import annotations

import dataclasses
import math
import re

import gymnasium as gym
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.envs.config import SINGULARITY_MARGIN, SINGULARITY_STOP, make_config
from rolling_env.envs.sampling import curvature_margin
from rolling_env.envs.sphere_fit import (
    GRID,
    MAX_STEP_SHARE,
    MIN_CONNECTED_SHARE,
    MIN_USABLE_SHARE,
    _Grid,
    largest_sphere_radius,
    margin_limit,
    step_limit,
)
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface

from .conftest import peanut_prism

pytestmark = pytest.mark.fault  # the fault-run findings: `pytest -m fault`


@pytest.mark.parametrize(
    ("env_id", "radius"),
    [
        ("RollingContact-Egg-v0", 0.2),
        ("RollingContact-Egg-v1", 0.5),
        ("RollingContact-Carrot-v0", 0.5),
        ("RollingContact-Carrot-v1", 5.0),
        ("RollingContact-Carrot-v1", 0.2),  # usable in 14 pieces: 9 % of tasks possible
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
    assert largest_sphere_radius(config) == min(
        step_limit(config), margin_limit(config)
    )  # one piece
    fast = dict(object=surface, max_angular_speed=40.0, control_dt=0.1, sphere_radius=0.02)
    with pytest.raises(
        EnvConfigurationError, match=r"one full-speed step rolls the sphere 0.08 m.*largest"
    ):
        make_config(**fast)


def grooved_cylinder() -> FourierSurface:
    """A 20 mm cylinder with two 2 mm deep grooves (concave along v, curvature radius ~8
    mm at their bottoms) at a third and two thirds of its length: a sphere too large for
    the grooves sees three pieces of about equal size."""
    v = np.linspace(0.0, math.pi, 121)
    depth, width = 0.002, 0.15
    a_0 = 0.02 - depth * sum(np.exp(-(((v - c) / width) ** 2)) for c in (1.1, 2.05))
    spline = CubicSpline(v, a_0)
    coefficients = np.zeros((4, v.size - 1, 1))
    coefficients[:, :, 0] = spline.c
    return FourierSurface(v, coefficients, alpha=0.12 / math.pi, v_range=(0.05, math.pi - 0.05))


def _pieces_share(config, radius: float) -> float:
    """Probability that two usable start cells are connected, from scipy.ndimage.label on
    the margin of a resized config (independent of sphere_fit's graph and union-find)."""
    from scipy import ndimage

    grid = _Grid(config)
    arguments = dataclasses.replace(config.arguments, sphere_radius=radius)
    resized = dataclasses.replace(config, arguments=arguments)
    n_v = grid.in_start.shape[0]
    v_min, v_max = config.v_range
    pad = config.v_margin * (v_max - v_min)
    start = np.linspace(v_min + pad, v_max - pad, GRID)
    extra = (n_v - GRID) // 2
    v = start[0] + (start[1] - start[0]) * np.arange(-extra, GRID + extra)
    u = np.linspace(-math.pi, math.pi, GRID, endpoint=False)
    margin = curvature_margin(resized, *np.meshgrid(u, v))
    travel = margin >= SINGULARITY_STOP
    tiled = np.concatenate([travel, travel], axis=1)  # u is periodic: label two turns
    labels, _ = ndimage.label(tiled, structure=np.ones((3, 3)))
    parent: dict[int, int] = {}

    def root(i: int) -> int:
        while parent.get(i, i) != i:
            i = parent[i]
        return i

    for a, b in zip(labels[:, :GRID].ravel(), labels[:, GRID:].ravel(), strict=True):
        if a and b and root(a) != root(b):
            parent[root(b)] = root(a)  # the same cell one turn later
    starts = (margin >= SINGULARITY_MARGIN) & grid.in_start
    roots = np.array([root(int(i)) for i in labels[:, :GRID][starts]])
    counts = np.unique(roots, return_counts=True)[1].astype(float)
    return float(np.sum(counts**2) / counts.sum() ** 2)


def test_an_object_cut_into_pieces_is_refused_above_its_limit() -> None:
    config = make_config(object=grooved_cylinder(), model="exact", sphere_radius=0.002)
    grid = _Grid(config)
    limit = grid.connected_limit()
    # the grooves' bottoms have a concave curvature radius of about 8 mm
    assert 0.004 < limit < 0.012
    for radius in (0.5 * limit, 0.99 * limit, 1.01 * limit, 2.0 * limit):
        assert grid.connected_share(radius) == pytest.approx(_pieces_share(config, radius))
    assert grid.connected_share(0.99 * limit) >= MIN_CONNECTED_SHARE
    assert grid.connected_share(1.01 * limit) < MIN_CONNECTED_SHARE
    assert grid.connected_share(2.0 * limit) == pytest.approx(1 / 3, abs=0.05)  # 3 pieces
    assert largest_sphere_radius(config) == pytest.approx(limit)
    make_config(object=grooved_cylinder(), model="exact", sphere_radius=0.99 * limit)
    with pytest.raises(EnvConfigurationError, match=r"cut the object into pieces.*largest"):
        make_config(object=grooved_cylinder(), model="exact", sphere_radius=1.01 * limit)
