"""Validation and clean-up of raw point clouds (all lengths in metres)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from rolling_env.errors import DegenerateCloudError, GeometryError, PointCloudError

FloatArray = NDArray[np.float64]

MIN_POINTS = 200
"""Fewest points a cloud may have after clean-up (a few slices of ~50 points each)."""

MIN_EXTENT = 1e-3
MAX_EXTENT = 2.0
"""Accepted object size (largest bounding-box side, metres): 1 mm to 2 m. The objects are
rolled on by a fingertip: a "95 m" object is a 95 mm scan stored in millimetres."""


UNIT_FACTORS: dict[str, float] = {"m": 1.0, "cm": 100.0, "mm": 1000.0, "in": 1.0 / 0.0254}
"""File units accepted by ``load_points(..., units=...)``: coordinates are divided by these."""


def robust_extent(points: FloatArray) -> float:
    """Largest side of the box holding the central 99.8 % of the points on each axis (the
    0.1st to the 99.9th percentile): the object's size, unmoved by a few stray points.

    :param points: shape (N, 3), finite.
    """
    low, high = np.percentile(points, [0.1, 99.9], axis=0)
    return float(np.max(high - low))


def likely_units(extent: float) -> str | None:
    """The file units of a cloud ``extent`` units across that is no plausible size in metres
    (the rule of ``load_points(..., units="auto")``): 2 to 20 -> ``"cm"``, 20 to 2000 ->
    ``"mm"`` (a hand-held object is 2 cm to 2 m long); None otherwise."""
    if 2.0 < extent < 20.0:
        return "cm"
    if 20.0 <= extent <= 2000.0:
        return "mm"
    return None


def units_hint(extent: float) -> str:
    """Advice for a cloud ``extent`` file units across that is no plausible size in metres."""
    unit = likely_units(extent)
    if unit is None:
        return ""
    size = extent / UNIT_FACTORS[unit]
    return (
        f"; it looks like {unit} ({size * 1e3:.0f} mm across): divide the coordinates "
        f"by {UNIT_FACTORS[unit]:g}, or load the file with load_points(..., "
        f"units='{unit}') (units='auto' detects mm and cm)"
    )


def size_hint(points: FloatArray) -> str:
    """Advice for a cloud of implausible size: stray points (the robust extent is fine) or
    the units the robust extent suggests."""
    robust = robust_extent(points)
    if MIN_EXTENT <= robust <= MAX_EXTENT:
        return (
            f"; the central 99.8 % of the points span only {robust:.3g} m: a few stray points "
            "lie far from the object (remove them, e.g. with a statistical outlier filter)"
        )
    extent = float(np.max(np.ptp(points, axis=0)))
    return units_hint(extent if likely_units(extent) is not None else robust)


def as_points(points: ArrayLike, nonfinite: str = "raise") -> FloatArray:
    """Validate a point array and return it as a C-contiguous float64 (N, 3) array.

    :param points: array-like of shape (N, 3), metres.
    :param nonfinite: ``"raise"`` (default) to reject rows with NaN/inf, ``"drop"`` to
        remove them.
    :raises PointCloudError: wrong shape, empty, or non-finite rows when ``nonfinite="raise"``.
    """
    if nonfinite not in ("raise", "drop"):
        raise GeometryError(f"nonfinite must be 'raise' or 'drop', got {nonfinite!r}")
    try:
        array = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PointCloudError(f"points cannot be converted to a float array: {exc}") from exc
    if array.ndim != 2 or array.shape[1] != 3:
        raise PointCloudError(f"points must have shape (N, 3), got {array.shape}")
    if array.shape[0] == 0:
        raise PointCloudError("the point cloud is empty (0 points)")
    finite = np.all(np.isfinite(array), axis=1)
    if not np.all(finite):
        bad = np.flatnonzero(~finite)
        if nonfinite == "raise" or bad.size == array.shape[0]:
            raise PointCloudError(
                f"points contain {bad.size} non-finite row(s) of {array.shape[0]} "
                f"(first at index {bad[0]}: {array[bad[0]].tolist()}); "
                "pass nonfinite='drop' to remove them"
            )
        array = array[finite]
    return np.ascontiguousarray(array)


def check_cloud(points: FloatArray, min_points: int = MIN_POINTS) -> None:
    """Reject clouds that are too small, of unusable scale, or collinear/coplanar.

    :param points: shape (N, 3), metres, finite.
    :raises PointCloudError: fewer than ``min_points`` points.
    :raises DegenerateCloudError: size outside [1 mm, 100 m] or flat / line-like spread.
    """
    n = points.shape[0]
    if n < min_points:
        raise PointCloudError(
            f"the point cloud has {n} point(s) after clean-up; at least {min_points} are "
            "needed: use a denser scan, or sample more points from a mesh (n_points)"
        )
    extent = float(np.max(np.ptp(points, axis=0)))
    if not MIN_EXTENT <= extent <= MAX_EXTENT:
        raise DegenerateCloudError(
            f"the object is {extent:.3g} m across, outside the supported range "
            f"[{MIN_EXTENT:g} m, {MAX_EXTENT:g} m]; point coordinates must be in metres"
            + size_hint(points)
        )
    centred = points - points.mean(axis=0)
    singular = np.linalg.svd(centred / extent, compute_uv=False) / np.sqrt(n)
    if singular[1] < 1e-3 * singular[0]:
        raise DegenerateCloudError(
            f"the points are collinear (spread across the line {singular[1] * extent:.3g} m "
            f"for a length of {extent:.3g} m); a surface needs a 3-D cloud"
        )
    if singular[2] < 1e-3 * singular[0]:
        raise DegenerateCloudError(
            f"the points are coplanar (spread off the plane {singular[2] * extent:.3g} m "
            f"for a size of {extent:.3g} m); a surface needs a 3-D cloud"
        )


def remove_duplicates(points: FloatArray) -> FloatArray:
    """Drop exact repeats of a point, keeping the first occurrence (order preserved)."""
    order = np.lexsort(points.T[::-1])
    ordered = points[order]
    repeat = np.zeros(points.shape[0], dtype=bool)
    repeat[order[1:]] = np.all(ordered[1:] == ordered[:-1], axis=1)
    return points[~repeat]


def remove_statistical_outliers(
    points: FloatArray, n_neighbours: int = 16, std_ratio: float = 3.0
) -> FloatArray:
    """Drop points whose mean neighbour distance exceeds the cloud mean by ``std_ratio`` std.

    The same rule as open3d's ``remove_statistical_outlier``, computed with a KD-tree.
    """
    k = min(n_neighbours + 1, points.shape[0])
    if k < 3:
        return points
    distances, _ = cKDTree(points).query(points, k=k, workers=-1)
    mean = distances[:, 1:].mean(axis=1)
    keep = mean <= mean.mean() + std_ratio * mean.std()
    return points[keep]


def voxel_downsample(points: FloatArray, voxel_size: float) -> FloatArray:
    """Average the points in each cube of side ``voxel_size`` (metres).

    :return: shape (M, 3), one point per occupied voxel, in first-occurrence order.
    """
    if not (np.isfinite(voxel_size) and voxel_size > 0):
        raise GeometryError(f"voxel_size must be a positive length in metres, got {voxel_size!r}")
    cells = np.floor((points - points.min(axis=0)) / voxel_size).astype(np.int64)
    shape = cells.max(axis=0) + 1
    if float(np.prod(shape.astype(np.float64))) >= 2.0**62:
        raise GeometryError(f"voxel_size {voxel_size!r} m is too small for a cloud of this size")
    # One integer per cell: a 1-D unique is much faster than a row-wise one.
    keys = (cells[:, 0] * shape[1] + cells[:, 1]) * shape[2] + cells[:, 2]
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    sums = np.zeros((first.size, 3))
    np.add.at(sums, inverse, points)
    counts = np.bincount(inverse, minlength=first.size)[:, None]
    order = np.argsort(first)
    return (sums / counts)[order]


def downsample_to(points: FloatArray, target: int) -> FloatArray:
    """Voxel down-sampling to about ``target`` evenly spaced points (never more than N).

    The voxel size is searched geometrically so that the result has between 0.8 and 1.25
    times ``target`` points; evenly spaced samples make the Laplacian contraction reliable
    on uniformly random (scan-like) input.
    """
    n = points.shape[0]
    if n <= target:
        return points.copy()
    extent = float(np.max(np.ptp(points, axis=0)))
    # A surface of size ~extent^2 holds ~ (extent / voxel)^2 voxels.
    voxel = extent / np.sqrt(target)
    result = points
    for _ in range(12):
        result = voxel_downsample(points, voxel)
        ratio = result.shape[0] / target
        if 0.8 <= ratio <= 1.25:
            break
        voxel *= ratio**0.5
    return result


def estimate_noise(points: FloatArray, n_neighbours: int = 16, n_probe: int = 2000) -> float:
    """Sensor-noise standard deviation (metres): the median off-plane spread of local patches.

    The square root of the smallest eigenvalue of each probe point's neighbourhood
    covariance, corrected for the neighbourhood's own centroid (factor sqrt(k / (k - 3))).
    """
    rng = np.random.default_rng(0)
    probe = points[rng.choice(points.shape[0], min(n_probe, points.shape[0]), replace=False)]
    k = min(n_neighbours, points.shape[0])
    _, index = cKDTree(points).query(probe, k=k)
    patches = points[index]
    centred = patches - patches.mean(axis=1, keepdims=True)
    covariance = np.einsum("nki,nkj->nij", centred, centred) / k
    smallest = np.linalg.eigvalsh(covariance)[:, 0]
    return float(np.sqrt(np.median(np.clip(smallest, 0.0, None)) * k / max(k - 3, 1)))


@dataclass(frozen=True)
class CleaningStats:
    """How many points each clean-up step removed."""

    n_input: int
    n_nonfinite: int
    n_duplicates: int
    n_outliers: int
    n_output: int


def clean_points(
    points: ArrayLike,
    nonfinite: str = "raise",
    outlier_neighbours: int = 16,
    outlier_std_ratio: float = 3.0,
    voxel_size: float | None = None,
) -> tuple[FloatArray, CleaningStats]:
    """Validate and clean a raw cloud: non-finite rows, duplicates, statistical outliers.

    :param points: shape (N, 3), metres.
    :param nonfinite: ``"raise"`` or ``"drop"`` for rows with NaN/inf.
    :param outlier_neighbours: neighbours of the statistical outlier test (0 disables it).
    :param outlier_std_ratio: threshold of the outlier test in standard deviations.
    :param voxel_size: optional voxel down-sampling (metres) after clean-up.
    :return: the cleaned (M, 3) cloud and :class:`CleaningStats`.
    :raises PointCloudError: see :func:`as_points`.
    :raises DegenerateCloudError: see :func:`check_cloud`.
    """
    raw = np.asarray(points) if not isinstance(points, np.ndarray) else points
    n_input = int(raw.shape[0]) if raw.ndim >= 1 else 0
    finite = as_points(points, nonfinite=nonfinite)
    n_nonfinite = n_input - finite.shape[0]
    check_cloud(finite, min_points=min(MIN_POINTS, 4))
    unique = remove_duplicates(finite)
    n_duplicates = finite.shape[0] - unique.shape[0]
    inliers = unique
    if outlier_neighbours > 0:
        inliers = remove_statistical_outliers(unique, outlier_neighbours, outlier_std_ratio)
    n_outliers = unique.shape[0] - inliers.shape[0]
    if voxel_size is not None:
        inliers = voxel_downsample(inliers, voxel_size)
    check_cloud(inliers)
    stats = CleaningStats(n_input, n_nonfinite, n_duplicates, n_outliers, inliers.shape[0])
    return inliers, stats
