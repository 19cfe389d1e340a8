"""One tube per branch of a branched object, trimmed short of its junctions (issue 24).

:func:`fit_branches` cleans the cloud, extracts the skeleton (:mod:`.skeleton`), splits it
into branches (:func:`~.branching.decompose`) and fits each branch with the paper's tube
pipeline (:func:`~.fit.fit_branch_tube`: curve, slices, Fourier spline), on its own points:

- every cloud point belongs to the branch whose chain is nearest;
- near a junction the branches' surfaces blend into one another and no cross-section of
  one tube is a closed star-shaped curve, so each branch stops at :func:`junction_stop`
  from the junction: where its cross-section disc no longer meets the tube of any other
  branch there, plus :data:`JUNCTION_MARGIN` of its radius for the blend's fillet. The
  points nearer the junction than that are **left for the junction chart**
  (:mod:`.junction`).

For two branches leaving the junction in directions ``d_i``, ``d_k`` at angle ``theta``
with radii ``r_i``, ``r_k``: the plane of branch ``i``'s cross-section at distance ``s``
cuts branch ``k``'s tube (taken as the half-infinite tube from the junction) in an
ellipse at ``s tan(theta)`` from ``i``'s axis with half-width ``r_k / cos(theta)`` along
that direction, so the two are disjoint for ``s > (r_i cos(theta) + r_k) / sin(theta)``
(``theta < 90`` degrees); beyond 90 degrees ``k``'s tube reaches only ``r_k sin(theta)``
along ``d_i``.

:func:`branch_accuracy` measures the tubes alone against ground truth
(:func:`~.cap_quality.atlas_accuracy`: per tube the mean and p95 distance to the true
surface and its area, and the fraction of the true surface within 1 mm of some tube; the
rest is the junction gaps and the ends). :mod:`.branch_atlas` adds the leaf caps and the
junction charts (:mod:`.junction`) and closes them. Lengths in metres.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import FitQualityWarning, GeometryError
from rolling_env.geometry.branching import Branch, Decomposition, decompose
from rolling_env.geometry.cap_quality import COVERAGE_TOLERANCE, atlas_accuracy, tube_mesh
from rolling_env.geometry.cleaning import CleaningStats
from rolling_env.geometry.fit import clean_cloud, fit_branch_tube, fit_options
from rolling_env.geometry.fitted_surface import FittedSurface
from rolling_env.geometry.report import AtlasReport
from rolling_env.geometry.skeleton import extract_skeleton

FloatArray = NDArray[np.float64]

JUNCTION_MARGIN = 0.5
"""Extra trim beyond the geometric stop, in radii of the thinner of the two branches (the
blend's fillet)."""

CHAIN_STEP = 1e-3
"""Branch chains are resampled this finely (metres) before trimming."""

MIN_BRANCH_POINTS = 200
"""A trimmed branch with fewer points than this is not fitted (reported)."""


@dataclass
class BranchTube:
    """The tube of one branch.

    :param branch: the :class:`~.branching.Branch`; ``index`` its index.
    :param surface: the fitted tube (None if the branch could not be fitted).
    :param stops: arc length (metres) trimmed at each end of the chain (0 at a leaf).
    :param n_points: points the tube was fitted to.
    :param problem: why the tube is missing or below the fit's own quality gate ("" if none).
    """

    index: int
    branch: Branch
    surface: FittedSurface | None
    stops: tuple[float, float]
    n_points: int
    problem: str = ""


@dataclass
class BranchedFit:
    """The per-branch tubes of a branched object.

    :param decomposition: the skeleton's branches and junctions.
    :param tubes: one :class:`BranchTube` per branch.
    :param cloud: the cleaned cloud (N, 3).
    :param junction_points: mask (N,) of the points left for the junction charts.
    :param owner: (N,) index of the branch whose chain is nearest each point.
    :param timings: seconds per stage (``clean``, ``skeleton``, ``decompose``, ``tubes``,
        ``total``).
    """

    decomposition: Decomposition
    tubes: list[BranchTube]
    cloud: FloatArray
    junction_points: NDArray[np.bool_]
    owner: NDArray[np.intp]
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def surfaces(self) -> list[FittedSurface]:
        """The fitted tubes (branches that could not be fitted left out)."""
        return [t.surface for t in self.tubes if t.surface is not None]


def _direction(path: FloatArray, at_start: bool, reach: float) -> FloatArray:
    """Unit direction of the chain leaving its start (or end) over ``reach`` metres."""
    chain = path if at_start else path[::-1]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1))])
    k = min(int(np.searchsorted(arc, reach)), len(chain) - 1)
    d = chain[max(k, 1)] - chain[0]
    return d / max(float(np.linalg.norm(d)), 1e-300)


