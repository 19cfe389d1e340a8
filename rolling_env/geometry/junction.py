"""Junction charts: where the branches of a branched fit meet (issue 24).

The per-branch tubes (:mod:`.branch_fit`) stop short of each junction: near it no
cross-section of one tube is a star-shaped curve about its axis. The surface *is*
star-shaped from the junction's node: each procedural limb is a convex round cone
containing the node on its axis, and a union of sets star-shaped from a point is
star-shaped from it (the blend's 1 mm fillet changes that only in the crease, where the
rays meet it head-on). A Y, T or side-branch junction is therefore a radial function
``X(d) = J + r(d) d`` over the directions ``d`` from the node ``J``. Why not a graph over
the local tangent plane (the design note's suggestion): the gap between the tubes is a
band *around* the node (a T's bar is trimmed on every side of it, top as well as crease),
so its normals span more than a hemisphere and no single plane sees all of it as a graph;
from the node every part of it is seen head-on.

The chart is built as the compact bodies' (:mod:`.compact`): six
:class:`~rolling_env.atlas.radial.RadialChart` faces of a cube-sphere centred at ``J``
that all evaluate one radius function of the direction, so transitions between them are
exact. That radius blends, as the blended caps do (:mod:`.blended_cap`), the junction's own
fit into every branch tube:

    r(d) = W_i(d) S(d) + (1 - W_i(d)) T_i(d)   near branch i (the cones are disjoint),

- ``S``: the face splines (:class:`.compact.BlendedRadius`) fitted to the cloud points of
  the junction (those of its branches within reach and the points left for it) and, with
  weight :data:`TUBE_WEIGHT`, to samples of each tube over its blend band;
- ``T_i(d)``: the distance from ``J`` along ``d`` to branch ``i``'s tube, the ray solve of
  :class:`.blended_cap.BlendedRadius` (exact derivatives by the implicit function theorem,
  :func:`~.blended_cap.ray_jet`), evaluated in each face's own coordinates;
- ``W_i``: the C^2 quintic step (:func:`~.blended_cap.step_jet`) in ``cos theta_i`` (the
  angle from the branch's axis ``d_i``): 0 (the tube exactly) for ``theta_i <=
  theta_bot``, 1 (the spline) for ``theta_i >= theta_top``.

Angles per branch end (:func:`plan_junction`), seen from ``J`` along ``d_i``:
``theta_top`` = the tube's end section's smallest angle less :data:`BLEND_START_DEG` (rays
below it meet the fitted tube); ``theta_bot = theta_top - blend``; (blend and band shrink
together, to at most half of ``theta_top``, and so that the band's rays meet the tube
within :data:`RAY_REACH` of its length: a short tube); the tube is trusted up
to the first section all of whose points are seen below ``theta_bot -``
:data:`TUBE_END_DEG`; the junction is trusted for ``theta_i >= theta_min = theta_bot -
band`` (its margin there is the arc along the tube's axis lines, :meth:`JunctionChart.margin`).
Between the tube's trusted end and ``theta_min`` both charts are trusted and identical
(the overlap band), so every switch happens where the charts agree to the ray solve's
rounding, as on the blended caps.

Singular regions: the saddle of a junction is concave across its crease; a sphere of
radius ``R_s`` rolls there only where ``1 + R_s k > 0`` for the most concave principal
curvature ``k``. :func:`junction_curvature` finds the most concave ``k`` over the junction
chart's trusted region and reports where it is and the largest admissible ``R_s``.

Lengths in metres, angles in degrees where the name says ``_deg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.atlas.radial import RadialChart
from rolling_env.errors import AtlasError, GeometryError, SurfaceError
from rolling_env.geometry.blended_cap import (
    BlendedRadius as RaySolve,
)
from rolling_env.geometry.blended_cap import (
    Jet,
    blend_jets,
    radius_of_ray,
    ray_direction,
    ray_jet,
    step_jet,
)
from rolling_env.geometry.branching import lines_meet
from rolling_env.geometry.cap_spline import SplineRadius, fit_spline_radius
from rolling_env.geometry.compact import BlendedRadius, FaceRadius, face_bases, principal_curvatures
from rolling_env.geometry.fitted_surface import FittedSurface

FloatArray = NDArray[np.float64]

BLEND_START_DEG = 1.0
"""Degrees between the tube's end section (its smallest angle from ``J``) and the blend."""
TUBE_END_DEG = 1.0
"""Degrees between the blend's tube side and the tube's trusted end (its largest angle)."""
RAY_PAD_DEG = 3.0
"""Degrees below ``theta_min`` where the tube ray is still solved (the chart's domain)."""
RAY_REACH = 0.75
"""Fraction of a tube's length (from its junction end) the junction's rays may reach."""
MIN_BLEND_BAND_DEG = 4.0
"""Smallest blend plus overlap band (degrees) of a branch end; less refuses the junction."""
TUBE_WEIGHT = 20.0
"""Weight of a tube sample against a cloud point in the junction spline's fit."""
FACE_ANGLE_DEG = 63.0
"""Trusted cone of each cube-sphere face (the corners lie at 54.7 degrees from 3 axes)."""
FACE_REACH = 1.47
"""Gnomonic half-width of the points fitted per face (compact's ``blend_outer + fit_pad``)."""
BLEND_INNER, BLEND_OUTER = 1.0, 1.35
"""The face splines' partition of unity (gnomonic half-widths, as :mod:`.compact`)."""


