"""The pipeline: raw cloud -> clean -> skeleton -> curve -> slices -> FittedSurface."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from rolling_env.errors import (
    CompactObjectError,
    FitQualityError,
    FitQualityWarning,
    GeometryError,
    LoopError,
    SectionError,
)
from rolling_env.geometry.cleaning import CleaningStats, clean_points, estimate_noise
from rolling_env.geometry.curve import SkeletonCurve, build_curve
from rolling_env.geometry.fitted_surface import FittedSurface
from rolling_env.geometry.fourier import N_MAX, N_MIN
from rolling_env.geometry.quality import cap_mask, check_quality, measure, point_normals
from rolling_env.geometry.report import FitReport
from rolling_env.geometry.skeleton import Skeleton, branching_error, extract_skeleton
from rolling_env.geometry.slicing import Slices, fit_slices
from rolling_env.geometry.smoothing import smoothing_spline

FloatArray = NDArray[np.float64]

PATH_BRANCH = "branch-decomposition"
"""``skeleton_method`` of a tube fitted along a given branch (:func:`fit_branch_tube`)."""

DEFAULT_OPTIONS: dict[str, Any] = {
    "nonfinite": "raise",
    "outlier_neighbours": 16,
    "outlier_std_ratio": 3.0,
    "voxel_size": None,
    "skeleton_samples": 2000,
    "n_slices": 48,
    "n_min": N_MIN,
    "n_max": N_MAX,
    "epsilon": 0.002,
    "ridge": 1e-5,
    "min_coverage": 0.6,
    "min_valid_fraction": 0.5,
    "refine_iterations": 2,
    "coefficient_smoothing": None,
    "min_aspect_ratio": 1.15,
    "max_loop_fraction": 0.3,
    "max_branch_fraction": 0.12,
    "strict": True,
    "max_error_p95": 1e-3,
    "max_relative_error_p95": 0.03,
    "min_lateral_coverage": 0.8,
    "min_surface_support": 0.7,
}
"""Options of :func:`fit_surface` and their defaults (part of the cache key)."""


_OPTION_RANGES: dict[str, tuple[type, float, float]] = {
    "outlier_neighbours": (int, 0, 200),
    "outlier_std_ratio": (float, 0.1, 100.0),
    "voxel_size": (float, 1e-6, 1.0),
    "skeleton_samples": (int, 200, 20_000),
    "n_slices": (int, 8, 1000),
    "epsilon": (float, 1e-9, 1.0),
    "ridge": (float, 0.0, 1.0),
    "min_coverage": (float, 0.0, 1.0),
    "min_valid_fraction": (float, 0.0, 1.0),
    "refine_iterations": (int, 0, 10),
    "coefficient_smoothing": (float, 0.0, 1e12),
    "min_aspect_ratio": (float, 0.0, 100.0),
    "max_loop_fraction": (float, 0.0, 100.0),
    "max_branch_fraction": (float, 0.0, 100.0),
    "strict": (bool, 0, 1),
    "max_error_p95": (float, 1e-6, 1.0),
    "max_relative_error_p95": (float, 1e-4, 10.0),
    "min_lateral_coverage": (float, 0.0, 1.0),
    "min_surface_support": (float, 0.0, 1.0),
}
"""Type and allowed closed range of each numeric fit option (None allowed where noted)."""


REFINE_TANGENT_SPAN = 1.0
"""On flat-ended objects (more than :data:`FLAT_ENDED_CAPS` of the points in caps),
re-centred curves extend along the chord over one section radius at each end: the last
section centres next to a lid are noisy, and their end tangent would tilt the extension
into the lid. Elsewhere the end tangent is kept (the built-ins, 0-6 % caps, unchanged)."""

FLAT_ENDED_CAPS = 0.1


def _span(caps: NDArray[np.bool_]) -> float:
    return REFINE_TANGENT_SPAN if float(np.mean(caps)) > FLAT_ENDED_CAPS else 0.0


def fit_options(**options: Any) -> dict[str, Any]:
    """Defaults updated with ``options``; unknown names raise :class:`GeometryError`."""
    unknown = sorted(set(options) - set(DEFAULT_OPTIONS) - {"progress", "source"})
    if unknown:
        raise GeometryError(
            f"unknown fit option(s) {', '.join(map(repr, unknown))}; "
            f"valid options: {', '.join(sorted(DEFAULT_OPTIONS))}"
        )
    merged = dict(DEFAULT_OPTIONS)
    merged.update({k: v for k, v in options.items() if k in DEFAULT_OPTIONS})
    if not (isinstance(merged["n_min"], int) and isinstance(merged["n_max"], int)):
        raise GeometryError("n_min and n_max must be integers")
    if not 1 <= merged["n_min"] <= merged["n_max"] <= 32:
        raise GeometryError(
            f"need 1 <= n_min <= n_max <= 32, got n_min={merged['n_min']}, n_max={merged['n_max']}"
        )
    for name, (kind, low, high) in _OPTION_RANGES.items():
        value = merged[name]
        if value is None and name in ("voxel_size", "coefficient_smoothing"):
            continue
        if kind is bool:
            ok = isinstance(value, bool | np.bool_)
        elif kind is int:
            ok = isinstance(value, int | np.integer) and not isinstance(value, bool)
        else:
            ok = isinstance(value, int | float | np.number) and not isinstance(value, bool)
            ok = ok and bool(np.isfinite(value))
        ok = ok and (kind is bool or low <= value <= high)
        if not ok:
            what = {bool: "True or False", int: "an integer", float: "a number"}[kind]
            span = "" if kind is bool else f" in [{low:g}, {high:g}]"
            got = value.item() if isinstance(value, np.generic) else value
            raise GeometryError(f"fit option {name!r} must be {what}{span}, got {got!r}")
    return merged


def clean_cloud(points: ArrayLike, opts: dict[str, Any]) -> tuple[FloatArray, CleaningStats]:
    """:func:`~.cleaning.clean_points` with the cleaning options of ``opts``
    (:func:`fit_options`): the one cleaning every fit entry point runs."""
    return clean_points(
        points,
        nonfinite=opts["nonfinite"],
        outlier_neighbours=opts["outlier_neighbours"],
        outlier_std_ratio=opts["outlier_std_ratio"],
        voxel_size=opts["voxel_size"],
    )


@contextmanager
def _timed(timings: dict[str, float], stage: str) -> Iterator[None]:
    start = time.perf_counter()
    yield
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - start


def _smooth_coefficients(
    v: FloatArray, coefficients: FloatArray, lam: float | None
) -> tuple[FloatArray, FloatArray]:
    """C^2 cubic smoothing splines of each coefficient over ``v``, as PPoly (breaks, c).

    Every coefficient column gets its own GCV-chosen smoothing (:mod:`.smoothing`).

    :return: breaks (K,), coefficients (4, K - 1, 2n + 1) in FourierSurface's layout.
    """
    spline = smoothing_spline(v, coefficients, lam)
    return np.asarray(spline.x, dtype=np.float64), np.asarray(spline.c, dtype=np.float64)


def _orient_thick_end_first(path: FloatArray, cloud: FloatArray) -> FloatArray:
    """Reverse the path if its second half is thicker, so v = 0 is the thick end."""
    distance, index = cKDTree(path).query(cloud)
    half = index < path.shape[0] / 2
    if np.any(half) and np.any(~half) and distance[half].mean() < distance[~half].mean():
        return path[::-1].copy()
    return path


def _fit_to_cloud(
    curve: SkeletonCurve, cloud: FloatArray
) -> tuple[SkeletonCurve, tuple[FloatArray, FloatArray, FloatArray]]:
    """Crop an overshooting curve to the cloud's foot points; tube coordinates of the cloud."""
    t, u, rho = curve.project(cloud)
    # Order statistics, not extremes: a handful of points may clamp to an end of an
    # overshooting curve.
    ordered = np.sort(t)
    k = min(5, ordered.size // 2)
    t_start, t_end = float(ordered[k]), float(ordered[-1 - k])
    if t_start > 1e-3 * curve.length or t_end < (1.0 - 1e-3) * curve.length:
        curve = curve.crop(t_start, t_end)
        t = np.clip(t - t_start, 0.0, curve.length)
    return curve, (t, u, rho)


def _width_across(cloud: FloatArray, curve: SkeletonCurve) -> float:
    """Largest robust extent (metres) of ``cloud`` across the curve's end-to-end chord.

    The 0.5-99.5 % spread along 36 directions normal to the chord: independent of where
    the first-pass curve lies inside the object.
    """
    chord = curve.position(curve.length) - curve.position(0.0)
    chord /= max(float(np.linalg.norm(chord)), 1e-300)
    helper = np.eye(3)[int(np.argmin(np.abs(chord)))]
    first = np.cross(chord, helper)
    first /= np.linalg.norm(first)
    second = np.cross(chord, first)
    angle = np.linspace(0.0, np.pi, 36, endpoint=False)
    directions = np.cos(angle)[:, None] * first + np.sin(angle)[:, None] * second
    projected = cloud[:: max(1, cloud.shape[0] // 20_000)] @ directions.T
    spread = np.quantile(projected, 0.995, axis=0) - np.quantile(projected, 0.005, axis=0)
    return float(spread.max())


def _check_shape(
    skeleton: Skeleton,
    curve: SkeletonCurve,
    coordinates: tuple[FloatArray, FloatArray, FloatArray],
    cloud: FloatArray,
    opts: dict[str, Any],
) -> None:
    """Refuse objects without a single open tube as their surface, naming the cause.

    In this order, because each later test misreads the earlier cases: a compact body
    (a box) contracts to a medial surface that looks branched; a ring closes its graph.
    """
    t, _, rho = coordinates
    limit = opts["max_branch_fraction"] * skeleton.path_length
    strong = [i for i, b in enumerate(skeleton.branches) if b > limit]
    if strong:
        # A compact body contracts to a medial surface: its graph branches towards the
        # corners and its longest path runs corner to corner through the middle, so it is
        # compact when that path is barely longer than twice its distance to the surface.
        # (The chord-based width below would count the span of an L-shaped path instead.)
        off_end = (t > 1e-6 * curve.length) & (t < (1.0 - 1e-6) * curve.length)
        width = 2.0 * float(np.quantile(rho[off_end] if np.any(off_end) else rho, 0.99))
        compact_limit = 1.3 * opts["min_aspect_ratio"]
    else:
        width = _width_across(cloud, curve)
        compact_limit = opts["min_aspect_ratio"]
    aspect = curve.length / width
    if aspect < compact_limit:
        raise CompactObjectError(
            f"the object is not elongated: its skeleton is {curve.length * 1e3:.1f} mm long and "
            f"the object is {width * 1e3:.1f} mm across it (aspect ratio {aspect:.2f}, need >= "
            f"{compact_limit:.2f}{' for a branched skeleton' if strong else ''}); a compact "
            "body (a box, a ball) has no curve skeleton to roll along: use an elongated "
            "object, or lower min_aspect_ratio if this one is a short round tube"
        )
    # A real hole is wider than the tube: cycles of the graph inside a thick body are not.
    hole = max(opts["max_loop_fraction"] * skeleton.path_length, 4.0 * np.pi * np.median(rho))
    if skeleton.loop_length > hole:
        centre = ", ".join(f"{1e3 * x:.0f}" for x in skeleton.loop_centre)
        raise LoopError(
            f"the skeleton closes into a loop of {skeleton.loop_length * 1e3:.1f} mm around "
            f"({centre}) mm (main path {skeleton.path_length * 1e3:.1f} mm): the object has a "
            "hole through it (a ring, a handle, a letter-shaped part); only open single tubes "
            "are supported: cut the loop open (crop the scan) and fit again"
        )
    if strong:
        i = max(strong, key=lambda j: skeleton.branches[j])
        raise branching_error(
            skeleton.branches[i],
            skeleton.path_length,
            skeleton.branch_tips[i],
            skeleton.branch_roots[i],
        )


def _side_only(
    curve: SkeletonCurve,
    coordinates: tuple[FloatArray, FloatArray, FloatArray],
    normals: FloatArray,
    cloud: FloatArray,
) -> tuple[tuple[FloatArray, FloatArray, FloatArray], NDArray[np.bool_], FloatArray]:
    """Tube coordinates of the side-surface points only, the cap mask and ``n . T``.

    Cap points (normals almost along the skeleton: flat lids, the tips of blunt ends) are
    not part of the side surface ``rho = R(u, t)``; left in, a lid fills its slice windows
    with radii from 0 to R and an oblique slice through it can still look closed.

    :return: ``(t, u, rho)`` of the side points, the cap mask of the whole cloud (N,), and
        the signed ``n . T`` of the side points with ``n`` oriented away from the skeleton.
    """
    t = coordinates[0]
    tangent = curve.frame(t)[0]
    caps = cap_mask(normals, tangent)
    keep = ~caps
    radial = cloud[keep] - curve.position(t[keep])
    sign = np.sign(np.sum(normals[keep] * radial, axis=1))
    along = sign * np.sum(normals[keep] * tangent[keep], axis=1)
    return (t[keep], coordinates[1][keep], coordinates[2][keep]), caps, along


def _centres(curve: SkeletonCurve, slices: Slices) -> FloatArray:
    """Area centroids of the fitted sections of the valid slices (metres, (K, 3)).

    The centroid of the region ``r <= R(u)`` is ``(2/3) int R^3 (cos u, sin u) du /
    int R^2 du``; it moves exactly with the section, so one refinement step re-centres the
    skeleton whatever the section's shape (the first-harmonic offset would only do so for
    circles).
    """
    chosen = slices.valid_in_run()
    t = slices.t[chosen]
    coefficients = slices.coefficients[chosen]
    n = (coefficients.shape[1] - 1) // 2
    u = np.linspace(-np.pi, np.pi, 256, endpoint=False)
    basis = np.concatenate(
        [
            np.ones((u.size, 1)),
            np.sin(np.outer(u, np.arange(1, n + 1))),
            np.cos(np.outer(u, np.arange(1, n + 1))),
        ],
        axis=1,
    )
    radius = np.clip(coefficients @ basis.T, 0.0, None)  # (K, 256)
    area = np.sum(radius**2, axis=1)
    x = (2.0 / 3.0) * np.sum(radius**3 * np.cos(u), axis=1) / area
    y = (2.0 / 3.0) * np.sum(radius**3 * np.sin(u), axis=1) / area
    _, normal, binormal = curve.frame(t)
    return curve.position(t) + x[:, None] * normal + y[:, None] * binormal


def fit_surface(points: ArrayLike, **options: Any) -> FittedSurface:
    """Fit a :class:`FittedSurface` to an object point cloud (metres).

    :param points: shape (N, 3).
    :param options: see :data:`DEFAULT_OPTIONS`; also ``progress`` (tqdm bar) and
        ``source`` (label for the report).
    :raises GeometryError: (subclasses) for unusable input, with the offending value.
    """
    units_note = str(getattr(points, "units_note", ""))
    progress = bool(options.pop("progress", False))
    source = str(options.pop("source", "array"))
    opts = fit_options(**options)
    timings: dict[str, float] = {}
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=4, desc=f"fitting {source}", unit="stage")

    def step(name: str) -> None:
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update(1)
            if name == "fit":
                bar.close()

    with _timed(timings, "clean"):
        cloud, stats = clean_cloud(points, opts)
    step("clean")
    with _timed(timings, "skeleton"):
        skeleton = extract_skeleton(
            cloud, n_samples=opts["skeleton_samples"], raise_branching=False
        )
    step("skeleton")
    return _fit_tube(cloud, stats, skeleton, opts, source, units_note, timings, step)


def _no_step(name: str) -> None:
    """No progress bar."""


def fit_branch_tube(
    cloud: FloatArray, path: FloatArray, stats: CleaningStats, **options: Any
) -> FittedSurface:
    """The tube of one skeleton branch: the pipeline after the skeleton, along ``path``.

    For a branch of a :func:`~.branching.decompose` decomposition: the curve, slices and
    Fourier spline of :func:`fit_surface`, run on ``cloud`` (the branch's own points of an
    already cleaned cloud) along the given ordered ``path``, without a new skeleton and
    without the single-tube shape checks (the decomposition has judged the shape).

    :param cloud: (N, 3) metres, cleaned (no new cleaning runs).
    :param path: ordered skeleton chain (P, 3), metres.
    :param stats: the cleaning statistics of the whole cloud (for the report).
    :param options: :func:`fit_surface` options (``source`` too).
    """
    source = str(options.pop("source", "branch"))
    opts = fit_options(**options)
    path = np.asarray(path, dtype=np.float64)
    skeleton = Skeleton(
        path=path,
        method=PATH_BRANCH,
        contracted=path,
        vertices=path,
        edges=np.stack([np.arange(len(path) - 1), np.arange(1, len(path))], axis=1),
        iterations=0,
        path_length=float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))),
    )
    return _fit_tube(cloud, stats, skeleton, opts, source, "", {}, None, check_shape=False)


