"""Measured quality of a fit: residuals, lateral-area coverage, end caps, and the gate.

Every fit measures how well the surface explains its own input, so that a wrong surface is
never returned silently (issue 12):

- the *residual* of each input point whose foot lies in ``v_range`` is its first-order
  distance to the fitted surface ``rho = R(u, t)`` in tube coordinates,
  ``(rho - R) / |grad(rho - R)|`` with ``|grad|^2 = 1 + (R_u / rho)^2 + (R_t / stretch)^2``
  (``stretch = 1 - rho k.e`` the metric factor of the bent skeleton); it is exact for a
  straight cylinder and accurate to second order in the slope elsewhere;
- the *lateral area* is the cloud without its cap points (surface normals within
  :data:`CAP_ANGLE_DEG` of the skeleton tangent: flat lids, the flat tips of blunt ends),
  measured by occupied voxels so that uneven scan density does not bias it; the *coverage*
  is the fraction of it that lies in ``v_range`` and is explained by the surface;
- :func:`check_quality` compares these with documented thresholds and raises
  :class:`~rolling_env.errors.FitQualityError` (or warns) naming the region and the likely
  cause.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from rolling_env.geometry.objects import GroundTruth, mesh_distance

FloatArray = NDArray[np.float64]

CAP_ANGLE_DEG = 25.0
"""A point is a cap point if its normal is within this angle of the skeleton tangent."""

NORMAL_NEIGHBOURS = 20


def point_normals(points: FloatArray, n_neighbours: int = NORMAL_NEIGHBOURS) -> FloatArray:
    """Unoriented unit normals (N, 3): smallest principal axis of each point's neighbours."""
    k = min(n_neighbours, points.shape[0])
    _, index = cKDTree(points).query(points, k=k, workers=-1)
    normals = np.empty_like(points)
    # Chunks keep the (chunk, k, 3) temporaries small for large clouds.
    for start in range(0, points.shape[0], 20_000):
        patch = points[index[start : start + 20_000]]
        centred = patch - patch.mean(axis=1, keepdims=True)
        covariance = np.einsum("nki,nkj->nij", centred, centred)
        normals[start : start + 20_000] = np.linalg.eigh(covariance)[1][:, :, 0]
    return normals


def cap_mask(normals: FloatArray, tangents: FloatArray) -> NDArray[np.bool_]:
    """True for points whose normal is within :data:`CAP_ANGLE_DEG` of the tangent (N,)."""
    return np.abs(np.sum(normals * tangents, axis=1)) > np.cos(np.radians(CAP_ANGLE_DEG))


def voxel_keys(points: FloatArray, voxel: float) -> NDArray[np.int64]:
    """One int64 key per cube of side ``voxel`` (metres) holding each point (N,)."""
    cells = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
    shape = cells.max(axis=0) + 1
    return (cells[:, 0] * shape[1] + cells[:, 1]) * shape[2] + cells[:, 2]


SMOOTHING_NEIGHBOURS = 32
"""Residuals are averaged over this many neighbours to estimate the surface's own error."""

MAX_QUALITY_POINTS = 30_000


@dataclass
class Quality:
    """Measured quality of a fit (lengths in metres).

    :param residual_mean: mean of the raw |residual| of the input points whose foot lies in
        ``v_range`` (sensor noise included); ``residual_p95`` and ``residual_max`` its 95th
        percentile and maximum.
    :param error_mean: mean of the residual averaged over :data:`SMOOTHING_NEIGHBOURS`
        neighbours: sensor noise averages out, an error of the surface wider than the
        neighbourhood (a few mm) does not; ``error_p95`` (what the gate tests) and
        ``error_max`` its 95th percentile and maximum.
    :param coverage: covered fraction of the lateral (side, non-cap) area, 0-1.
    :param lateral_outside: fraction of the lateral area beyond ``v_range`` at the start
        and at the end of the skeleton.
    :param cap_fraction: fraction of the object's area in caps (flat or blunt ends).
    :param slice_error_p95: per-slice p95 of the averaged residual (NaN: no points in range).
    :param slice_limit: the per-slice limit it is compared with.
    :param worst: up to three slice indices, worst first (by p95 over limit).
    :param surface_support: fraction of the fitted surface's area (over ``v_range``) with
        input points near it (within 3 point spacings): below 1 where the surface is
        extrapolated over holes of the scan; ``largest_gap`` the ``(u, v)`` of the
        unsupported grid cell farthest from any point.
    """

    residual_mean: float
    residual_p95: float
    residual_max: float
    error_mean: float
    error_p95: float
    error_max: float
    coverage: float
    lateral_outside: tuple[float, float]
    cap_fraction: float
    slice_error_p95: FloatArray
    slice_limit: FloatArray
    worst: list[int]
    surface_support: float = 1.0
    largest_gap: tuple[float, float] = (0.0, 0.0)