def _unit(v: FloatArray) -> FloatArray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def axis_frame(axis: FloatArray) -> FloatArray:
    """Rows ``e1, e2, t`` of a right-handed orthonormal frame with ``t`` along ``axis``."""
    t = _unit(np.asarray(axis, dtype=float))
    ref = np.eye(3)[int(np.argmin(np.abs(t)))]
    e1 = _unit(ref - (ref @ t) * t)
    return np.stack([e1, np.cross(t, e1), t])


def cos_jet(frame: FloatArray, d: FloatArray, a: FloatArray, b: FloatArray) -> Jet:
    """``cos theta`` of the angle between ``w = t + a e1 + b e2`` and the unit ``d``, and
    its derivatives in ``(a, b)`` (``c = (w . d) g``, ``g = 1 / |w|``, as in
    :mod:`rolling_env.atlas.radial`)."""
    d1, d2, dt = (float(frame[k] @ d) for k in range(3))
    p = dt + a * d1 + b * d2
    g = 1.0 / np.sqrt(1.0 + a * a + b * b)
    g3, g5 = g**3, g**5
    g_a, g_b = -a * g3, -b * g3
    g_aa, g_ab, g_bb = 3.0 * a * a * g5 - g3, 3.0 * a * b * g5, 3.0 * b * b * g5 - g3
    return (
        p * g,
        d1 * g + p * g_a,
        d2 * g + p * g_b,
        2.0 * d1 * g_a + p * g_aa,
        d1 * g_b + d2 * g_a + p * g_ab,
        2.0 * d2 * g_b + p * g_bb,
    )


def weight_jet(c: Jet, cos_bot: float, cos_top: float) -> Jet:
    """``W = S(x)``, ``x = (cos_bot - c) / (cos_bot - cos_top)`` (0 at ``theta_bot``, 1 at
    ``theta_top``), from the jet of ``c = cos theta``."""
    width = cos_bot - cos_top
    s, s1, s2 = step_jet((cos_bot - c[0]) / width)
    xa, xb = -c[1] / width, -c[2] / width
    xaa, xab, xbb = -c[3] / width, -c[4] / width, -c[5] / width
    return (
        s,
        s1 * xa,
        s1 * xb,
        s2 * xa * xa + s1 * xaa,
        s2 * xa * xb + s1 * xab,
        s2 * xb * xb + s1 * xbb,
    )


