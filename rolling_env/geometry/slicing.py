"""Skeleton-guided cross-section slices and their Fourier fits (paper Sec. II-B, Fig. 1-2).

Every cloud point is expressed in tube coordinates about the skeleton curve: the arc
length ``t`` of its closest curve point, its polar angle ``u`` in that normal plane
(measured from the rotation-minimising normal ``N`` towards ``B``) and its distance
``rho``. A slice at ``t_k`` takes the points with ``|t - t_k| < h`` (a triangular kernel)
and fits ``rho(u)`` locally-linearly in ``t - t_k`` (:func:`fourier.fit_section`).
Because each point lies exactly in the normal plane of its own foot point, no projection
error enters; the local-linear term removes the bias of a finite slice thickness on
tapering sections.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import SectionError
from rolling_env.geometry.curve import SkeletonCurve
from rolling_env.geometry.fourier import N_MAX, N_MIN, SectionFit, angular_coverage, fit_section

FloatArray = NDArray[np.float64]


@dataclass
class Slices:
    """Per-slice fit results along the skeleton (arrays of length K unless stated).

    :param t: slice positions (arc length, metres).
    :param coefficients: (K, 2 n_max + 1) Fourier coefficients (metres); NaN rows where no
        fit was possible.
    :param n: harmonics chosen (0 where not fitted).
    :param rel_rmse: relative RMSE of the fit.
    :param coverage: fraction of 36 polar-angle bins holding points.
    :param n_points: points in the slice window.
    :param star_violation: fraction of points farther from the fit than 25 % of the mean
        radius and 4 noise standard deviations (a section not star-shaped about its centre).
    :param valid: slice is a closed, well-covered, star-shaped section whose mean radius
        exceeds three times the noise and whose window has points on both sides (it does
        not run off an open end of the data).
    :param half_width: half-width ``h`` of the slice window (metres).
    :param tilt: first-harmonic amplitude of the normals' ``n . T`` (about the sine of the
        slice's tilt against the object's axis), zeros if not measured.
    """

    t: FloatArray
    coefficients: FloatArray
    n: NDArray[np.int64]
    rel_rmse: FloatArray
    coverage: FloatArray
    n_points: NDArray[np.int64]
    star_violation: FloatArray
    valid: NDArray[np.bool_]
    half_width: float
    tilt: FloatArray | None = None

    def valid_run(self, max_gap: int = 2, min_end_block: int = 3) -> slice:
        """The longest run of valid slices, bridging gaps of up to ``max_gap`` invalid ones.

        A short gap inside the object (say, a slice through a scan hole) does not cut it in
        two: the run spans it and :meth:`valid_in_run` leaves the gap's slices out of the
        fit (they are listed by :meth:`bridged`). Gaps are never bridged at the ends: a
        block of fewer than ``min_end_block`` valid slices beyond a gap at either end of the
        run (say, a lid slice that happened to pass) is dropped.
        """
        valid_index = np.flatnonzero(self.valid)
        if valid_index.size == 0:
            return slice(0, 0)
        breaks = np.flatnonzero(np.diff(valid_index) > max_gap + 1)
        starts = np.concatenate([[0], breaks + 1])
        stops = np.concatenate([breaks, [valid_index.size - 1]])
        spans = valid_index[stops] - valid_index[starts]
        best = int(np.argmax(spans))
        run = valid_index[starts[best] : stops[best] + 1]
        while run.size:
            blocks = np.flatnonzero(np.diff(run) > 1)
            if blocks.size and blocks[0] + 1 < min_end_block:
                run = run[blocks[0] + 1 :]
            elif blocks.size and run.size - blocks[-1] - 1 < min_end_block:
                run = run[: blocks[-1] + 1]
            else:
                break
        return slice(int(run[0]), int(run[-1]) + 1)

    def bridged(self) -> NDArray[np.int64]:
        """Indices of the invalid slices inside :meth:`valid_run` (bridged gaps)."""
        run = self.valid_run()
        return run.start + np.flatnonzero(~self.valid[run])

    def valid_in_run(self) -> NDArray[np.int64]:
        """Indices of the valid slices inside :meth:`valid_run`."""
        run = self.valid_run()
        return run.start + np.flatnonzero(self.valid[run])


def fit_slices(
    curve: SkeletonCurve,
    t: FloatArray,
    u: FloatArray,
    rho: FloatArray,
    n_slices: int = 48,
    n_min: int = N_MIN,
    n_max: int = N_MAX,
    epsilon: float = 0.002,
    ridge: float = 1e-5,
    min_coverage: float = 0.6,
    min_points_per_slice: int = 200,
    max_points_per_slice: int = 3000,
    noise: float = 0.0,
    normal_along: FloatArray | None = None,
    max_tilt_deg: float = 12.0,
) -> Slices:
    """Fit every slice along ``curve`` from tube coordinates ``(t, u, rho)`` of the cloud.

    :param curve: the skeleton curve.
    :param t: foot arc lengths of the points (N,) (metres); ``u`` angles, ``rho`` radii.
    :param n_slices: number of slices, evenly spaced over the curve (ends excluded).
    :param min_coverage: smallest angular coverage of a valid slice.
    :param min_points_per_slice: the window is widened until a slice holds about this many
        points on average.
    :param max_points_per_slice: larger windows are thinned by an even stride along the
        skeleton (the radius error then averages over thousands of points already).
    :param noise: the cloud's noise standard deviation (metres), see
        :func:`~rolling_env.geometry.cleaning.estimate_noise`.
    :param normal_along: optional signed ``n . T`` of each point (N,): its outward surface
        normal along the skeleton tangent. On a slice normal to the object's axis it does
        not vary with ``u`` (it is the taper slope); a slice tilted by ``beta`` against the
        axis (a skeleton bent into an end cap) adds a first harmonic of amplitude about
        ``sin(beta) cos(phi)``. Slices whose first harmonic exceeds ``sin(max_tilt_deg)``
        are oblique and invalid.
    """
    length = curve.length
    spacing = length / (n_slices + 1)
    half_width = max(spacing, min_points_per_slice * length / max(t.size, 1))
    centres = spacing * np.arange(1, n_slices + 1)
    order = np.argsort(t)
    t_sorted, u_sorted, rho_sorted = t[order], u[order], rho[order]
    along_sorted = None if normal_along is None else normal_along[order]
    tilt = np.zeros(n_slices)
    width = 2 * n_max + 1
    coefficients = np.full((n_slices, width), np.nan)
    n_used = np.zeros(n_slices, dtype=np.int64)
    rel_rmse = np.full(n_slices, np.nan)
    coverage = np.zeros(n_slices)
    counts = np.zeros(n_slices, dtype=np.int64)
    star = np.ones(n_slices)
    valid = np.zeros(n_slices, dtype=bool)
    check_u = np.linspace(-np.pi, np.pi, 72, endpoint=False)
    residuals: list[FloatArray | None] = [None] * n_slices
    balance = np.zeros(n_slices)
    closed = np.zeros(n_slices, dtype=bool)
    for k, t_k in enumerate(centres):
        lo, hi = np.searchsorted(t_sorted, [t_k - half_width, t_k + half_width])
        counts[k] = hi - lo
        if hi - lo < 4 * (2 * n_min + 1):
            continue
        window = np.arange(lo, hi)
        if window.size > max_points_per_slice:
            window = window[np.linspace(0, window.size - 1, max_points_per_slice).astype(np.int64)]
        dt = t_sorted[window] - t_k
        ahead = int(np.count_nonzero(dt > 0))
        balance[k] = min(ahead, dt.size - ahead) / max(ahead, dt.size - ahead, 1)
        uk, rk = u_sorted[window], rho_sorted[window]
        weights = 1.0 - np.abs(dt) / half_width
        coverage[k] = angular_coverage(uk)
        if along_sorted is not None:
            tilt[k] = _first_harmonic(uk, along_sorted[window], weights)
        try:
            fit: SectionFit = fit_section(
                uk, rk, weights, offset=dt, n_min=n_min, n_max=n_max, epsilon=epsilon, ridge=ridge
            )
        except SectionError:
            continue
        coefficients[k] = fit.coefficients
        n_used[k] = fit.n
        rel_rmse[k] = fit.rel_rmse
        residuals[k] = np.abs(rk - _series(fit.coefficients + np.outer(dt, fit.slope), uk))
        closed[k] = np.min(_series(fit.coefficients, check_u)) > 0.1 * fit.coefficients[0]
    for k, res in enumerate(residuals):
        if res is None:
            continue
        a0 = coefficients[k, 0]
        # A point is "off the section" if it is farther from the fit than a quarter of the mean
        # radius and than four noise deviations; a section is star-shaped about its centre if
        # few points are off and the fit error is within noise or a tenth of the radius (a
        # second wall or fold at the same angle makes it several times larger).
        star[k] = float(np.mean(res > max(0.25 * a0, 4.0 * noise)))
        star_shaped = star[k] < 0.1 and rel_rmse[k] * a0 < max(0.1 * a0, 3.0 * noise)
        # Sections thinner than three noise deviations are noise, not shape.
        thick = coefficients[k, 0] > 3.0 * noise
        # A window with (almost) no points on one side runs off the end of the data.
        inside = balance[k] > 0.3
        normal_to_axis = tilt[k] < np.sin(np.radians(max_tilt_deg))
        valid[k] = (
            closed[k]
            and thick
            and inside
            and coverage[k] >= min_coverage
            and star_shaped
            and normal_to_axis
        )
    return Slices(
        np.asarray(centres, dtype=np.float64),
        coefficients,
        n_used,
        rel_rmse,
        coverage,
        counts,
        star,
        valid,
        half_width,
        tilt,
    )


def _first_harmonic(u: FloatArray, values: FloatArray, weights: FloatArray) -> float:
    """Amplitude of the first harmonic of ``values(u)`` (weighted least squares)."""
    basis = np.stack([np.ones_like(u), np.cos(u), np.sin(u)], axis=1)
    weighted = basis * weights[:, None]
    solution = np.linalg.lstsq(weighted.T @ basis, weighted.T @ values, rcond=None)[0]
    return float(np.hypot(solution[1], solution[2]))


def _series(coefficients: FloatArray, u: FloatArray) -> FloatArray:
    """R at angles ``u`` for one (2n+1,) coefficient vector or one per angle (M, 2n+1)."""
    n = (coefficients.shape[-1] - 1) // 2
    phase = np.asarray(u)[..., None] * np.arange(1, n + 1)
    c = np.atleast_2d(coefficients)
    r = c[:, 0] + np.sum(c[:, 1 : 1 + n] * np.sin(phase) + c[:, 1 + n :] * np.cos(phase), axis=-1)
    return r
