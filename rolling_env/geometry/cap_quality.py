"""Quality of the whole-object charts: a gate per cap, accuracy and coverage of the atlas.

The cap gate judges residuals against the sensor noise estimated on the cap itself (the
off-plane spread of local neighbourhoods, :func:`~.cleaning.estimate_noise`), so that
Gaussian noise is accepted when the surface is right and a wrong surface is refused naming
the cause:

- ``error_p95``: the systematic error: the 95th percentile of the residual averaged over
  :data:`SMOOTHING_NEIGHBOURS` neighbours (noise averages out, a misfit wider than a
  neighbourhood does not), less in quadrature the part that noise of the residuals' own
  RMS leaves in such an average (``1.96 RMS / sqrt(k)``), must not exceed
  ``cap_max_error_p95`` (1 mm, the tube's limit). With 1 mm noise an average of 32 still
  scatters by 0.18 mm: without the correction a right surface would read about 0.4 mm worse;
- ``noise_ratio``: the raw residual RMS over the estimated noise must not exceed
  ``cap_max_noise_ratio`` (a surface that is right leaves residuals of the noise's size)
  unless the excess ``sqrt(RMS^2 - noise^2)`` is within ``cap_max_error_p95``;
- ``support``: the fraction of the cap's trusted area with points near it must be at least
  ``cap_min_support`` (else the cap is a guess over a hole of the scan).

:func:`atlas_accuracy` measures a fit against ground truth (an exact surface or the scan
mesh): per chart, the area-weighted mean and p95 distance of the chart's trusted region to
the truth, and over the whole object the *coverage*: the fraction of the true surface's
area within ``tolerance`` of some chart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from rolling_env.atlas.radial import RadialChart
from rolling_env.geometry.cleaning import estimate_noise
from rolling_env.geometry.fitted_surface import FittedSurface
from rolling_env.geometry.objects import mesh_distance, sample_mesh
from rolling_env.geometry.report import AtlasReport, ChartAccuracy

FloatArray = NDArray[np.float64]

SMOOTHING_NEIGHBOURS = 32
COVERAGE_TOLERANCE = 1e-3
"""Default distance (metres) within which a true surface point counts as covered: the
fit's accuracy limit (the tube gate's ``max_error_p95``)."""


@dataclass
class CapQuality:
    """Measurements of one cap against its own points (lengths in metres).

    :param n_points: points in the trusted cone; ``noise`` their estimated noise std.
    :param residual_rms: RMS of the raw point-to-chart distances; ``residual_p95`` their p95.
    :param noise_ratio: ``residual_rms / noise`` (about 1 when the surface is right).
    :param error_mean: mean |residual| averaged over neighbours; ``averaged_p95`` its p95;
        ``error_p95`` the systematic error (``averaged_p95`` less the noise's share in
        quadrature, see the module docstring).
    :param worst_angle_deg: angle from the axis of the worst averaged residual.
    :param support: fraction of the trusted area with points within 3 spacings;
        ``largest_gap_deg`` the (angle from the axis, azimuth) of the emptiest grid cell.
    :param max_angle_deg: the chart's trusted cone; ``stop_angle_deg`` where the tube stops.
    :param layered: fraction of the points on several layers along the same rays
        (:func:`layers`); ``layered_angles_deg`` the range of their angles from the axis.
    """

    n_points: int
    noise: float
    residual_rms: float
    residual_p95: float
    noise_ratio: float
    error_mean: float
    averaged_p95: float
    error_p95: float
    worst_angle_deg: float
    support: float
    largest_gap_deg: tuple[float, float]
    max_angle_deg: float
    stop_angle_deg: float
    layered: float = 0.0
    layered_angles_deg: tuple[float, float] = (0.0, 0.0)


LAYER_RESIDUAL = 2e-3
"""A residual beyond ``max(5 noise, LAYER_RESIDUAL)`` (metres) with one of the opposite sign
along a neighbouring ray marks points on two layers of the surface (see :func:`layers`)."""


def layers(
    chart: RadialChart, points: FloatArray, distance: FloatArray, noise: float
) -> tuple[float, tuple[float, float]]:
    """Fraction of ``points`` (N, 3) on several layers along the same rays from the centre.

    A star-shaped end meets each ray once, so its residuals (``distance`` (N,), metres)
    are noise, or of one sign locally where the cap rounds a sharp rim. Where the end is
    not star-shaped (a recess, an undercut, a fold) the ray crosses it two or three times:
    points far outside and far inside the fitted surface share a direction. Such a point
    has a residual beyond ``max(5 noise, LAYER_RESIDUAL)`` and, within three point
    spacings in direction, one of the opposite sign beyond it too.

    :return: that fraction and the range of their angles from the axis (degrees).
    """
    threshold = max(5.0 * noise, LAYER_RESIDUAL)
    big = np.flatnonzero(np.abs(distance) > threshold)
    if big.size < 2:
        return 0.0, (0.0, 0.0)
    offset = points - chart.centre
    direction = offset / np.linalg.norm(offset, axis=1, keepdims=True)
    spacing = float(np.median(cKDTree(direction).query(direction, k=2)[0][:, 1]))
    tree = cKDTree(direction[big])
    pairs = tree.query_pairs(3.0 * spacing, output_type="ndarray")
    if pairs.size == 0:
        return 0.0, (0.0, 0.0)
    opposite = pairs[np.sign(distance[big][pairs[:, 0]]) != np.sign(distance[big][pairs[:, 1]])]
    layered = np.unique(opposite.ravel())
    if layered.size == 0:
        return 0.0, (0.0, 0.0)
    theta = np.degrees(np.arccos(np.clip(direction[big][layered] @ chart.frame[2], -1.0, 1.0)))
    return layered.size / points.shape[0], (float(theta.min()), float(theta.max()))


def chart_residuals(chart: RadialChart, points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Angle from the axis (radians, (N,)) and signed first-order distance (metres, (N,)) of
    ``points`` to a radial chart: ``(|p - c| - r(a, b)) |n . d|`` along the normal."""
    a, b = chart.inverse(points)
    jet = chart.embedding_derivatives(a, b)
    normal = np.cross(jet.x_u, jet.x_v)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    offset = points - chart.centre
    distance = np.linalg.norm(offset, axis=1)
    ray = offset / distance[:, None]
    r = chart.radius.jet(a, b)[0]
    return np.arctan(np.hypot(a, b)), (distance - r) * np.abs(np.sum(normal * ray, axis=1))


