"""Choosing how to represent an object's surface: tube, tube + caps, loop, branched, compact.

:func:`choose_representation` looks at the curve skeleton (:mod:`.skeleton`) and its branch
decomposition (:mod:`.branching`) and names the representation with the reason, in this
order (each later test misreads the earlier cases):

1. ``compact``: the object is not elongated, by either of two measures:

   - its skeleton's longest route over the branches (plus the local radius at both ends,
     the part the contraction leaves out) is shorter than :data:`COMPACT_ASPECT` times the
     object's width across it (twice the 90th percentile of the branch radii), as the
     fit's own refusal (:class:`~rolling_env.errors.CompactObjectError`) judges; or
   - the body is convex (at least :data:`CONVEX_FRACTION` of the points lie within 5 % of
     its second principal extent of the convex hull's boundary) and its largest principal
     extent is less than :data:`COMPACT_EXTENT_RATIO` times the second. A box contracts to
     a medial surface whose spurs to the corners can pass for branches; convexity tells
     it from a Y or a T (72-77 % of their points on the hull). Measured: box 1.13, YCB
     gelatin box 1.21 (compact); the built-in egg 1.30, a 144 x 108 mm can 1.34 and the
     YCB master chef can 1.37 (tubes with caps);
2. ``loop``: the skeleton graph closes a cycle longer than the fit's loop limit (the larger
   of ``max_loop_fraction`` of the path and ``4 pi`` times the median radius, as
   :func:`~.fit.fit_surface` uses): a ring, a handle;
3. ``branched``: the decomposition keeps a junction (a real side branch, by the pruning
   rule of :mod:`.branching`): one tube per branch (:mod:`.branch_fit`);
4. ``tube + caps``: a single tube with at least one closed end (at least
   :data:`CLOSED_END_POINTS` points lie on the end beyond the skeleton's end, within 40
   degrees of its axis as seen from the end vertex): the tube and cap charts of
   :func:`~.caps.fit_atlas_charts`;
5. ``tube``: a single tube open at both ends (the paper's chart alone).

A cone is a single tube (its apex is a leaf, not a junction). The choice can be overridden
(``kind=``); the automatic choice and its reason are kept in the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull

from rolling_env.errors import GeometryError
from rolling_env.geometry.branching import Decomposition, decompose
from rolling_env.geometry.fit import clean_cloud, fit_options
from rolling_env.geometry.skeleton import extract_skeleton

FloatArray = NDArray[np.float64]

KINDS = ("tube", "tube+caps", "loop", "branched", "compact")
"""The representation kinds."""

COMPACT_ASPECT = 1.5
"""An object whose skeleton (ends included) is shorter than this many widths is compact
(1.3 times the fit's ``min_aspect_ratio`` of 1.15, its limit for a branched skeleton)."""

CLOSED_END_POINTS = 40
"""Points on an end (beyond the skeleton, near its axis) that make it a closed end (the
caps' ``min_cap_points``)."""

END_CONE_DEG = 40.0

CONVEX_FRACTION = 0.95
"""Fraction of the points near the convex hull's boundary that makes a body convex."""

COMPACT_EXTENT_RATIO = 1.25
"""A convex body whose largest principal extent is below this many second extents is
compact."""


def convexity(cloud: FloatArray) -> tuple[float, float]:
    """Fraction of points near the convex hull's boundary, and the ratio of the two largest
    principal extents (module docstring, rule 1); on at most 5000 evenly strided points."""
    sub = cloud[:: max(1, len(cloud) // 5000)]
    centred = sub - sub.mean(axis=0)
    axes = np.linalg.svd(centred, full_matrices=False)[2]
    extent = np.ptp(centred @ axes.T, axis=0)
    equations = ConvexHull(sub).equations
    depth = np.min(-(sub @ equations[:, :3].T + equations[:, 3]), axis=1)
    near = float(np.mean(depth < 0.05 * extent[1]))
    return near, float(extent[0] / max(extent[1], 1e-300))


@dataclass
class Representation:
    """The chosen representation of an object.

    :param kind: one of :data:`KINDS`.
    :param reason: why (measured values included).
    :param automatic: the kind the rules chose (equal to ``kind`` unless overridden);
        ``automatic_reason`` their reason.
    :param decomposition: the skeleton's branches and junctions.
    :param aspect: the elongation measured in rule 1.
    """

    kind: str
    reason: str
    automatic: str
    automatic_reason: str
    decomposition: Decomposition
    aspect: float

    @property
    def overridden(self) -> bool:
        """The caller chose the kind."""
        return self.kind != self.automatic or self.reason != self.automatic_reason


def _closed_ends(decomposition: Decomposition, cloud: FloatArray) -> list[bool]:
    """For the single branch's two ends: is the end closed (module docstring, rule 4)?"""
    path = decomposition.branches[0].path
    out = []
    cone = math.cos(math.radians(END_CONE_DEG))
    for end, inner in (
        (path[0], path[min(2, len(path) - 1)]),
        (path[-1], path[max(-3, -len(path))]),
    ):
        outward = end - inner
        outward /= max(float(np.linalg.norm(outward)), 1e-300)
        offset = cloud - end
        along = offset @ outward
        distance = np.linalg.norm(offset, axis=1)
        out.append(
            int(np.count_nonzero((along > 0) & (along > cone * distance))) >= CLOSED_END_POINTS
        )
    return out


def choose_representation(
    points: ArrayLike, kind: str | None = None, **options: Any
) -> Representation:
    """The representation of an object's surface (module docstring).

    :param points: (N, 3) metres.
    :param kind: force this kind (one of :data:`KINDS`); None: the automatic choice.
    :param options: :func:`~.fit.fit_surface` options (cleaning, ``skeleton_samples``,
        ``max_loop_fraction``).
    :raises GeometryError: an unknown ``kind``, or (subclasses) unusable points.
    """
    if kind is not None and kind not in KINDS:
        raise GeometryError(f"unknown representation kind {kind!r}; choose one of {KINDS}")
    options = {k: v for k, v in options.items() if k not in ("source", "progress")}
    opts = fit_options(**options)
    cloud, _ = clean_cloud(points, opts)
    skeleton = extract_skeleton(cloud, n_samples=opts["skeleton_samples"], raise_branching=False)
    decomposition = decompose(skeleton, cloud)
    automatic, reason, aspect = _rules(decomposition, cloud, opts)
    if kind is None:
        return Representation(automatic, reason, automatic, reason, decomposition, aspect)
    forced = f"{kind}: chosen by the caller (the automatic choice is {automatic}: {reason})"
    return Representation(kind, forced, automatic, reason, decomposition, aspect)


def _longest_path(decomposition: Decomposition) -> float:
    """Length of the longest leaf-to-leaf route over the branches (metres)."""
    branches = decomposition.branches
    n_j = len(decomposition.junctions)
    # Nodes: junctions 0..n_j-1, then one node per leaf end.
    edges: list[tuple[int, int, float]] = []
    node = n_j
    for b in branches:
        ends = []
        for j in b.junctions:
            if j >= 0:
                ends.append(j)
            else:
                ends.append(node)
                node += 1
        edges.append((ends[0], ends[1], b.length))
    distance = np.full((node, node), np.inf)
    np.fill_diagonal(distance, 0.0)
    for a, c, w in edges:
        distance[a, c] = distance[c, a] = min(distance[a, c], w)
    for k in range(node):
        distance = np.minimum(distance, distance[:, k : k + 1] + distance[k : k + 1, :])
    finite = distance[np.isfinite(distance)]
    return float(finite.max()) if finite.size else 0.0


def _rules(
    decomposition: Decomposition, cloud: FloatArray, opts: dict[str, Any]
) -> tuple[str, str, float]:
    """The automatic kind, its reason and the measured aspect."""
    skeleton = decomposition.skeleton
    radii = np.array([b.radius for b in decomposition.branches])
    ends = np.array([b.radius for b in decomposition.branches if "leaf" in b.ends] or radii)
    length = _longest_path(decomposition) + 2.0 * float(np.median(ends))
    width = 2.0 * float(np.percentile(radii, 90))
    aspect = length / max(width, 1e-300)
    mm = 1e3
    if aspect < COMPACT_ASPECT:
        return (
            "compact",
            f"not elongated: the skeleton with its ends is {length * mm:.1f} mm long and the "
            f"object {width * mm:.1f} mm across it (aspect {aspect:.2f} < {COMPACT_ASPECT})",
            aspect,
        )
    near_hull, ratio = convexity(cloud)
    if near_hull >= CONVEX_FRACTION and ratio < COMPACT_EXTENT_RATIO:
        return (
            "compact",
            f"a convex body ({near_hull:.0%} of the points on its convex hull) not elongated: "
            f"its largest extent is {ratio:.2f} times the second (< {COMPACT_EXTENT_RATIO})",
            aspect,
        )
    hole = max(
        opts["max_loop_fraction"] * skeleton.path_length, 4.0 * math.pi * float(np.median(radii))
    )
    if skeleton.loop_length > hole:
        return (
            "loop",
            f"the skeleton closes a loop of {skeleton.loop_length * mm:.1f} mm (limit "
            f"{hole * mm:.1f} mm): a ring or a handle",
            aspect,
        )
    if decomposition.junctions:
        return (
            "branched",
            f"{decomposition.summary()}; every kept side branch stands out of its parent "
            f"by {min((s.ratio for s in decomposition.spurs if s.kept), default=0.0):.1f} or "
            "more of its radii",
            aspect,
        )
    closed = _closed_ends(decomposition, cloud)
    if any(closed):
        which = " and ".join(n for n, c in zip(("start", "end"), closed, strict=True) if c)
        return (
            "tube+caps",
            f"a single tube (aspect {aspect:.2f}) closed at its {which}: caps close it",
            aspect,
        )
    return "tube", f"a single tube (aspect {aspect:.2f}) open at both ends", aspect