def junction_stop(r_i: float, r_k: float, cos_theta: float) -> float:
    """Distance (metres) from a junction beyond which branch ``i``'s cross-sections miss
    branch ``k``'s tube (module docstring), without the fillet margin.

    :param r_i: radius of branch i; ``r_k`` of branch k (metres).
    :param cos_theta: cosine of the angle between their directions leaving the junction.
    """
    c = float(np.clip(cos_theta, -1.0, 1.0))
    s = math.sqrt(max(1.0 - c * c, 1e-12))
    if c > 0.0:
        return (r_i * c + r_k) / s
    return r_k * s


def _stops(decomposition: Decomposition) -> list[tuple[float, float]]:
    """Arc length trimmed at each end of every branch (0 at a leaf)."""
    branches = decomposition.branches
    leaving: dict[tuple[int, int], FloatArray] = {}
    for i, b in enumerate(branches):
        for side, j in enumerate(b.junctions):
            if j >= 0:
                reach = 2.0 * decomposition.junctions[j].radius
                leaving[(i, side)] = _direction(b.path, side == 0, reach)
    out = []
    for i, b in enumerate(branches):
        stop = [0.0, 0.0]
        for side, j in enumerate(b.junctions):
            if j < 0:
                continue
            d_i = leaving[(i, side)]
            s = 0.0
            for (k, side_k), d_k in leaving.items():
                if branches[k].junctions[side_k] != j or (k, side_k) == (i, side):
                    continue
                r_k = branches[k].radius
                margin = JUNCTION_MARGIN * min(b.radius, r_k)
                s = max(s, junction_stop(b.radius, r_k, float(d_i @ d_k)) + margin)
            stop[side] = s
        out.append((stop[0], stop[1]))
    return out


def _resample(path: FloatArray, step: float) -> tuple[FloatArray, FloatArray]:
    """The chain at about ``step`` spacing, and the arc length of each node."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    s = np.linspace(0.0, arc[-1], max(2, int(np.ceil(arc[-1] / step)) + 1))
    return np.stack([np.interp(s, arc, path[:, k]) for k in range(3)], axis=1), s


def _foot(points: FloatArray, chain: FloatArray, arc: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Distance (N,) of ``points`` to the polyline ``chain`` and the arc length of the foot."""
    best = np.full(len(points), np.inf)
    foot = np.zeros(len(points))
    for lo in range(len(chain) - 1):
        a, b = chain[lo], chain[lo + 1]
        edge = b - a
        w = np.clip((points - a) @ edge / max(float(edge @ edge), 1e-30), 0.0, 1.0)
        d = np.linalg.norm(points - a - w[:, None] * edge, axis=1)
        better = d < best
        best[better] = d[better]
        foot[better] = arc[lo] + w[better] * (arc[lo + 1] - arc[lo])
    return best, foot


def fit_branches(points: ArrayLike, **options: Any) -> BranchedFit:
    """Decompose the skeleton and fit one tube per branch (see the module docstring).

    :param points: (N, 3) metres.
    :param options: :func:`~.fit.fit_surface` options (passed to every branch's tube fit;
        the fit's quality gate warns instead of raising, and its verdict is kept in
        :attr:`BranchTube.problem`).
    :raises GeometryError: (subclasses) for unusable input.
    """
    start = time.perf_counter()
    options = dict(options)
    source = str(options.pop("source", "array"))
    options.pop("progress", None)
    opts = fit_options(**options)
    timings: dict[str, float] = {}
    cloud, stats = clean_cloud(points, opts)
    timings["clean"] = time.perf_counter() - start
    stage = time.perf_counter()
    skeleton = extract_skeleton(cloud, n_samples=opts["skeleton_samples"], raise_branching=False)
    timings["skeleton"] = time.perf_counter() - stage
    stage = time.perf_counter()
    decomposition = decompose(skeleton, cloud)
    timings["decompose"] = time.perf_counter() - stage
    stage = time.perf_counter()
    tubes, junction_points, owner = _fit_tubes(decomposition, cloud, stats, source, options)
    timings["tubes"] = time.perf_counter() - stage
    timings["total"] = time.perf_counter() - start
    return BranchedFit(decomposition, tubes, cloud, junction_points, owner, timings)