Mesh = tuple[FloatArray, NDArray[np.int64]]


def cap_mesh(chart: RadialChart, n_theta: int = 48, n_phi: int = 96) -> Mesh:
    """Triangulation of a radial chart's trusted cone: vertices (V, 3), faces (F, 3).

    A polar grid of directions (angle from the axis up to ``max_angle``, azimuth) with a
    fan around the axis vertex.
    """
    theta = np.linspace(0.0, chart.max_angle, n_theta + 1)[1:]
    phi = np.linspace(0.0, 2.0 * np.pi, n_phi, endpoint=False)
    rho = np.tan(theta)[:, None]
    a = np.concatenate([[0.0], (rho * np.cos(phi)).ravel()])
    b = np.concatenate([[0.0], (rho * np.sin(phi)).ravel()])
    vertices = chart.embedding_derivatives(a, b).x
    index = 1 + np.arange(n_theta * n_phi).reshape(n_theta, n_phi)
    right = np.roll(index, -1, axis=1)
    fan = np.stack([np.zeros(n_phi, dtype=np.int64), index[0], right[0]], axis=1)
    p, q, s, t = index[:-1], right[:-1], index[1:], right[1:]
    quads = np.concatenate([np.stack([p, s, t], -1), np.stack([p, t, q], -1)]).reshape(-1, 3)
    return vertices, np.concatenate([fan, quads]).astype(np.int64)


def triangle_areas(vertices: FloatArray, faces: NDArray[np.int64]) -> FloatArray:
    """Area of each triangle (F,), square metres."""
    tri = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def tube_mesh(tube: FittedSurface, n_u: int = 128, n_v: int = 160) -> Mesh:
    """Triangulation of the tube over its ``v_range``: vertices (V, 3), faces (F, 3)."""
    u = np.linspace(-np.pi, np.pi, n_u, endpoint=False)
    v = np.linspace(*tube.v_range, n_v)
    vertices = tube.point(u[None, :], v[:, None]).reshape(-1, 3)
    index = np.arange(n_v * n_u).reshape(n_v, n_u)
    right = np.roll(index, -1, axis=1)
    p, q, s, t = index[:-1], right[:-1], index[1:], right[1:]
    faces = np.concatenate([np.stack([p, q, t], -1), np.stack([p, t, s], -1)]).reshape(-1, 3)
    return vertices, faces.astype(np.int64)


