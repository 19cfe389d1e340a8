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
- **the usable part falls apart**: concave parts too sharp for the sphere can cut the
  usable part into separate pieces (a big sphere on a slightly wavy carrot), and a contact
  never crosses from one piece to another (the episode ends where ``1 + R_s k`` falls below
  ``SINGULARITY_STOP``). When a start and a goal drawn from the start region lie in one
  piece with a probability below :data:`MIN_CONNECTED_SHARE`, most tasks cannot be done
  (measured on RollingContact-Carrot-v1 at ``R_s`` = 0.2 m: 14 pieces, 9 % of pairs
  connected; random actions at a tenth of full speed end singular after a median 8 steps).

:func:`largest_sphere_radius` is the largest radius that passes all three; the envs refuse a
larger one (:func:`check_sphere_fits`) with an error that names it. Only configurations
that cannot work are refused: every accepted one behaves exactly as before.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from rolling_env.checks import plain
from rolling_env.envs.config import SINGULARITY_MARGIN, SINGULARITY_STOP, RollingContactConfig
from rolling_env.errors import EnvConfigurationError

MIN_USABLE_SHARE = 0.5
"""Smallest share of the start region (by the sampler's measure: u_g uniform, v_g uniform)
where ``1 + R_s k >= SINGULARITY_MARGIN``: at least half the region must be usable."""

MAX_STEP_SHARE = 0.75
"""Largest share of the start region's length along the skeleton one full-speed step may
roll the sphere's surface."""

MIN_CONNECTED_SHARE = 0.5
"""Smallest probability that a start and a goal, drawn from the usable start region, lie in
one connected piece of the region the contact can travel (``1 + R_s k > SINGULARITY_STOP``)."""

GRID = 64
"""Grid points per axis on which the start region's margin is evaluated."""