def _fit_tubes(
    decomposition: Decomposition,
    cloud: FloatArray,
    stats: CleaningStats,
    source: str,
    options: dict[str, Any],
) -> tuple[list[BranchTube], NDArray[np.bool_], NDArray[np.intp]]:
    """The tube of every branch, the mask of the points left for the junctions and the
    branch owning each point."""
    branches = decomposition.branches
    chains = [_resample(b.path, CHAIN_STEP) for b in branches]
    feet = [_foot(cloud, chain, arc) for chain, arc in chains]
    distance = np.stack([f[0] for f in feet])
    owner = np.argmin(distance, axis=0)
    junction = np.zeros(len(cloud), dtype=bool)
    tubes = []
    for i, (branch, stop) in enumerate(zip(branches, _stops(decomposition), strict=True)):
        chain, arc = chains[i]
        length = float(arc[-1])
        foot = feet[i][1]
        mine = owner == i
        near_junction = mine & ((foot < stop[0]) | (foot > length - stop[1]))
        junction |= near_junction
        own = mine & ~near_junction
        kept = (arc >= stop[0]) & (arc <= length - stop[1])
        n = int(np.count_nonzero(own))
        if np.count_nonzero(kept) < 2 or n < MIN_BRANCH_POINTS:
            problem = (
                f"branch {i} ({branch.length * 1e3:.0f} mm) is shorter than its junction "
                f"trims ({stop[0] * 1e3:.0f} + {stop[1] * 1e3:.0f} mm) or has only {n} points"
            )
            tubes.append(BranchTube(i, branch, None, stop, n, problem))
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", FitQualityWarning)
            try:
                surface: FittedSurface | None = fit_branch_tube(
                    cloud[own],
                    chain[kept],
                    stats,
                    **{**options, "strict": False, "source": f"{source} branch {i}"},
                )
                problem = "; ".join(str(w.message) for w in caught)
            except GeometryError as error:
                surface, problem = None, f"{type(error).__name__}: {error}"
        tubes.append(BranchTube(i, branch, surface, stop, n, problem))
    return tubes, junction, owner


@dataclass
class TubeMeshes:
    """The fitted tubes of a branched fit as meshes (``meshes()``, for
    :func:`~.cap_quality.atlas_accuracy`): ``tube-<i>`` over each tube's ``v_range``."""

    fit: BranchedFit

    def meshes(self) -> list[tuple[str, FloatArray, NDArray[np.int64]]]:
        """``(name, vertices, faces)`` of every fitted tube."""
        return [
            (f"tube-{t.index}", *tube_mesh(t.surface))
            for t in self.fit.tubes
            if t.surface is not None
        ]


def branch_accuracy(
    fit: BranchedFit,
    truth: Any,
    tolerance: float = COVERAGE_TOLERANCE,
    n_samples: int = 20_000,
    seed: int = 0,
) -> AtlasReport:
    """Accuracy of every tube and the coverage of the true surface by the tubes alone:
    :func:`~.cap_quality.atlas_accuracy` of :class:`TubeMeshes` (the junction gaps and
    the ends count as uncovered; :func:`~.branch_atlas.atlas_from_branches` closes them).

    :param truth: as :func:`~.cap_quality.atlas_accuracy` (a
        :class:`~.branch_shapes.BranchTruth`, or a :class:`~.cap_quality.MeshTruth`).
    """
    return atlas_accuracy(TubeMeshes(fit), truth, tolerance, n_samples, seed)