def measure_cap(cap: Any, cloud: FloatArray, tube_noise: float) -> CapQuality:
    """The :class:`CapQuality` of a :class:`~.caps.CapFit` against its own points.

    :param cloud: the cleaned cloud (N, 3), for the support measurement.
    :param tube_noise: the tube fit's noise estimate (used if the cap has too few points).
    """
    chart = cap.chart
    angle, distance = chart_residuals(chart, cap.points)
    inside = angle <= chart.max_angle
    points, distance, angle = cap.points[inside], distance[inside], angle[inside]
    n = points.shape[0]
    noise = estimate_noise(points) if n >= 64 else float(tube_noise)
    if n >= SMOOTHING_NEIGHBOURS:
        index = cKDTree(points).query(points, k=SMOOTHING_NEIGHBOURS)[1]
        smooth = np.abs(distance[index].mean(axis=1))
    else:
        smooth = np.full(max(n, 1), np.inf)
    raw = np.abs(distance) if n else np.array([np.inf])
    rms = float(np.sqrt(np.mean(raw**2)))
    averaged_p95 = float(np.percentile(smooth, 95))
    noise_share = 1.96 * rms / math.sqrt(SMOOTHING_NEIGHBOURS)
    worst = float(np.degrees(angle[int(np.argmax(smooth))])) if n else 0.0
    support, gap = _cap_support(chart, cloud)
    stop = math.degrees(math.atan2(cap.stop_radius, cap.stop_depth))
    layered, layered_angles = layers(chart, points, distance, noise) if n else (0.0, (0, 0))
    return CapQuality(
        layered=layered,
        layered_angles_deg=layered_angles,
        n_points=int(n),
        noise=float(noise),
        residual_rms=rms,
        residual_p95=float(np.percentile(raw, 95)),
        noise_ratio=rms / max(noise, 1e-9),
        error_mean=float(np.mean(smooth)),
        averaged_p95=averaged_p95,
        error_p95=math.sqrt(max(averaged_p95**2 - noise_share**2, 0.0)),
        worst_angle_deg=worst,
        support=support,
        largest_gap_deg=gap,
        max_angle_deg=math.degrees(chart.max_angle),
        stop_angle_deg=stop,
    )