def _fit_tube(
    cloud: FloatArray,
    stats: CleaningStats,
    skeleton: Skeleton,
    opts: dict[str, Any],
    source: str,
    units_note: str,
    timings: dict[str, float],
    step: Callable[[str], None] | None,
    check_shape: bool = True,
) -> FittedSurface:
    """:func:`fit_surface` after the skeleton: curve, slices, spline, report, quality gate."""
    step = step or _no_step
    slice_args = {
        k: opts[k] for k in ("n_slices", "n_min", "n_max", "epsilon", "ridge", "min_coverage")
    }
    with _timed(timings, "curve_and_slices"):
        noise = estimate_noise(cloud)
        normals = point_normals(cloud)
        slice_args["noise"] = noise
        path = _orient_thick_end_first(skeleton.path, cloud)
        curve, coordinates = _fit_to_cloud(build_curve(path, cloud, trim=2.0), cloud)
        if check_shape:
            _check_shape(skeleton, curve, coordinates, cloud, opts)
        side, caps, along = _side_only(curve, coordinates, normals, cloud)
        slices = fit_slices(curve, *side, **slice_args, normal_along=along)
        for _ in range(opts["refine_iterations"]):
            if slices.valid_in_run().size < 5:
                break
            new_curve, new_coordinates = _fit_to_cloud(
                build_curve(_centres(curve, slices), cloud, tangent_span=_span(caps)), cloud
            )
            new_side, new_caps, new_along = _side_only(new_curve, new_coordinates, normals, cloud)
            new_slices = fit_slices(new_curve, *new_side, **slice_args, normal_along=new_along)
            # Re-centring must not lose valid sections: a skewed centre next to a lid can
            # tilt the straight end extension (seen on sparse flat-ended clouds); keep the
            # previous curve then.
            # A loss of one or two slices is noise (and a discrete decision there would
            # break the fit's invariance to scale and pose): only a clear loss counts.
            if new_slices.valid_in_run().size < 0.9 * slices.valid_in_run().size:
                break
            curve, coordinates, caps, slices = new_curve, new_coordinates, new_caps, new_slices
    step("slices")
    chosen = slices.valid_in_run()
    n_valid = chosen.size
    if n_valid < max(5, opts["min_valid_fraction"] * opts["n_slices"]):
        raise _section_error(slices, n_valid, opts)
    with _timed(timings, "fourier_spline"):
        alpha = curve.length / np.pi
        v = slices.t[chosen] / alpha
        breaks, coefficients = _smooth_coefficients(
            v, slices.coefficients[chosen], opts["coefficient_smoothing"]
        )
        if not np.all(np.isfinite(coefficients)):
            raise SectionError("the smoothed Fourier coefficients are not finite")
    step("fit")
    coverage = slices.coverage[chosen]
    notes = list(skeleton.notes)
    if np.min(coverage) < 0.95:
        notes.append(
            f"partial sections: angular coverage down to {np.min(coverage):.0%} "
            f"(mean {np.mean(coverage):.0%}); gaps are bridged by the regularised fit"
        )
    report = FitReport(
        source=source,
        n_input=stats.n_input,
        n_removed={
            "non-finite": stats.n_nonfinite,
            "duplicates": stats.n_duplicates,
            "outliers": stats.n_outliers,
        },
        n_used=stats.n_output,
        skeleton_method=skeleton.method,
        contraction_iterations=skeleton.iterations,
        branches=list(skeleton.branches),
        notes=notes,
        skeleton_length=curve.length,
        v_range=(float(v[0]), float(v[-1])),
        slice_v=(slices.t / alpha).tolist(),
        slice_n=slices.n.tolist(),
        slice_rel_rmse=slices.rel_rmse.tolist(),
        slice_coverage=slices.coverage.tolist(),
        slice_points=slices.n_points.tolist(),
        slice_valid=slices.valid.tolist(),
        timings=timings,
        options=dict(opts),
        noise=noise,
    )
    bridged = slices.bridged()
    if bridged.size:
        notes.append(
            f"{bridged.size} invalid slice(s) inside the object bridged by the fit at v = "
            + ", ".join(f"{slices.t[i] / alpha:.3f}" for i in bridged)
            + " (see bridged_slices)"
        )
    report.bridged_slices = bridged.tolist()
    report.units = units_note
    if "read as" in units_note and "units='auto'" not in units_note[:30]:
        notes.append(units_note)
    surface = FittedSurface(breaks, coefficients, alpha, (float(v[0]), float(v[-1])), curve, report)
    with _timed(timings, "quality"):
        quality = measure(
            surface,
            cloud,
            caps,
            noise,
            slices.t / alpha,
            slices.coefficients[:, 0],
            relative_p95=opts["max_relative_error_p95"],
            max_p95=opts["max_error_p95"],
        )
    report.record_quality(quality)
    problems = check_quality(quality, surface, slices.t, opts)
    if problems:
        message = f"the fit of {source} is not trustworthy: {problems}"
        report.quality_passed = False
        report.notes.append("fit quality below the thresholds: " + problems)
        if opts["strict"]:
            raise FitQualityError(
                message + "; pass strict=False to get the surface anyway, with a warning",
                quality,
                surface,
            )
        warnings.warn(message, FitQualityWarning, stacklevel=2)
    return surface


