"""Per-section Fourier fit of the polar radius, paper Eq. 3-4 with eta = 1.

With the fundamental frequency ``eta = 1`` the basis ``1, sin(i u), cos(i u)`` is exactly
2 pi-periodic, so the fit is a linear least-squares problem and the closure (disclosure)
term ``||m_s - m_e||`` of Eq. 4 is zero by construction. The paper instead fits a free
frequency to periodically extended data, a non-linear problem whose closure is only
approximate; the linear form is exact, unique and fast.

Coefficient vectors are ordered ``[a_0, a_1..a_n, b_1..b_n]`` for
``R(u) = a_0 + sum_i a_i sin(i u) + b_i cos(i u)`` (the layout of
:class:`rolling_env.surfaces.FourierSurface`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import GeometryError, SectionError

FloatArray = NDArray[np.float64]

N_MIN, N_MAX = 3, 8


def fourier_basis(u: ArrayLike, n: int) -> FloatArray:
    """Design matrix ``[1, sin(u)..sin(n u), cos(u)..cos(n u)]`` of shape (len(u), 2n + 1)."""
    u = np.asarray(u, dtype=np.float64).ravel()
    phase = u[:, None] * np.arange(1, n + 1)
    return np.concatenate([np.ones((u.size, 1)), np.sin(phase), np.cos(phase)], axis=1)


def evaluate(coefficients: ArrayLike, u: ArrayLike) -> FloatArray:
    """``R(u)`` for one coefficient vector of length 2n + 1 (metres)."""
    coefficients = np.asarray(coefficients, dtype=np.float64)
    n = (coefficients.size - 1) // 2
    u = np.asarray(u, dtype=np.float64)
    return (fourier_basis(u, n) @ coefficients).reshape(u.shape)


def pad(coefficients: FloatArray, n_max: int) -> FloatArray:
    """Zero-pad ``[a_0, a_1..a_n, b_1..b_n]`` to ``n_max`` harmonics."""
    n = (coefficients.size - 1) // 2
    out = np.zeros(2 * n_max + 1)
    out[0] = coefficients[0]
    out[1 : 1 + n] = coefficients[1 : 1 + n]
    out[1 + n_max : 1 + n_max + n] = coefficients[1 + n :]
    return out


def angular_coverage(u: ArrayLike, n_bins: int = 36) -> float:
    """Fraction of ``n_bins`` equal polar-angle bins that hold at least one point."""
    u = np.asarray(u, dtype=np.float64)
    bins = np.floor((np.mod(u, 2 * np.pi)) / (2 * np.pi) * n_bins).astype(int) % n_bins
    return float(np.unique(bins).size / n_bins)


@dataclass(frozen=True)
class SectionFit:
    """Fourier fit of one section.

    :param coefficients: ``[a_0, a_1..a_n_max, b_1..b_n_max]`` (metres), zero-padded.
    :param n: harmonics chosen.
    :param rel_rmse: weighted RMSE of the radius divided by ``a_0`` (the loss of Eq. 4).
    :param slope: d(coefficients)/dt of the local-linear model (1), zero-padded.
    """

    coefficients: FloatArray
    n: int
    rel_rmse: float
    slope: FloatArray


def fit_section(
    u: ArrayLike,
    rho: ArrayLike,
    weights: ArrayLike | None = None,
    offset: ArrayLike | None = None,
    n_min: int = N_MIN,
    n_max: int = N_MAX,
    epsilon: float = 0.002,
    ridge: float = 1e-5,
) -> SectionFit:
    """Fit ``rho(u)`` with Eq. 3, choosing the number of harmonics ``n`` adaptively.

    ``n`` is the smallest value in ``[n_min, n_max]`` whose loss (relative RMSE, Eq. 4 with
    w1 = 1, the closure term being zero) is below ``epsilon``, or whose loss corrected for
    the degrees of freedom, ``rmse * sqrt(m / (m - p))``, is within 5 % of the best one
    (the noise floor: more harmonics would only fit noise).

    :param u: polar angles (radians), shape (M,).
    :param rho: radii (metres), shape (M,).
    :param weights: non-negative weights (M,), default 1.
    :param offset: optional signed distance along the skeleton (M,) (metres); if given,
        every coefficient also gets a linear trend in it (local-linear fit), which removes
        the bias of a thick slice on a tapering section.
    :param epsilon: loss threshold (relative RMSE, scale-free).
    :param ridge: weight of the roughness penalty ``sum_i i^4 (a_i^2 + b_i^2)`` against the
        weighted mean squared residual (both m^2, so the weight is scale-free); it keeps
        partial (gappy) sections well-posed.
    :raises SectionError: too few points or a non-positive mean radius.
    """
    u = np.asarray(u, dtype=np.float64).ravel()
    rho = np.asarray(rho, dtype=np.float64).ravel()
    if not 1 <= n_min <= n_max:
        raise GeometryError(f"need 1 <= n_min <= n_max, got n_min={n_min}, n_max={n_max}")
    if u.shape != rho.shape:
        raise SectionError(f"u and rho must have equal shapes, got {u.shape} and {rho.shape}")
    w = np.ones_like(u) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    n_params = (2 * n_min + 1) * (1 if offset is None else 2)
    if u.size < n_params + 2:
        raise SectionError(f"a section has {u.size} points; at least {n_params + 2} are needed")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(rho)) and np.all(w >= 0)):
        raise SectionError("section angles, radii and weights must be finite (weights >= 0)")
    w = w / w.sum()
    rms = float(np.sqrt(np.sum(w * rho**2)))
    if not rms > 0:
        raise SectionError(f"a section has non-positive radii (RMS radius {rms!r} m)")
    # One weighted Gram matrix of the n_max basis (and its linear trend) serves every n:
    # the candidate with n harmonics uses the sub-matrix of its columns.
    basis = fourier_basis(u, n_max)
    orders = np.concatenate([[0.0], np.arange(1, n_max + 1), np.arange(1, n_max + 1)])
    local_linear = offset is not None
    penalty = ridge * orders**4
    if local_linear:
        dt = np.asarray(offset, dtype=np.float64).ravel()
        design = np.hstack([basis, basis * dt[:, None]])
        # The trend columns scale with the slice thickness: penalise them in proportion.
        penalty = np.concatenate([penalty, penalty * float(np.sum(w * dt**2))])
    else:
        design = basis
    weighted = design * w[:, None]
    # einsum rather than BLAS: multithreaded OpenBLAS is 10-100x slower on these small
    # products when the cores are shared (measured on the 2-core CI machine).
    gram = np.einsum("ni,nj->ij", weighted, design)
    moment = np.einsum("ni,n->i", weighted, rho)
    rho_sq = float(np.sum(w * rho**2))
    width = 2 * n_max + 1
    fits: list[SectionFit] = []
    best: SectionFit | None = None
    for n in range(n_min, n_max + 1):
        cols = np.concatenate([np.arange(0, n + 1), np.arange(1 + n_max, 1 + n_max + n)])
        if local_linear:
            cols = np.concatenate([cols, cols + width])
        lhs = gram[np.ix_(cols, cols)] + np.diag(penalty[cols])
        rhs = moment[cols]
        try:
            solution = np.linalg.solve(lhs, rhs)
        except np.linalg.LinAlgError:
            solution = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
        mse = rho_sq - 2.0 * solution @ rhs + solution @ gram[np.ix_(cols, cols)] @ solution
        a0 = solution[0]
        if not a0 > 0:
            raise SectionError(f"a section has a non-positive mean radius a0 = {a0:.3g} m")
        rel_rmse = float(np.sqrt(max(mse, 0.0)) / a0)
        full = np.zeros(design.shape[1])
        full[cols] = solution
        slope = full[width:] if local_linear else np.zeros(width)
        fits.append(SectionFit(full[:width], n, rel_rmse, slope))
    # Compare the candidates by their degrees-of-freedom-corrected error, so that few, noisy
    # points (thin ends of an object) do not buy extra harmonics by fitting the noise.
    m_eff = 1.0 / np.sum(w**2)
    adjusted = [
        fit.rel_rmse * np.sqrt(m_eff / max(m_eff - n_params_of(fit.n, offset is not None), 1.0))
        for fit in fits
    ]
    floor = min(adjusted)
    for fit, loss in zip(fits, adjusted):
        if fit.rel_rmse < epsilon or loss <= 1.05 * floor:
            best = fit
            break
    assert best is not None  # the best-scoring fit always satisfies the floor test
    return best


def n_params_of(n: int, local_linear: bool) -> int:
    """Number of fitted parameters for ``n`` harmonics (doubled by a linear trend)."""
    return (2 * n + 1) * (2 if local_linear else 1)