@dataclass
class BranchEnd:
    """One branch tube at a junction, seen from the junction's node.

    :param branch: the branch's index; ``side`` 0 if the junction is at the tube's
        ``v_min``, 1 at its ``v_max``.
    :param tube: the branch's fitted tube.
    :param axis: (3,) unit direction from the node into the branch (the tube's tangent).
    :param ray: the ray solve onto the tube (a :class:`.blended_cap.BlendedRadius` over
        ``[theta_min - RAY_PAD_DEG, theta_top]``, used for :meth:`tube_ray` only).
    :param theta_min: the junction's trusted edge (radians); ``theta_bot``, ``theta_top``
        the blend (radians, increasing).
    :param tube_end: ``v`` of the tube's trusted end on this side (radians).
    :param overlap: the smallest arc (metres) across the band where both are trusted.
    """

    branch: int
    side: int
    tube: FittedSurface
    axis: FloatArray
    ray: RaySolve
    theta_min: float
    theta_bot: float
    theta_top: float
    tube_end: float
    overlap: float

    def tube_jet(self, frame: FloatArray, a: FloatArray, b: FloatArray) -> Jet:
        """The jet of ``T(d)`` (the tube's distance along the rays of ``(a, b)`` in the
        face ``frame``), NaN where the ray is outside the solve's domain or misses."""
        w = ray_direction(frame, a, b)
        rf = self.ray.frame
        along = w @ rf[2]
        safe = np.where(along > 0.0, along, 1.0)
        ab, bb = (w @ rf[0]) / safe, (w @ rf[1]) / safe
        ab, bb = np.where(along > 0.0, ab, np.inf), np.where(along > 0.0, bb, np.inf)
        u, v, s_branch = self.ray.tube_ray(ab, bb)
        s = s_branch / safe  # X = J + s_b w_b = J + (s_b / (w . t_b)) w
        jet = self.tube.embedding_derivatives(np.nan_to_num(u), np.nan_to_num(v))
        return radius_of_ray(a, b, ray_jet(jet, s, w, frame)[2])


class JunctionRadius:
    """The junction's radius in one face's coordinates (a
    :class:`~rolling_env.atlas.radial.RadialFunction`; module docstring).

    :param spline: the face splines' :class:`.compact.BlendedRadius` (all faces').
    :param ends: the :class:`BranchEnd` of every branch at the junction.
    """

    def __init__(self, spline: BlendedRadius, ends: list[BranchEnd]) -> None:
        self.spline, self.ends = spline, ends
        self._face = FaceRadius(spline)
        self.frame: FloatArray | None = None

    def bind(self, frame: FloatArray) -> None:
        """Use the face frame ``frame`` (3, 3), rows ``e1, e2, t``."""
        self.frame = np.asarray(frame, dtype=float)
        self._face.bind(self.frame)

    def jet(self, a: FloatArray, b: FloatArray) -> Jet:
        """``r, r_a, r_b, r_aa, r_ab, r_bb`` (metres) at broadcast ``a``, ``b``; NaN below a
        branch's ``theta_min - RAY_PAD_DEG``."""
        if self.frame is None:
            raise GeometryError("JunctionRadius.jet before bind(frame)")
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        shape = a.shape
        a, b = a.ravel(), b.ravel()
        out = [np.array(x, dtype=float) for x in self._face.jet(a, b)]
        for end in self.ends:
            c = cos_jet(self.frame, end.axis, a, b)
            near = c[0] > math.cos(end.theta_top)
            if not near.any():
                continue
            sub = tuple(x[near] for x in c)
            tube = end.tube_jet(self.frame, a[near], b[near])
            weight = weight_jet(sub, math.cos(end.theta_bot), math.cos(end.theta_top))  # type: ignore[arg-type]
            spline = tuple(x[near] for x in out)
            blended = blend_jets(weight, spline, tube)  # type: ignore[arg-type]
            for k in range(6):
                out[k][near] = blended[k]
        return tuple(x.reshape(shape) for x in out)  # type: ignore[return-value]