def _cap_support(chart: RadialChart, cloud: FloatArray) -> tuple[float, tuple[float, float]]:
    """Area fraction of the trusted cone with cloud points within 3 point spacings."""
    tree = cKDTree(cloud)
    spacing = float(np.median(tree.query(cloud[:: max(1, cloud.shape[0] // 2000)], k=2)[0][:, 1]))
    vertices, faces = cap_mesh(chart, 32, 64)
    area = triangle_areas(vertices, faces)
    centres = vertices[faces].mean(axis=1)
    distance = tree.query(centres)[0]
    supported = distance <= 3.0 * spacing
    worst = centres[int(np.argmax(distance))]
    a, b = chart.inverse(worst[None])
    gap = (
        float(np.degrees(np.arctan(np.hypot(a[0], b[0])))),
        float(np.degrees(np.arctan2(b[0], a[0]))),
    )
    return float(np.sum(area[supported]) / max(np.sum(area), 1e-300)), gap


MAX_LAYERED = 0.01
"""Largest fraction of a cap's points on several layers (:func:`layers`) before a misfit is
blamed on the end not being star-shaped."""


def check_cap(quality: CapQuality, opts: dict[str, Any]) -> str:
    """What is wrong with a cap, naming the region and the likely cause ("" if fine)."""
    problems: list[str] = []
    measured = (
        f"(residual RMS {quality.residual_rms * 1e3:.2f} mm against an estimated noise of "
        f"{quality.noise * 1e3:.2f} mm; neighbour-averaged residual p95 "
        f"{quality.averaged_p95 * 1e3:.2f} mm; {quality.n_points} points; support "
        f"{quality.support:.0%})"
    )
    if quality.support < opts["cap_min_support"]:
        theta, phi = quality.largest_gap_deg
        problems.append(
            f"{1.0 - quality.support:.0%} of the cap has no points near it (need "
            f"{opts['cap_min_support']:.0%} supported; largest gap {theta:.0f} degrees from "
            f"the axis at azimuth {phi:.0f} degrees): holes in the scan of the end, the cap "
            "there is a guess; scan the end from more sides or fill the holes"
        )
    misfit = quality.error_p95 > opts["cap_max_error_p95"]
    # Residuals far above the noise count only when their excess is itself above the
    # accuracy limit: on a clean scan (0.1 mm noise) a sharp rim leaves 0.5 mm residuals
    # that are many times the noise but well within the fit's accuracy.
    excess = math.sqrt(max(quality.residual_rms**2 - quality.noise**2, 0.0))
    noisy = quality.noise_ratio > opts["cap_max_noise_ratio"] and excess > opts["cap_max_error_p95"]
    if misfit or noisy:
        near_tube = abs(quality.worst_angle_deg - quality.stop_angle_deg) < 6.0
        if quality.layered > MAX_LAYERED:
            low, high = quality.layered_angles_deg
            cause = (
                f"the end is not star-shaped from the centre on its axis: "
                f"{quality.layered:.1%} of its points lie on two or more layers along the same "
                f"rays, {low:.0f}-{high:.0f} degrees from the axis (a recess, an undercut or a "
                "fold); crop the scan before that end"
            )
        elif near_tube:
            cause = (
                "where the tube stops: a sharp rim or edge there, or the tube bending into "
                "the end so that cap and tube disagree over their overlap"
            )
        elif quality.worst_angle_deg > quality.max_angle_deg - 6.0:
            cause = (
                "the end is not star-shaped from the centre near the edge of the cone (a "
                "recess or an undercut)"
            )
        else:
            cause = (
                "a feature of the end sharper than the cap resolves (an edge, a thin rim, a "
                "recess or a step) or an end that is not star-shaped from the centre"
            )
        what = (
            f"the cap misses its points (systematic error p95 "
            f"{quality.error_p95 * 1e3:.2f} mm against {opts['cap_max_error_p95'] * 1e3:.2f} "
            "mm allowed)"
            if misfit
            else f"the residuals are {quality.noise_ratio:.1f} times the estimated sensor "
            f"noise (allowed {opts['cap_max_noise_ratio']:g})"
        )
        problems.append(
            f"{what}, worst {quality.worst_angle_deg:.0f} degrees from the axis; likely "
            f"cause: {cause}"
        )
    return "; ".join(problems) + (" " + measured if problems else "")


def systematic_slice_error(report: Any) -> FloatArray:
    """Per-slice systematic error of a tube fit (metres, (K,); 0 where unmeasured).

    The fit's neighbour-averaged residual p95 per slice less, in quadrature, the share
    noise leaves in an average of 32 (``1.96 sigma / sqrt(32)``, ``sigma`` from the
    residuals' mean as ``sqrt(pi / 2) mean|r|``). With 1 mm noise a right tube reads
    0.6-0.8 mm per slice; this removes the noise's 0.35 mm.
    """
    p95 = np.nan_to_num(np.asarray(report.slice_error_p95, dtype=float), nan=0.0)
    sigma = math.sqrt(math.pi / 2.0) * float(np.nan_to_num(report.residual_mean, nan=0.0))
    share = 1.96 * sigma / math.sqrt(32.0)
    return np.sqrt(np.clip(p95**2 - share**2, 0.0, None))


def trimmed_tube_problems(full: FittedSurface, tube: FittedSurface) -> str:
    """Slices of the trimmed tube's range whose systematic error
    (:func:`systematic_slice_error`) exceeds the fit's ``max_error_p95`` (1 mm).

    Unlike :func:`fit_surface`'s per-slice 3 % of the radius, this holds for 1 mm noise.
    """
    report = full.report
    slice_v = np.asarray(report.slice_v, dtype=float)
    if slice_v.size == 0 or len(report.slice_error_p95) != slice_v.size:
        return ""
    v0, v1 = tube.v_range
    systematic = systematic_slice_error(report)
    limit = float(report.options.get("max_error_p95", 1e-3))
    inside = (slice_v >= v0) & (slice_v <= v1)
    over = np.flatnonzero(inside & (systematic > limit))
    if not over.size:
        return ""
    worst = over[np.argmax(systematic[over])]
    return (
        f"{over.size} slices inside the trusted range miss their points (worst at v = "
        f"{slice_v[worst]:.3f}, systematic p95 {systematic[worst] * 1e3:.2f} mm against "
        f"{limit * 1e3:.2f} mm); likely cause: the cross-sections there are not smooth "
        "star-shaped curves (a fold, a branch, a second wall)"
    )


def _area_samples(vertices: FloatArray, faces: NDArray[np.int64], n: int, seed: int) -> FloatArray:
    return sample_mesh(vertices, faces, n, np.random.default_rng(seed))


def atlas_accuracy(
    atlas: Any,
    truth: Any,
    tolerance: float = COVERAGE_TOLERANCE,
    n_samples: int = 40_000,
    seed: int = 0,
    source: str = "",
) -> AtlasReport:
    """Accuracy of every chart and the coverage of the true surface (an :class:`AtlasReport`).

    :param atlas: an :class:`~.caps.AtlasFit`, or anything with ``meshes()`` returning
        ``(name, vertices, faces)`` of each chart's trusted region (a
        :class:`~.branch_atlas.BranchedAtlas`).
    :param truth: ground truth with ``distance(points)`` and either ``sample(n, rng)``
        (area samples: :class:`~.cap_shapes.CapShapeTruth`) or ``mesh() -> (vertices,
        faces)`` (the built-ins' truth, or :class:`MeshTruth` for a scan mesh).
    :param tolerance: coverage distance (metres).
    :param n_samples: area samples of the true surface (and per chart, its share).
    """
    meshes: list[tuple[str, FloatArray, NDArray[np.int64]]]
    if callable(getattr(atlas, "meshes", None)):  # any atlas that triangulates its charts
        meshes = atlas.meshes()
    else:
        meshes = [("tube", *tube_mesh(atlas.tube))]
        meshes += [(cap.chart.name, *cap_mesh(cap.chart)) for cap in atlas.caps]
    rows: list[ChartAccuracy] = []
    areas = [float(triangle_areas(vertices, faces).sum()) for _, vertices, faces in meshes]
    total = max(sum(areas), 1e-300)
    pooled_d, pooled_w = [], []
    for (name, vertices, faces), area in zip(meshes, areas, strict=True):
        n = max(2000, int(n_samples * area / total))
        samples = _area_samples(vertices, faces, n, seed)
        distance = np.asarray(truth.distance(samples), dtype=float)
        rows.append(
            ChartAccuracy(
                name=name,
                area=area,
                mean=float(distance.mean()),
                p95=float(np.percentile(distance, 95)),
                max=float(distance.max()),
            )
        )
        pooled_d.append(distance)
        pooled_w.append(np.full(n, area / n))
    d, w = np.concatenate(pooled_d), np.concatenate(pooled_w)
    order = np.argsort(d)
    cumulative = np.cumsum(w[order]) / w.sum()
    p95_all = float(d[order][np.searchsorted(cumulative, 0.95)])
    if hasattr(truth, "sample"):
        truth_points = truth.sample(n_samples, np.random.default_rng(seed + 1))
    else:
        truth_vertices, truth_faces = truth.mesh()
        truth_points = _area_samples(truth_vertices, truth_faces, n_samples, seed + 1)
    nearest = np.full(n_samples, np.inf)
    per_chart_cover = []
    for _, vertices, faces in meshes:
        to_chart = mesh_distance(truth_points, vertices, faces)
        per_chart_cover.append(float(np.mean(to_chart <= tolerance)))
        nearest = np.minimum(nearest, to_chart)
    for row, share in zip(rows, per_chart_cover, strict=True):
        row.covers = share
    covered = nearest <= tolerance
    return AtlasReport(
        source=source,
        charts=rows,
        tolerance=tolerance,
        coverage=float(np.mean(covered)),
        mean=float(np.sum(d * w) / w.sum()),
        p95=p95_all,
        uncovered_p95=float(np.percentile(nearest, 95)),
        timings=dict(getattr(atlas, "timings", {})),
        caps={cap.end: _cap_summary(cap) for cap in getattr(atlas, "caps", [])},
        refused=dict(getattr(atlas, "refused", {})),
    )


def _cap_summary(cap: Any) -> dict[str, float]:
    q = cap.quality
    if q is None:
        return {}
    return {
        "noise": q.noise,
        "residual_rms": q.residual_rms,
        "error_p95": q.error_p95,
        "support": q.support,
        "max_angle_deg": q.max_angle_deg,
        "points": float(q.n_points),
    }


@dataclass
class MeshTruth:
    """A triangle mesh as ground truth (a scan mesh): ``mesh()`` and ``distance()``.

    :param vertices: (V, 3) metres; ``faces`` (F, 3) vertex indices.
    """

    vertices: FloatArray
    faces: NDArray[np.int64]

    def mesh(self) -> tuple[FloatArray, NDArray[np.int64]]:
        """The mesh (vertices, faces)."""
        return self.vertices, self.faces

    def distance(self, points: FloatArray) -> FloatArray:
        """Unsigned distance (metres) from ``points`` (..., 3) to the mesh."""
        return mesh_distance(points, self.vertices, self.faces)


def _shape_jet(shape: Any, s: FloatArray, t: FloatArray) -> tuple[FloatArray, ...]:
    """Point and central-difference derivatives ``p, p_s, p_t, p_ss, p_st, p_tt`` of a
    built-in's exact surface ``shape.surface(s, theta)`` (steps 2 um and 2e-4 rad: the
    second differences' truncation ~1e-6 relative, their rounding ~1e-16 m / (2e-6 m)^2 *
    |p| ~ 3e-3 relative at 0.1 m)."""
    hs, ht = 2e-6, 2e-4
    f = shape.surface
    p = f(s, t)
    p_s = (f(s + hs, t) - f(s - hs, t)) / (2 * hs)
    p_t = (f(s, t + ht) - f(s, t - ht)) / (2 * ht)
    p_ss = (f(s + hs, t) - 2 * p + f(s - hs, t)) / hs**2
    p_tt = (f(s, t + ht) - 2 * p + f(s, t - ht)) / ht**2
    p_st = (f(s + hs, t + ht) - f(s + hs, t - ht) - f(s - hs, t + ht) + f(s - hs, t - ht)) / (
        4 * hs * ht
    )
    return p, p_s, p_t, p_ss, p_st, p_tt


def shape_principal_curvatures(shape: Any, s: FloatArray, theta: FloatArray) -> FloatArray:
    """Principal curvatures (..., 2), ascending, of a built-in's exact surface (a
    :class:`~.objects.TubeShape`) at ``(s, theta)`` (1/m, positive where convex), from the
    fundamental forms of its parametric surface by finite differences: an independent check
    of a fitted chart's curvature."""
    p, p_s, p_t, p_ss, p_st, p_tt = _shape_jet(shape, s, theta)
    n = np.cross(p_s, p_t)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    n *= np.sign(np.sum(n * (p - shape.centreline(s)[0]), axis=-1))[..., None]  # outward
    e, f, g = (np.sum(x * y, -1) for x, y in ((p_s, p_s), (p_s, p_t), (p_t, p_t)))
    ell, m, nn = (np.sum(x * n, -1) for x in (p_ss, p_st, p_tt))
    first = np.stack([np.stack([e, f], -1), np.stack([f, g], -1)], -2)
    second = np.stack([np.stack([ell, m], -1), np.stack([m, nn], -1)], -2)
    return np.sort(np.linalg.eigvals(-np.linalg.solve(first, second)).real, axis=-1)


def closest_shape_parameters(shape: Any, points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(s, theta)`` (each (N,)) of the closest points of a built-in's exact surface to
    ``points`` (N, 3): the nearest vertex of a fine grid, then 8 Gauss-Newton steps."""
    vertices, _, ss, tt = shape.grid_mesh(800, 256)
    index = cKDTree(vertices).query(points)[1]
    s, t = ss[index].copy(), tt[index].copy()
    for _ in range(8):
        p, p_s, p_t, *_ = _shape_jet(shape, s, t)
        jac = np.stack([p_s, p_t], -1)
        normal = np.einsum("nki,nkj->nij", jac, jac) + 1e-16 * np.eye(2)
        rhs = np.einsum("nki,nk->ni", jac, points - p)[..., None]
        step = np.linalg.solve(normal, rhs)[..., 0]
        s = np.clip(s + step[:, 0], 1e-5, shape.length - 1e-5)  # the ends are singular
        t = t + step[:, 1]
    return s, t