class _Grid:
    """The model's margin over the whole v-range on a grid of the start region's spacing.

    Rows are v (the start region's GRID rows plus as many beyond it, up to the v-range ends,
    at the same spacing), columns u (periodic); ``slopes`` is ``k`` with the margin
    ``1 + R_s k`` (linear in ``R_s``) and ``graph`` joins each cell to its 8 neighbours.
    """

    def __init__(self, config: RollingContactConfig) -> None:
        from rolling_env.envs.sampling import curvature_margin

        v_min, v_max = config.v_range
        pad = config.v_margin * (v_max - v_min)
        start = np.linspace(v_min + pad, v_max - pad, GRID)
        step = start[1] - start[0]
        extra = math.floor(pad / step + 1e-9)
        v = np.concatenate([start[0] - step * np.arange(extra, 0, -1), start,
                            start[-1] + step * np.arange(1, extra + 1)])  # fmt: skip
        u = np.linspace(-math.pi, math.pi, GRID, endpoint=False)
        self.in_start = np.zeros((v.size, GRID), dtype=bool)
        self.in_start[extra : extra + GRID] = True
        grid_u, grid_v = np.meshgrid(u, v)
        margin = curvature_margin(config, grid_u, grid_v)
        self.slopes = (margin - 1.0) / float(config.sphere_radius)
        index = np.arange(v.size * GRID).reshape(v.size, GRID)
        pairs = [
            (index[: v.size - di], np.roll(index, -dj, axis=1)[di:])
            for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1))
        ]
        self.edges = np.stack(
            [
                np.concatenate([a.ravel() for a, _ in pairs]),
                np.concatenate([b.ravel() for _, b in pairs]),
            ]
        )

    def _limits(self, margin: float) -> np.ndarray:
        """Per cell, the largest ``R_s`` with ``1 + R_s k >= margin`` (inf where convex,
        -inf where the section is degenerate)."""
        k = self.slopes.ravel()
        with np.errstate(divide="ignore", invalid="ignore"):
            limits = np.where(k >= 0.0, np.inf, (1.0 - margin) / -k)
        return np.where(np.isnan(k), -np.inf, limits)

    def connected_share(self, sphere_radius: float) -> float:
        """Probability that two cells drawn from the usable start region are connected
        through cells the contact can travel (1.0 if none is usable)."""
        travel = self._limits(SINGULARITY_STOP) >= sphere_radius
        starts = (self._limits(SINGULARITY_MARGIN) >= sphere_radius) & self.in_start.ravel()
        keep = travel[self.edges[0]] & travel[self.edges[1]]
        n = travel.size
        graph = coo_matrix(
            (np.ones(int(keep.sum())), (self.edges[0][keep], self.edges[1][keep])), shape=(n, n)
        )
        _, labels = connected_components(graph, directed=False)
        counts = np.bincount(labels[starts], minlength=n).astype(float)
        total = counts.sum()
        return float(np.sum(counts**2) / total**2) if total > 0 else 1.0

    def connected_limit(self) -> float:
        """The largest ``R_s`` whose :meth:`connected_share` is at least
        :data:`MIN_CONNECTED_SHARE`, exactly on the grid: cells join the travel region
        and the start region as ``R_s`` falls through their limits (union-find)."""
        travel, starts = self._limits(SINGULARITY_STOP), self._limits(SINGULARITY_MARGIN)
        starts = np.where(self.in_start.ravel(), starts, -np.inf)
        events = sorted(
            [(t, 0, i) for i, t in enumerate(travel) if t > -np.inf]
            + [(t, 1, i) for i, t in enumerate(starts) if t > -np.inf],
            key=lambda e: (-e[0], e[1]),
        )
        neighbours: list[list[int]] = [[] for _ in range(travel.size)]
        for a, b in self.edges.T:
            neighbours[a].append(int(b))
            neighbours[b].append(int(a))
        parent = list(range(travel.size))
        size = [0] * travel.size  # counted starts per root
        active = [False] * travel.size
        sum_sq = total = 0

        def root(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        k = 0
        while k < len(events):
            radius = events[k][0]
            while k < len(events) and events[k][0] == radius:  # every cell at this limit
                _, kind, i = events[k]
                k += 1
                if kind == 0:
                    active[i] = True
                    for j in neighbours[i]:
                        ri, rj = root(i), root(j)
                        if active[j] and ri != rj:
                            sum_sq += 2 * size[ri] * size[rj]
                            parent[rj] = ri
                            size[ri] += size[rj]
                elif active[i]:  # a start cell is a travel cell (STOP < MARGIN)
                    ri = root(i)
                    sum_sq += 2 * size[ri] + 1
                    size[ri] += 1
                    total += 1
            if total > 0 and sum_sq >= MIN_CONNECTED_SHARE * total * total:
                return float(radius)
        return 0.0


def margin_limit(config: RollingContactConfig, grid: _Grid | None = None) -> float:
    """Largest ``R_s`` with at least :data:`MIN_USABLE_SHARE` of the start region usable
    (inf if the object is convex enough that every radius is), metres.

    :param grid: ``config``'s :class:`_Grid`, if the caller has it.
    """
    grid = grid or _Grid(config)
    k = grid.slopes[grid.in_start]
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
    grid = _Grid(config)
    return min(margin_limit(config, grid), step_limit(config), grid.connected_limit())


def check_sphere_fits(config: RollingContactConfig) -> None:
    """Refuse a sphere radius that cannot work on the object (see the module docstring).

    :raises EnvConfigurationError: naming the radius, the reason and the largest radius
        that works for the object.
    """
    rs = float(config.sphere_radius)
    grid = _Grid(config)
    by_step, by_margin = step_limit(config), margin_limit(config, grid)
    connected = grid.connected_share(rs)
    if rs <= min(by_step, by_margin) and connected >= MIN_CONNECTED_SHARE:
        return
    largest = min(by_step, by_margin, grid.connected_limit())
    if rs > by_margin:
        reason = (
            f"less than {MIN_USABLE_SHARE:.0%} of the start region is away from the "
            f"singularity (1 + R_s k >= {SINGULARITY_MARGIN} with the {config.model!r} model): "
            "the sphere does not fit the object's concave parts"
        )
    elif rs > by_step:
        length = start_length(config)
        step = rs * float(config.max_angular_speed) * float(config.control_dt)
        reason = (
            f"one full-speed step rolls the sphere {step:.3g} m (sphere_radius x "
            f"max_angular_speed x control_dt), more than {MAX_STEP_SHARE:.0%} of the start "
            f"region's {length:.3g} m along the object: from any start, a step or two at full "
            "speed leave it"
        )
    else:
        reason = (
            f"concave parts too sharp for the sphere cut the object into pieces the contact "
            f"cannot cross: a start and a goal lie in one piece with probability "
            f"{connected:.2f} (at least {MIN_CONNECTED_SHARE} needed, with the "
            f"{config.model!r} model)"
        )
    raise EnvConfigurationError(
        f"sphere_radius={plain(config.sphere_radius)} m cannot work on "
        f"{config.object_name!r}: {reason}; the largest sphere_radius that works for this "
        f"object is {largest:.3g} m (with max_angular_speed="
        f"{plain(config.max_angular_speed)}, control_dt={plain(config.control_dt)})"
    )