def _section_error(slices: Slices, n_valid: int, opts: dict[str, Any]) -> SectionError:
    """The :class:`SectionError` for too few valid slices, naming the dominant cause."""
    fitted = ~np.isnan(slices.star_violation) & (slices.n > 0)
    holes = fitted & (slices.coverage < opts["min_coverage"])
    folded = fitted & (slices.star_violation >= 0.1)
    tilt = np.zeros(slices.t.size) if slices.tilt is None else np.nan_to_num(slices.tilt)
    tilted = fitted & (tilt > 0.2)
    causes = [
        (
            int(np.count_nonzero(holes)),
            "holes in the scan: the angular coverage of "
            f"{np.count_nonzero(holes)} slices is below {opts['min_coverage']:.0%} (lowest "
            f"{np.min(slices.coverage[fitted]) if np.any(fitted) else 0:.0%}); scan the object "
            "from more sides or fill the holes",
            holes,
        ),
        (
            int(np.count_nonzero(folded)),
            f"{np.count_nonzero(folded)} sections are not star-shaped about the skeleton (a "
            "ray from the axis crosses the surface twice: a fold, a second wall, a branch or "
            "a junction); crop the scan to one simple tube",
            folded,
        ),
        (
            int(np.count_nonzero(tilted)),
            f"{np.count_nonzero(tilted)} slices are oblique to the object's axis (the "
            "skeleton bends into an end or a junction); crop the scan to one tube",
            tilted,
        ),
    ]
    count, text, mask = max(causes, key=lambda c: c[0])
    where = ""
    if count:
        t = slices.t[mask]
        where = f" between t = {t.min() * 1e3:.1f} and {t.max() * 1e3:.1f} mm along the skeleton"
    else:
        text = "too few points per slice; use a denser scan (more n_points)"
    return SectionError(
        f"only {n_valid} of {opts['n_slices']} cross-sections are closed, star-shaped and "
        f"covered (need {max(5, int(np.ceil(opts['min_valid_fraction'] * opts['n_slices'])))})"
        f"; likely cause{where}: {text}"
    )
