"""Cubic smoothing splines with per-column generalised cross-validation (Reinsch form).

For knots ``x`` (K,) and data ``y`` (K, ...), the natural cubic smoothing spline minimising
``sum (y_i - g(x_i))^2 + lam * int g''^2`` takes the values ``g = (I + lam * Omega)^-1 y``
at the knots, with ``Omega = Q R^-1 Q^T`` (Green & Silverman 1994, Sec. 2.3), and is the
natural cubic interpolant of those values. Among near-optimal GCV scores (within 2 %) the
smoothest ``lam`` is taken, which avoids the interpolating solutions a flat GCV curve
otherwise gives. One eigen-decomposition of ``Omega`` gives the
GCV score ``K |(I - H) y|^2 / (K - tr H)^2`` of every ``lam`` and every column at once, so
each column gets its own GCV-optimal smoothing at negligible cost.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from rolling_env.errors import GeometryError

FloatArray = NDArray[np.float64]


def _penalty(x: FloatArray) -> FloatArray:
    """The roughness matrix ``Omega`` (K, K) of natural cubic splines on knots ``x``."""
    h = np.diff(x)
    k = x.size
    q = np.zeros((k, k - 2))
    idx = np.arange(k - 2)
    q[idx, idx] = 1.0 / h[:-1]
    q[idx + 1, idx] = -1.0 / h[:-1] - 1.0 / h[1:]
    q[idx + 2, idx] = 1.0 / h[1:]
    r = np.diag((h[:-1] + h[1:]) / 3.0) + np.diag(h[1:-1] / 6.0, 1) + np.diag(h[1:-1] / 6.0, -1)
    return q @ np.linalg.solve(r, q.T)


def smooth_values(
    x: ArrayLike, y: ArrayLike, lam: float | None = None, gamma: float = 2.0
) -> FloatArray:
    """Smoothing-spline values at the knots, GCV-chosen ``lam`` per column if ``lam`` is None.

    :param x: strictly increasing knots (K,), K >= 4.
    :param y: data (K,) or (K, M).
    :param lam: smoothing parameter in units of ``(x range)^3`` (scale-free); None: GCV.
    :param gamma: GCV degrees-of-freedom inflation, score ``K RSS / (K - gamma tr H)^2``;
        gamma > 1 counters GCV's undersmoothing of correlated errors (the slices' windows
        overlap, so neighbouring values share points).
    :return: smoothed values, same shape as ``y``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 1 or x.size < 4 or np.any(np.diff(x) <= 0):
        raise GeometryError(f"smoothing needs >= 4 strictly increasing knots, got {x.size}")
    column = y.ndim == 1
    data = y[:, None] if column else y.reshape(x.size, -1)
    span = x[-1] - x[0]
    # Work on knots scaled to [0, 1], so lam and its search grid are scale-free.
    eigenvalues, vectors = np.linalg.eigh(_penalty((x - x[0]) / span))
    eigenvalues = np.clip(eigenvalues, 0.0, None)
    projected = vectors.T @ data  # (K, M)
    if lam is None:
        grid = np.logspace(-10, 2, 121)
        shrink = grid[:, None] * eigenvalues[None, :] / (1.0 + grid[:, None] * eigenvalues[None, :])
        residual = np.einsum("lk,km->lm", shrink**2, projected**2)  # |(I - H) y|^2
        dof = np.clip(x.size - gamma * np.sum(1.0 - shrink, axis=1), 1e-3, None)  # K - g tr H
        score = x.size * residual / dof[:, None] ** 2
        # GCV curves are often flat (nearly noise-free or nearly linear data): take the
        # smoothest lam whose score is within 2 % of the minimum, not the first minimiser.
        near_best = score <= 1.02 * np.min(score, axis=0, keepdims=True)
        best = grid[grid.size - 1 - np.argmax(near_best[::-1], axis=0)]  # (M,)
    else:
        if not lam >= 0:
            raise GeometryError(f"lam must be >= 0, got {lam!r}")
        best = np.full(data.shape[1], float(lam))
    smoothed = vectors @ (projected / (1.0 + best[None, :] * eigenvalues[:, None]))
    return smoothed[:, 0] if column else smoothed.reshape(y.shape)


def smoothing_spline(
    x: ArrayLike, y: ArrayLike, lam: float | None = None, gamma: float = 2.0
) -> CubicSpline:
    """The natural cubic smoothing spline (a :class:`~scipy.interpolate.CubicSpline`)."""
    x = np.asarray(x, dtype=np.float64)
    return CubicSpline(x, smooth_values(x, y, lam, gamma), bc_type="natural", axis=0)