def residuals(surface, points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Foot parameter ``v`` (N,) and signed first-order distance (N,) (metres) of ``points``.

    :param surface: a :class:`~rolling_env.geometry.fitted_surface.FittedSurface`.
    :param points: (N, 3) metres.
    """
    curve = surface.curve
    t, u, rho = curve.project(points)
    v = t / surface.alpha
    vv = np.clip(v, *surface.v_range)
    r, r_u, _ = surface.radius_derivatives(u, vv)
    r_t = surface.radius(u, vv, dv=1) / surface.alpha
    _, normal, binormal = curve.frame(t)
    e = np.cos(u)[:, None] * normal + np.sin(u)[:, None] * binormal
    stretch = 1.0 - rho * np.sum(curve.curvature_vector(t) * e, axis=1)
    stretch = np.where(np.abs(stretch) > 0.1, stretch, 0.1)
    gradient = np.sqrt(1.0 + (r_u / np.maximum(rho, 1e-12)) ** 2 + (r_t / stretch) ** 2)
    return v, (rho - r) / gradient


SLICE_ERROR_FLOOR = 6e-4
"""Lowest per-slice error limit of :func:`measure` (metres): where 3 % of the local radius
is less (thin parts, near the ends), the limit is this."""


MIN_SLICE_SAMPLES = 10
"""Fewest samples for which a per-slice 95th percentile is reported (else NaN)."""


def nearest_slice(v: FloatArray, slice_v: FloatArray) -> NDArray[np.intp]:
    """Index (N,) of the slice position in ``slice_v`` (K,) nearest to each ``v`` (N,): the
    part of the surface each slice's figures describe."""
    return np.abs(np.asarray(v)[:, None] - np.asarray(slice_v)[None, :]).argmin(axis=1)


def local_limits(
    radius: FloatArray, relative_p95: float, max_p95: float, floor: float
) -> FloatArray:
    """Per-slice limit of the error p95: ``relative_p95`` of the local radius, clipped to
    ``[floor, max_p95]`` (metres)."""
    return np.clip(relative_p95 * np.nan_to_num(radius), floor, max_p95)


def measure(
    surface,
    cloud: FloatArray,
    caps: NDArray[np.bool_],
    noise: float,
    slice_v: FloatArray,
    slice_radius: FloatArray,
    relative_p95: float = 0.03,
    max_p95: float = 1e-3,
    floor_p95: float = SLICE_ERROR_FLOOR,
) -> Quality:
    """Residual and coverage statistics of ``surface`` against its cleaned ``cloud``.

    :param caps: cap points of the cloud (N,) (see :func:`cap_mask`).
    :param noise: estimated sensor-noise standard deviation (metres).
    :param slice_v: slice positions (K,); ``slice_radius`` their mean radius (K,), metres.
    :param relative_p95: per-slice limit relative to the slice radius; ``max_p95`` and
        ``floor_p95`` the largest and smallest limits in metres (see :func:`local_limits`).
    """
    stride = max(1, cloud.shape[0] // MAX_QUALITY_POINTS)
    cloud, caps = cloud[::stride], caps[::stride]
    v, distance = residuals(surface, cloud)
    v0, v1 = surface.v_range
    in_range = (v >= v0) & (v <= v1) & ~caps
    if np.count_nonzero(in_range) < SMOOTHING_NEIGHBOURS:
        raw = smooth = np.array([np.inf])
    else:
        raw = distance[in_range]
        index = cKDTree(cloud[in_range]).query(cloud[in_range], k=SMOOTHING_NEIGHBOURS)[1]
        smooth = raw[index].mean(axis=1)
    extent = float(np.max(np.ptp(cloud, axis=0)))
    keys = voxel_keys(cloud, extent / 150.0)
    lateral = ~caps
    explained = in_range.copy()
    explained[in_range] = np.abs(smooth) <= max(max_p95, 4.0 * noise)
    all_cells = np.unique(keys[lateral]).size
    covered = np.unique(keys[explained]).size / max(all_cells, 1)
    before = np.unique(keys[lateral & (v < v0)]).size / max(all_cells, 1)
    after = np.unique(keys[lateral & (v > v1)]).size / max(all_cells, 1)
    cap_fraction = 1.0 - all_cells / max(np.unique(keys).size, 1)
    # Per slice: the in-range points nearest to each slice position.
    k = slice_v.size
    slice_p95 = np.full(k, np.nan)
    if np.isfinite(smooth).all() and k:
        nearest = nearest_slice(v[in_range], slice_v)
        for i in range(k):
            mine = np.abs(smooth[nearest == i])
            if mine.size >= MIN_SLICE_SAMPLES and v0 <= slice_v[i] <= v1:
                slice_p95[i] = float(np.percentile(mine, 95))
    limit = local_limits(slice_radius, relative_p95, max_p95, floor_p95)
    excess = np.where(np.isnan(slice_p95), -np.inf, slice_p95 / limit)
    worst = [int(i) for i in np.argsort(-excess)[:3] if np.isfinite(excess[i])]
    raw, smooth = np.abs(raw), np.abs(smooth)
    support, gap = _support(surface, cloud)
    return Quality(
        surface_support=support,
        largest_gap=gap,
        residual_mean=float(raw.mean()),
        residual_p95=float(np.percentile(raw, 95)),
        residual_max=float(raw.max()),
        error_mean=float(smooth.mean()),
        error_p95=float(np.percentile(smooth, 95)),
        error_max=float(smooth.max()),
        coverage=float(covered),
        lateral_outside=(float(before), float(after)),
        cap_fraction=float(cap_fraction),
        slice_error_p95=slice_p95,
        slice_limit=limit,
        worst=worst,
    )


def _support(surface, cloud: FloatArray) -> tuple[float, tuple[float, float]]:
    """Area fraction of the fitted surface with input points within 3 point spacings."""
    tree = cKDTree(cloud)
    spacing = float(np.median(tree.query(cloud[:: max(1, cloud.shape[0] // 2000)], k=2)[0][:, 1]))
    u = np.linspace(-np.pi, np.pi, 96, endpoint=False)
    v = np.linspace(surface.v_range[0], surface.v_range[1], 64)
    grid = surface.point(u[None, :], v[:, None]).reshape(-1, 3)
    area = np.clip(surface.radius(u[None, :], v[:, None]), 0.0, None).ravel()  # dA ~ R du dv
    distance = tree.query(grid)[0]
    supported = distance <= 3.0 * spacing
    worst = int(np.argmax(distance))
    gap = (float(u[worst % u.size]), float(v[worst // u.size]))
    return float(np.sum(area[supported]) / max(np.sum(area), 1e-300)), gap


def check_quality(quality: Quality, surface, slice_t: FloatArray, opts: dict) -> str:
    """What is wrong with a fit, as one message naming region and likely cause ("" if fine).

    Thresholds (fit options): the p95 of the noise-averaged error over the fitted range
    must not exceed ``max_error_p95`` (1 mm); in every slice it must not exceed
    ``max_relative_error_p95`` (3 %) of the local radius, clipped to [0.6 mm, 1 mm]; the
    covered lateral area must be at least ``min_lateral_coverage`` (80 %); the fitted
    surface must have points near at least ``min_surface_support`` (70 %) of its area.
    """
    length = surface.curve.length
    problems: list[str] = []
    measured = (
        f"(residual of the input points mean {quality.residual_mean * 1e3:.2f} / p95 "
        f"{quality.residual_p95 * 1e3:.2f} / max {quality.residual_max * 1e3:.2f} mm; "
        f"noise-averaged error p95 {quality.error_p95 * 1e3:.2f} mm; lateral coverage "
        f"{quality.coverage:.0%})"
    )
    if quality.coverage < opts["min_lateral_coverage"]:
        start, end = quality.lateral_outside
        side = "start" if start >= end else "end"
        where = (
            f"{max(start, end):.0%} of the side surface lies beyond the fitted range at the "
            f"{side} of the skeleton (v {'<' if side == 'start' else '>'} "
            f"{surface.v_range[0 if side == 'start' else 1]:.3f})"
        )
        problems.append(
            f"only {quality.coverage:.0%} of the side surface is fitted (need "
            f"{opts['min_lateral_coverage']:.0%}): {where}; likely cause: the sections "
            "there are not valid (a branch, a sharp bend or junction, or holes in the scan); "
            "crop the scan to one tube or fill the holes"
        )
    if quality.surface_support < opts["min_surface_support"]:
        u_gap, v_gap = quality.largest_gap
        problems.append(
            f"{1.0 - quality.surface_support:.0%} of the fitted surface has no input points "
            f"near it (need at least {opts['min_surface_support']:.0%} supported; largest gap "
            f"around u = {u_gap:.2f} rad, v = {v_gap:.3f}): holes in the scan, the surface "
            "there is a guess; scan the object from more sides or fill the holes"
        )
    ratio = quality.slice_error_p95 / quality.slice_limit
    over = np.flatnonzero(np.nan_to_num(ratio) > 1.0)
    if quality.error_p95 > opts["max_error_p95"] or over.size:
        worst = quality.worst[0] if quality.worst else int(np.nanargmax(ratio))
        t = float(slice_t[worst])
        region = (
            f"worst at v = {t / surface.alpha:.3f} (t = {t * 1e3:.1f} mm of "
            f"{length * 1e3:.1f} mm), p95 error {quality.slice_error_p95[worst] * 1e3:.2f} mm "
            f"against {quality.slice_limit[worst] * 1e3:.2f} mm allowed there"
        )
        problems.append(
            f"the surface misses the points by more than the limits ({over.size} slices over "
            f"3 % of the local radius or 1 mm; overall p95 {quality.error_p95 * 1e3:.2f} mm "
            f"against {opts['max_error_p95'] * 1e3:.2f} mm); {region}; likely cause: "
            + _likely_cause(surface, t, float(np.nan_to_num(quality.slice_limit[worst])))
        )
    if not problems:
        return ""
    return "; ".join(problems) + " " + measured


def _likely_cause(surface, t: float, limit: float) -> str:
    """A guess at why the fit misses its points near arc length ``t`` (metres)."""
    curve = surface.curve
    radius = float(np.clip(surface.radius(0.0, t / surface.alpha), 1e-4, None))
    lo, hi = max(t - 2 * radius, 0.0), min(t + 2 * radius, curve.length)
    tangents = curve.frame(np.array([lo, hi]))[0]
    turn = float(np.degrees(np.arccos(np.clip(tangents[0] @ tangents[1], -1.0, 1.0))))
    if turn > 45.0:
        return (
            f"the skeleton turns {turn:.0f} degrees within {(hi - lo) * 1e3:.0f} mm there: a "
            "junction or an L-shaped part; crop the scan to one straight-ish tube"
        )
    v0, v1 = surface.v_range
    position = (t / surface.alpha - v0) / max(v1 - v0, 1e-12)
    if position < 0.1 or position > 0.9:
        return (
            "an end of the object (a cap or a blunt end) that the fit bends into; crop the "
            "scan just before that end"
        )
    return (
        "the cross-sections there are not smooth star-shaped curves (corners, a fold, a "
        "second wall or a step); the method needs a smooth tube"
    )


def truth_slice_errors(
    surface, truth: GroundTruth, slice_v: FloatArray, n_u: int = 128, rows_per_slice: int = 8
) -> tuple[FloatArray, FloatArray]:
    """Per-slice 95th-percentile distances (metres) between a fitted and the exact surface.

    The ground-truth counterpart of :attr:`Quality.slice_error_p95`, for shapes whose exact
    surface is known (built-ins, random shapes): over the part of the fitted range nearest
    to each slice (:func:`nearest_slice`, the binning of :func:`measure`), the p95 of

    - the distance from the fitted surface (an ``n_u`` x ``rows_per_slice * K`` grid over
      ``v_range``) to the exact surface, and
    - the distance from the exact surface (the vertices of its fine mesh whose foot on the
      fitted skeleton lies in ``v_range``) to the fitted surface (its triangulated grid):
      the noise-free version of the gate's point-to-surface residual.

    :param surface: a :class:`~rolling_env.geometry.fitted_surface.FittedSurface`.
    :param truth: its object's exact :class:`~rolling_env.geometry.objects.GroundTruth`.
    :param slice_v: slice positions (K,) (``surface.report.slice_v``).
    :return: ``(fitted_to_exact, exact_to_fitted)``, each (K,); NaN for a slice outside
        ``v_range`` or with fewer than :data:`MIN_SLICE_SAMPLES` samples.
    """
    from rolling_env.geometry.geodesic import chart_mesh  # numba: only when measuring

    slice_v = np.asarray(slice_v, dtype=np.float64)
    v0, v1 = surface.v_range
    grid, faces, _, grid_v = chart_mesh(surface, n_u, rows_per_slice * slice_v.size)
    fitted_to_exact = truth.distance(grid)
    fitted_slice = nearest_slice(np.repeat(grid_v, n_u), slice_v)
    vertices = truth.mesh()[0]
    foot_v = surface.curve.project(vertices)[0] / surface.alpha
    inside = (foot_v >= v0) & (foot_v <= v1)
    exact_to_fitted = mesh_distance(vertices[inside], grid, faces.astype(np.int64))
    exact_slice = nearest_slice(foot_v[inside], slice_v)
    result = np.full((2, slice_v.size), np.nan)
    for i, position in enumerate(slice_v):
        if not v0 <= position <= v1:
            continue
        for row, (distance, owner) in enumerate(
            ((fitted_to_exact, fitted_slice), (exact_to_fitted, exact_slice))
        ):
            mine = distance[owner == i]
            if mine.size >= MIN_SLICE_SAMPLES:
                result[row, i] = float(np.percentile(mine, 95))
    return result[0], result[1]