class JunctionChart(RadialChart):
    """A cube-sphere face of a junction: a :class:`RadialChart` over a
    :class:`JunctionRadius` whose trusted region also stops ``theta_min`` from every
    branch's axis (:meth:`margin`)."""

    radius: JunctionRadius

    def margin(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """The smaller of the face cone's margin (:meth:`RadialChart.margin`) and, per
        branch, ``r sin(theta - theta_min) / sin(theta_min)``: the arc along the branch's
        axis lines to the section seen at ``theta_min`` (exact on a cylinder about the
        axis through ``J``); ``-inf`` where the radius is undefined."""
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        finite = np.isfinite(a) & np.isfinite(b)
        sa, sb = np.where(finite, a, 0.0), np.where(finite, b, 0.0)
        r = self.radius.jet(sa, sb)[0]
        rho = np.hypot(sa, sb)
        margin = r * (self.max_angle - np.arctan(rho))
        w = _unit(ray_direction(self.frame, sa, sb))
        for end in self.radius.ends:
            theta = np.arccos(np.clip(w @ end.axis, -1.0, 1.0))
            gap = np.minimum(theta - end.theta_min, 0.5 * math.pi)
            margin = np.minimum(margin, r * np.sin(gap) / math.sin(end.theta_min))
        ok = finite & np.isfinite(r)
        return np.where(ok, np.nan_to_num(margin, nan=-np.inf), -np.inf)


AXIS_REACH = 0.4
"""The fraction of a tube's length over which its axis direction at a junction is taken."""


def branch_axis(tube: FittedSurface, side: int) -> tuple[FloatArray, FloatArray]:
    """The tube's axis point at its junction end (``side`` 0: ``v_min``) and the unit
    direction into the tube: the chord of its axis over :data:`AXIS_REACH` of its length
    (the skeleton curve bends towards the other branches in its last slices, its end
    tangent is off by up to 10 degrees on the T)."""
    v0, v1 = tube.v_range
    v_end, v_in = (
        (v0, v0 + AXIS_REACH * (v1 - v0)) if side == 0 else (v1, v1 - AXIS_REACH * (v1 - v0))
    )
    anchor, inner = tube.axis_point(np.array([v_end, v_in]))
    return anchor, _unit(inner - anchor)


def section_angles(tube: FittedSurface, centre: FloatArray, axis: FloatArray, v: FloatArray,
                   n_u: int = 96) -> FloatArray:  # fmt: skip
    """Angles (radians, (K, n_u)) from ``axis`` of the tube's sections at ``v`` (K,) seen
    from ``centre``."""
    u = np.linspace(-math.pi, math.pi, n_u, endpoint=False)
    x = tube.embedding_derivatives(u[None, :], v[:, None]).x - centre
    return np.arccos(np.clip((x @ axis) / np.linalg.norm(x, axis=-1), -1.0, 1.0))


def plan_end(
    branch: int, side: int, tube: FittedSurface, centre: FloatArray, blend_deg: float,
    band_deg: float,
) -> BranchEnd:  # fmt: skip
    """The angles, ray solve and tube trusted end of one branch at a junction (module
    docstring).

    :raises AtlasError: the tube is too short or too near the node for the blend.
    """
    v0, v1 = tube.v_range
    v_end = v0 if side == 0 else v1
    axis = branch_axis(tube, side)[1]
    v_far = v_end + RAY_REACH * ((v1 if side == 0 else v0) - v_end)
    ends = section_angles(tube, centre, axis, np.array([v_end, v_far]))
    theta_end = float(ends[0].min())
    theta_top = theta_end - math.radians(BLEND_START_DEG)
    # the rays of the band must meet the tube within RAY_REACH of its length from this end
    # (that section's largest angle): a short tube narrows the blend and band alike
    floor = float(ends[1].max()) + math.radians(RAY_PAD_DEG + 1.0)
    blend, band = math.radians(blend_deg), math.radians(band_deg)
    scale = min(1.0, 0.5 * theta_top / (blend + band), (theta_top - floor) / (blend + band))
    where = f"branch {branch} at its {'start' if side == 0 else 'end'}"
    if scale * (blend + band) < math.radians(MIN_BLEND_BAND_DEG):
        raise AtlasError(
            f"{where}: the tube's end section is seen at {math.degrees(theta_end):.1f} "
            f"degrees from the junction's node and at {RAY_REACH:.0%} of its length at "
            f"{math.degrees(floor):.1f} "
            f"(with {RAY_PAD_DEG + 1.0:g} degrees to spare): no room for a blend and an "
            f"overlap of {MIN_BLEND_BAND_DEG:g} degrees (the tube is too short or too near "
            "its axis)"
        )
    theta_bot = theta_top - scale * blend
    theta_min = theta_bot - scale * band
    low = theta_min - math.radians(RAY_PAD_DEG)
    v = np.linspace(v_end, v1 if side == 0 else v0, 1501)
    angles = section_angles(tube, centre, axis, v)
    beyond = np.flatnonzero(angles.max(axis=1) <= theta_bot - math.radians(TUBE_END_DEG))
    if beyond.size == 0:
        raise AtlasError(f"{where}: the tube is too short for the junction's blend")
    i_end = int(beyond[0])
    u = np.linspace(-math.pi, math.pi, 96, endpoint=False)
    x = tube.embedding_derivatives(u[None, :], v[:, None]).x
    arc = np.cumsum(np.vstack([np.zeros((1, u.size)), np.linalg.norm(np.diff(x, axis=0), axis=-1)]),
                    axis=0)  # fmt: skip
    past = angles < theta_min
    if not past.any(axis=0).all():
        raise AtlasError(f"{where}: the tube ends before the junction's trusted edge")
    first = np.argmax(past, axis=0)
    overlap = float(np.min(arc[first, np.arange(u.size)] - arc[i_end]))
    if overlap <= 0.0:
        raise AtlasError(f"{where}: no overlap between the tube and the junction chart")
    frame = axis_frame(axis)
    try:
        ray = RaySolve(
            _NoSpline(), tube, centre, frame, low, theta_bot, theta_top + math.radians(0.5),
            tube.v_range, grid=(40, 120),
        )  # fmt: skip
    except SurfaceError as error:
        raise AtlasError(f"{where}: {error}") from error
    return BranchEnd(
        branch, side, tube, axis, ray, theta_min, theta_bot, theta_top, float(v[i_end]), overlap
    )


class _NoSpline:
    """A placeholder inner radius: the ray solve's :meth:`tube_ray` never calls it."""

    def jet(self, a: FloatArray, b: FloatArray) -> Jet:
        raise GeometryError("the junction's ray solve has no inner spline")


def _fit_face_splines(
    frames: FloatArray, offsets: FloatArray, weights: FloatArray, n_cloud: int, seed: int
) -> tuple[SplineRadius, ...]:
    """One spline per face through the data ``offsets`` (N, 3) from the node (the first
    ``n_cloud`` are cloud points; the rest tube samples) within :data:`FACE_REACH`."""
    r = np.linalg.norm(offsets, axis=1)
    half_width = math.atan(FACE_REACH) * 1.02
    splines = []
    for k, frame in enumerate(frames):
        local = offsets @ frame.T
        z = local[:, 2]
        safe = np.where(z > 0, z, 1.0)
        a, b = local[:, 0] / safe, local[:, 1] / safe
        mask = (z > 0) & (np.abs(a) <= FACE_REACH) & (np.abs(b) <= FACE_REACH)
        n_points = int(np.count_nonzero(mask[:n_cloud]))
        bases = int(np.clip(face_bases(max(n_points, 1)), 24, 60))
        if np.count_nonzero(mask) < 64:  # a face inside the branches' cones: never used
            value = float(np.median(r))
            splines.append(SplineRadius(half_width, np.full((bases, bases), value)))
            continue
        spline, _ = fit_spline_radius(
            a[mask], b[mask], r[mask], half_width, bases, weights[mask], seed=seed + k
        )
        splines.append(spline)
    return tuple(splines)


FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass
class JunctionPlan:
    """The junction chart of one junction.

    :param index: the junction's index in the decomposition.
    :param centre: (3,) the node ``J`` (metres): where the branch axes meet.
    :param ends: the :class:`BranchEnd` of each branch there.
    :param charts: the six :class:`JunctionChart` faces.
    :param n_points: cloud points fitted; ``face_overlap`` the smallest arc (metres) by
        which a face's cone reaches past the cube-sphere's corners.
    :param moved: distance (metres) from the decomposition's junction estimate to ``J``.
    """

    index: int
    centre: FloatArray
    ends: list[BranchEnd]
    charts: list[JunctionChart]
    n_points: int
    face_overlap: float
    moved: float


def junction_frame(axes: FloatArray) -> FloatArray:
    """Rows: the cube-sphere's frame: ``e1`` along the first branch, ``e3`` normal to the
    branches' best plane (right-handed)."""
    normal = np.linalg.svd(axes)[2][-1]
    e1 = _unit(axes[0] - (axes[0] @ normal) * normal)
    return np.stack([e1, np.cross(normal, e1), normal])


def plan_junction(
    index: int,
    ends_in: list[tuple[int, int, FittedSurface]],
    points: FloatArray,
    estimate: FloatArray,
    blend_deg: float = 8.0,
    band_deg: float = 6.0,
    name: str = "junction",
    seed: int = 0,
) -> JunctionPlan:
    """The junction chart where the tubes ``ends_in`` (``(branch, side, tube)``) meet.

    :param points: the cloud points near the junction (its branches' within reach and
        those left for it), (N, 3) metres.
    :param estimate: (3,) the decomposition's junction position (reported against ``J``).
    :param blend_deg: the blend's width ``theta_top - theta_bot`` (degrees, at most 0.3 of
        ``theta_top``); ``band_deg`` the overlap band ``theta_bot - theta_min`` (at most
        0.2 of ``theta_top``).
    :raises AtlasError: fewer than two tubes, or a tube that cannot blend.
    """
    if len(ends_in) < 2:
        raise AtlasError(f"junction {index} has {len(ends_in)} fitted tube(s); needs 2 or more")
    anchors, axes = [], []
    for _, side, tube in ends_in:
        anchor, axis = branch_axis(tube, side)
        anchors.append(anchor)
        axes.append(axis)
    centre = lines_meet(np.array(anchors), np.array(axes))
    ends = [plan_end(b, s, tube, centre, blend_deg, band_deg) for b, s, tube in ends_in]
    # the junction's points: outside every branch's tube zone and within reach of J (the
    # farthest point of a tube's end section, half as far again)
    reach = 0.0
    for end in ends:
        x = end.tube.embedding_derivatives(
            np.linspace(-math.pi, math.pi, 96, endpoint=False), end.tube.v_range[end.side]
        ).x
        reach = max(reach, 1.5 * float(np.linalg.norm(x - centre, axis=1).max()))
    offsets = points - centre
    unit = _unit(offsets)
    outside = np.linalg.norm(offsets, axis=1) < reach
    for end in ends:
        outside &= unit @ end.axis < math.cos(end.theta_bot)
    samples, sample_w = [], []
    for end in ends:
        v0, v1 = end.tube.v_range
        v = np.linspace(v0, v1, 801)
        u = np.linspace(-math.pi, math.pi, 120, endpoint=False)
        x = end.tube.embedding_derivatives(u[None, :], v[:, None]).x.reshape(-1, 3)
        theta = np.arccos(np.clip(_unit(x - centre) @ end.axis, -1.0, 1.0))
        band = (theta > end.theta_bot - math.radians(2.0)) & (theta <= end.theta_top + 0.02)
        samples.append(x[band] - centre)
        sample_w.append(np.full(int(band.sum()), TUBE_WEIGHT))
    cloud = offsets[outside]
    data = np.concatenate([cloud, *samples])
    weights = np.concatenate([np.ones(len(cloud)), *sample_w])
    frame = junction_frame(np.array([e.axis for e in ends]))
    face_frames, charts = [], []
    max_angle = math.radians(FACE_ANGLE_DEG)
    for k, face in enumerate(FACE_NAMES):
        axis = (1.0 if k % 2 == 0 else -1.0) * frame[k // 2]
        reference = frame[(k // 2 + 1) % 3]
        charts.append(JunctionChart(centre, axis, _NoSpline(), max_angle, reference,
                                    f"{name}{face}"))  # fmt: skip
        face_frames.append(charts[-1].frame)
    frames = np.stack(face_frames)
    splines = _fit_face_splines(frames, data, weights, len(cloud), seed)
    blended = BlendedRadius(frames, splines, BLEND_INNER, BLEND_OUTER)
    for chart in charts:
        chart.radius = JunctionRadius(blended, ends)
        chart.radius.bind(chart.frame)
    r_min = float(np.percentile(np.linalg.norm(cloud, axis=1), 5)) if len(cloud) else 0.0
    face_overlap = r_min * (max_angle - math.atan(math.sqrt(2.0)))
    moved = float(np.linalg.norm(centre - np.asarray(estimate, dtype=float)))
    return JunctionPlan(index, centre, ends, charts, len(cloud), face_overlap, moved)


def face_grid(chart: JunctionChart, n: int = 48) -> tuple[FloatArray, FloatArray]:
    """``(a, b)`` of an ``(n+1) x (n+1)`` grid over the face's own square ``|a|, |b| <= 1``."""
    s = np.linspace(-1.0, 1.0, n + 1)
    a, b = np.meshgrid(s, s, indexing="ij")
    return a, b


def junction_mesh(plan: JunctionPlan, n: int = 48) -> tuple[FloatArray, NDArray[np.int64]]:
    """Triangles of the junction's trusted region: each face's own square on an ``n`` x
    ``n`` grid, the triangles whose three vertices have a positive margin."""
    vertices, faces = [], []
    offset = 0
    for chart in plan.charts:
        a, b = face_grid(chart, n)
        x = chart.embedding_derivatives(a.ravel(), b.ravel()).x
        good = (chart.margin(a.ravel(), b.ravel()) > 0.0) & np.all(np.isfinite(x), axis=1)
        index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
        p, q, r, u = index[:-1, :-1], index[1:, :-1], index[:-1, 1:], index[1:, 1:]
        tri = np.concatenate([np.stack([p, q, u], -1), np.stack([p, u, r], -1)]).reshape(-1, 3)
        tri = tri[np.all(good[tri], axis=1)]
        vertices.append(np.where(np.isfinite(x), x, 0.0))
        faces.append(tri + offset)
        offset += len(x)
    return np.concatenate(vertices), np.concatenate(faces).astype(np.int64)


@dataclass
class JunctionCurvature:
    """The most concave place of a junction chart (a singular region for large spheres).

    :param min_curvature: the most concave principal curvature (1/m, negative if concave).
    :param where: (3,) its position (metres).
    :param max_sphere_radius: the largest ``R_s`` with ``1 + R_s k > 0`` over the trusted
        region (metres; ``inf`` if convex).
    :param concave_area: area (m^2) of the trusted region with ``k < 0``.
    """

    min_curvature: float
    where: FloatArray
    max_sphere_radius: float
    concave_area: float

    def singular_area(self, plan: JunctionPlan, sphere_radius: float, n: int = 48) -> float:
        """Area (m^2) of the trusted region where ``1 + R_s k <= 0`` for ``sphere_radius``."""
        return _curvature_grid(plan, n, sphere_radius)[3]


def _curvature_grid(
    plan: JunctionPlan, n: int, sphere_radius: float
) -> tuple[float, FloatArray, float, float]:
    worst, where, concave, singular = math.inf, np.zeros(3), 0.0, 0.0
    for chart in plan.charts:
        a, b = face_grid(chart, n)
        a, b = a.ravel(), b.ravel()
        keep = chart.margin(a, b) > 0.0
        if not keep.any():
            continue
        jet = chart.embedding_derivatives(a[keep], b[keep])
        k = principal_curvatures(jet)[:, 0]
        cell = np.linalg.norm(np.cross(jet.x_u, jet.x_v), axis=-1) * (2.0 / n) ** 2
        i = int(np.argmin(k))
        if k[i] < worst:
            worst, where = float(k[i]), jet.x[i]
        concave += float(np.sum(cell[k < 0.0]))
        singular += float(np.sum(cell[1.0 + sphere_radius * k <= 0.0]))
    return worst, where, concave, singular


def junction_curvature(plan: JunctionPlan, n: int = 48) -> JunctionCurvature:
    """The junction's most concave principal curvature over its trusted region (on each
    face's own square, ``n`` x ``n`` grid) and the largest sphere it admits."""
    worst, where, concave, _ = _curvature_grid(plan, n, 0.0)
    radius = -1.0 / worst if worst < 0.0 else math.inf
    return JunctionCurvature(worst, where, radius, concave)
