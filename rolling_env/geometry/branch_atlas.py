"""A branched fit as one :class:`~rolling_env.atlas.Atlas`: tubes, leaf caps, junctions.

:func:`atlas_from_branches` closes a :class:`~.branch_fit.BranchedFit` (issue 24):

- every fitted branch tube is a :class:`~rolling_env.atlas.TubeChart` (``tube-<i>``) over
  the whole fitted tube, trusted between its leaf cap's blend and its junction's;
- every leaf end gets the blended cap of the single-tube objects: the cap fit and gate of
  :func:`~.caps.fit_end_caps` on the branch's own points (the points whose chain is that
  branch's), then :func:`~.fitted_atlas.plan_cap` (``cap-<i>-start`` / ``cap-<i>-end``);
- every junction gets the six faces of :func:`~.junction.plan_junction` (``junction-<j>+x``
  ...), blended into each of its tubes.

Every switch happens in an overlap band where the two charts are the same surface (a
blended cap or a junction face equals its tube there), so the atlas is one C^2 surface.
The hysteresis margins are fractions of the narrowest band (as
:func:`~.fitted_atlas.atlas_from_fit`). A piece that cannot be charted (a refused cap, a
junction whose tube is too short for its blend) is left out and named in
:attr:`BranchedAtlas.refused`; its area is then uncovered.

:meth:`BranchedAtlas.meshes` triangulates every chart's trusted region for
:func:`~.cap_quality.atlas_accuracy` (the accuracy and coverage against ground truth).
Lengths in metres.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.atlas import Atlas, Chart, TubeChart
from rolling_env.errors import AtlasError, FitQualityWarning, GeometryError
from rolling_env.geometry.blended_cap import BlendedCapChart
from rolling_env.geometry.branch_fit import BranchedFit
from rolling_env.geometry.cap_quality import cap_mesh, tube_mesh
from rolling_env.geometry.caps import AtlasFit, CapFit, cap_options, fit_end_caps, trimmed_tube
from rolling_env.geometry.fitted_atlas import plan_cap
from rolling_env.geometry.junction import (
    JunctionCurvature,
    JunctionPlan,
    junction_curvature,
    junction_mesh,
    plan_junction,
)

FloatArray = NDArray[np.float64]
Mesh = tuple[str, FloatArray, NDArray[np.int64]]


@dataclass
class BranchedAtlas:
    """The atlas of a branched fit and what went into it.

    :param atlas: the :class:`~rolling_env.atlas.Atlas`.
    :param fit: the :class:`~.branch_fit.BranchedFit`.
    :param tubes: branch index -> its :class:`~rolling_env.atlas.TubeChart`.
    :param leaf_caps: ``(branch, CapFit, BlendedCapChart)`` of every leaf cap.
    :param junctions: the :class:`~.junction.JunctionPlan` of every charted junction.
    :param curvature: per junction plan, its :class:`~.junction.JunctionCurvature`.
    :param overlaps: the width (metres) of every overlap band (the margins' scale).
    :param refused: piece -> why it has no chart.
    :param timings: seconds per stage.
    """

    atlas: Atlas
    fit: BranchedFit
    tubes: dict[int, TubeChart]
    leaf_caps: list[tuple[int, CapFit, BlendedCapChart]]
    junctions: list[JunctionPlan]
    curvature: list[JunctionCurvature]
    overlaps: dict[str, float]
    refused: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def max_sphere_radius(self) -> float:
        """The largest sphere radius (metres) every junction admits (``1 + R_s k > 0``)."""
        return min((c.max_sphere_radius for c in self.curvature), default=math.inf)

    def meshes(self) -> list[Mesh]:
        """``(name, vertices, faces)`` of every chart's trusted region."""
        out: list[Mesh] = []
        for i, chart in self.tubes.items():
            surface = self.fit.tubes[i].surface
            assert surface is not None
            lo, hi = (v * surface.alpha for v in chart.trusted)
            out.append((chart.name, *tube_mesh(trimmed_tube(surface, (lo, hi)))))
        for _, _, cap in self.leaf_caps:
            out.append((cap.name, *cap_mesh(cap)))
        for plan in self.junctions:
            out.append((f"junction-{plan.index}", *junction_mesh(plan)))
        return out


def _tube_sides(fit: BranchedFit, i: int) -> list[int]:
    """Per end of branch ``i``'s chain (its ``junctions`` order), the tube's side there (0
    at ``v_min``, 1 at ``v_max``): a junction end is the tube side whose axis end is nearer
    that junction; a leaf end is the other side (by the chain's order if both are leaves)."""
    tube = fit.tubes[i]
    assert tube.surface is not None
    ends = tube.surface.axis_point(np.array(tube.surface.v_range))
    junctions = tube.branch.junctions
    sides = [-1, -1]
    for k, j in enumerate(junctions):
        if j >= 0:
            at = fit.decomposition.junctions[j].position
            sides[k] = int(np.linalg.norm(ends[1] - at) < np.linalg.norm(ends[0] - at))
    if sides[0] < 0 and sides[1] < 0:
        path = tube.branch.path
        flipped = np.linalg.norm(ends[0] - path[-1]) < np.linalg.norm(ends[0] - path[0])
        return [int(flipped), int(not flipped)]
    if sides[0] == sides[1]:  # a loop branch onto one junction: by the chain's order
        return [0, 1]
    return [1 - sides[1] if sides[0] < 0 else sides[0], 1 - sides[0] if sides[1] < 0 else sides[1]]


def _leaf_ends(fit: BranchedFit, i: int) -> tuple[str, ...]:
    """The tube ends (``"start"`` at ``v_min``, ``"end"`` at ``v_max``) of branch ``i``
    that are leaves."""
    sides = _tube_sides(fit, i)
    junctions = fit.tubes[i].branch.junctions
    return tuple(("start", "end")[sides[k]] for k in range(2) if junctions[k] < 0)


def _junction_ends(fit: BranchedFit, j: int) -> list[tuple[int, int, Any]]:
    """``(branch, tube side, tube)`` of every fitted tube meeting junction ``j``."""
    out = []
    for tube in fit.tubes:
        if tube.surface is None:
            continue
        sides = _tube_sides(fit, tube.index)
        for k, jj in enumerate(tube.branch.junctions):
            if jj == j:
                out.append((tube.index, sides[k], tube.surface))
    return out


def atlas_from_branches(
    fit: BranchedFit,
    enter_fraction: float = 0.5,
    leave_fraction: float = 0.2,
    blend_deg: float = 12.0,
    cap_max_deg: float = 80.0,
    junction_blend_deg: float = 8.0,
    junction_band_deg: float = 6.0,
    cap: dict[str, Any] | None = None,
) -> BranchedAtlas:
    """The :class:`BranchedAtlas` of a branched fit (module docstring).

    :param fit: a :func:`~.branch_fit.fit_branches` result.
    :param enter_fraction: the enter margin as a fraction of the narrowest overlap band;
        ``leave_fraction`` the leave margin (``0 <= leave < enter``, ``enter + leave < 1``).
    :param blend_deg: the leaf caps' blend (:func:`~.fitted_atlas.plan_cap`; half of it is
        tried where the full blend leaves no overlap); ``cap_max_deg`` their trusted cone.
    :param junction_blend_deg: the junctions' blend; ``junction_band_deg`` their overlap
        band (:func:`~.junction.plan_junction`).
    :param cap: cap fit options (:data:`~.caps.CAP_OPTIONS`).
    :raises AtlasError: bad fractions, or nothing could be charted.
    """
    if not (0.0 <= leave_fraction < enter_fraction and enter_fraction + leave_fraction < 1.0):
        raise AtlasError(
            "the margins need 0 <= leave_fraction < enter_fraction and enter + leave < 1, "
            f"got enter_fraction={enter_fraction!r}, leave_fraction={leave_fraction!r}"
        )
    start = time.perf_counter()
    cap_opts = cap_options(**(cap or {}))
    refused: dict[str, str] = {}
    trusted: dict[int, list[float]] = {}
    leaf_caps: list[tuple[int, CapFit, BlendedCapChart]] = []
    widths: dict[str, float] = {}
    for tube in fit.tubes:
        if tube.surface is None:
            refused[f"tube-{tube.index}"] = tube.problem
            continue
        i, surface = tube.index, tube.surface
        trusted[i] = list(surface.v_range)
        ends = _leaf_ends(fit, i)
        if not ends:
            continue
        own = fit.cloud[fit.owner == i]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FitQualityWarning)
            caps, why, trimmed = fit_end_caps(surface, own, ends, cap_opts, False, f"branch {i}")
        for end, message in why.items():
            refused[f"cap-{i}-{end}"] = message
        atlas_fit = AtlasFit(trimmed, surface, caps, own, float(surface.report.noise))
        for fitted in caps:
            plan = None
            for blend in (blend_deg, 0.5 * blend_deg):  # a narrower blend leaves more overlap
                try:
                    plan = plan_cap(atlas_fit, fitted, blend, cap_max_deg)
                    break
                except (AtlasError, GeometryError) as error:
                    refused[f"cap-{i}-{fitted.end}"] = str(error)
            if plan is None:
                continue
            refused.pop(f"cap-{i}-{fitted.end}", None)
            chart = BlendedCapChart(
                plan.chart.centre, plan.chart.frame[2], plan.chart.radius,
                plan.chart.max_angle, plan.chart.frame[0], f"cap-{i}-{fitted.end}",
            )  # fmt: skip
            leaf_caps.append((i, fitted, chart))
            trusted[i][0 if fitted.end == "start" else 1] = plan.tube_end
            widths[f"cap-{i}-{fitted.end}"] = plan.overlap
    timings = {"caps": time.perf_counter() - start}
    stage = time.perf_counter()
    plans: list[JunctionPlan] = []
    for j, junction in enumerate(fit.decomposition.junctions):
        ends_in = _junction_ends(fit, j)
        incident = [b for b, _, _ in ends_in]
        mask = np.isin(fit.owner, incident) | fit.junction_points
        try:
            jplan = plan_junction(
                j, ends_in, fit.cloud[mask], junction.position, junction_blend_deg,
                junction_band_deg, name=f"junction-{j}",
            )  # fmt: skip
        except (AtlasError, GeometryError) as error:
            refused[f"junction-{j}"] = str(error)
            continue
        plans.append(jplan)
        for branch_end in jplan.ends:
            trusted[branch_end.branch][branch_end.side] = branch_end.tube_end
            widths[f"junction-{j}/tube-{branch_end.branch}"] = branch_end.overlap
        widths[f"junction-{j} faces"] = jplan.face_overlap
    timings["junctions"] = time.perf_counter() - stage
    stage = time.perf_counter()
    tubes: dict[int, TubeChart] = {}
    for tube in fit.tubes:
        if tube.surface is None:
            continue
        lo, hi = trusted[tube.index]
        if not lo < hi:
            refused[f"tube-{tube.index}"] = "its caps' and junctions' blends leave no trusted range"
            continue
        tubes[tube.index] = TubeChart(tube.surface, trusted=(lo, hi), name=f"tube-{tube.index}")
    charts: list[Chart] = [*tubes.values(), *(c for _, _, c in leaf_caps)]
    for jplan in plans:
        charts.extend(jplan.charts)
    if not tubes:
        raise AtlasError(f"no branch of the fit could be charted: {refused}")
    width = min(widths.values()) if widths else 1e-3
    atlas = Atlas(charts, enter_fraction * width, leave_fraction * width)
    curvature = [junction_curvature(jplan) for jplan in plans]
    timings["curvature"] = time.perf_counter() - stage
    timings["total"] = time.perf_counter() - start
    return BranchedAtlas(atlas, fit, tubes, leaf_caps, plans, curvature, widths, refused, timings)
