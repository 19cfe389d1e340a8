"""A smooth radius ``r(a, b)`` for a radial cap chart: a penalised tensor cubic B-spline.

The cap of a tube end is a :class:`~rolling_env.atlas.radial.RadialChart`
``X = c + r(a, b) d(a, b)`` in gnomonic coordinates ``(a, b)``. :class:`SplineRadius` is
its :class:`~rolling_env.atlas.radial.RadialFunction`: a tensor product of uniform cubic
B-splines of the azimuthal-equidistant coordinates ``q = (a, b) atan(rho) / rho`` (``|q|``
the angle from the axis, so the knots resolve every direction alike) on ``[-A, A]^2``,

    r(a, b) = sum_ij C_ij B_i(q_1) B_j(q_2),

C^2 everywhere (a polynomial continuation outside the square), so the first and second
derivatives of :meth:`SplineRadius.jet` are exact: each basis is a cubic of the local cell
coordinate. :func:`fit_spline_radius` fits ``C`` to scattered ``(a, b, r)`` by penalised
least squares (a P-spline: the data term plus ``lambda`` times the discrete thin-plate
energy ``int r_aa^2 + 2 r_ab^2 + r_bb^2``), with ``lambda`` chosen by held-out validation
from a short geometric ladder. The penalty bridges holes of the scan (its minimiser is
linear in ``(a, b)`` there) and averages sensor noise.

Why this basis (measured in ``benchmarks/bench_caps.py``, the cap-basis table): a global
ridge polynomial of the same size is 2-3 times worse around the sharp rim of a flat lid
(0.72-0.78 mm p95 against 0.28-0.36 mm; its error spreads over the whole cap) and fails
on a tip (45 mm p95); FITPACK's ``SmoothBivariateSpline`` chooses its own knots: as good
on smooth ends but it gives up on every lid (``ier`` > 10, 1-8 mm mean error). A P-spline
has local support (a rim perturbs only the cells it crosses), a sparse normal matrix and
one smoothing knob.

Units: ``a``, ``b`` dimensionless, ``r`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import splu

from rolling_env.errors import GeometryError

FloatArray = NDArray[np.float64]

LAMBDA_LADDER = (1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)
"""Relative smoothing weights tried by :func:`fit_spline_radius` (times the data term's
size): clean scans choose 1e-7 to 1e-6, 1 mm noise 1e-5; the search starts at
:data:`LADDER_START`."""

LADDER_START = 3
HOLDOUT_FRACTION = 0.15


def _cell(x: FloatArray, lo: float, h: float, n: int) -> tuple[NDArray[np.intp], FloatArray]:
    """Cell index (first of the 4 active bases) and local coordinate of ``x``."""
    s = (x - lo) / h
    m = np.clip(np.floor(s), 0, n - 4).astype(np.intp)
    return m, s - m


def _bases(u: FloatArray, h: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The 4 active uniform cubic B-splines and their first two derivatives, each (..., 4)."""
    v = 1.0 - u
    b = np.stack([v**3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3], -1)
    d1 = np.stack([-3 * v**2, 9 * u**2 - 12 * u, -9 * u**2 + 6 * u + 3, 3 * u**2], -1)
    d2 = np.stack([6 * v, 18 * u - 12, -18 * u + 6, 6 * u], -1)
    return b / 6.0, d1 / (6.0 * h), d2 / (6.0 * h * h)


def angular_coordinates(a: FloatArray, b: FloatArray) -> FloatArray:
    """Azimuthal-equidistant coordinates ``q = (a, b) atan(rho) / rho`` (rho = |(a, b)|),
    shape (..., 2): ``|q|`` is the angle from the axis (radians), so uniform knots in ``q``
    resolve every direction alike (gnomonic knots would be coarse near the axis)."""
    rho = np.hypot(a, b)
    f = _warp(rho)[0]
    return np.stack([a * f, b * f], axis=-1)


def _warp(rho: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``f = atan(rho) / rho``, ``g = f' / rho`` and ``h = g' / rho`` (each (...)).

    Closed forms above 0.05, Taylor series below (the closed forms cancel there).
    """
    rho = np.asarray(rho, dtype=float)
    small = rho < 0.05
    x = np.where(small, 0.1, rho)  # the closed forms are evaluated away from 0 only
    x2, at = x * x, np.arctan(x)
    f = at / x
    g = 1.0 / (x2 * (1.0 + x2)) - at / (x2 * x)
    h = (-3.0 / (x2 * x * (1.0 + x2)) - 2.0 / (x * (1.0 + x2) ** 2) + 3.0 * at / (x2 * x2)) / x
    p = rho * rho
    fs = 1.0 - p / 3.0 + p * p / 5.0 - p**3 / 7.0
    gs = -2.0 / 3.0 + 4.0 * p / 5.0 - 6.0 * p * p / 7.0 + 8.0 * p**3 / 9.0
    hs = 8.0 / 5.0 - 24.0 * p / 7.0 + 48.0 * p * p / 9.0 - 80.0 * p**3 / 11.0
    return np.where(small, fs, f), np.where(small, gs, g), np.where(small, hs, h)


@dataclass(frozen=True)
class SplineRadius:
    """``r(a, b) = S(q(a, b))``: a tensor cubic B-spline ``S`` of the angular coordinates
    ``q`` (:func:`angular_coordinates`) on the square ``[-A, A]^2`` (see the module
    docstring); its derivatives in ``(a, b)`` follow by the chain rule through ``q``.

    :param half_width: ``A``, radians (the largest angle from the axis fitted).
    :param coefficients: ``C``, shape (K, K), metres; ``K >= 4``.
    """

    half_width: float
    coefficients: FloatArray

    @property
    def n(self) -> int:
        """Bases per axis ``K``."""
        return int(self.coefficients.shape[0])

    @property
    def spacing(self) -> float:
        """Knot spacing ``h = 2 A / (K - 3)`` (radians)."""
        return 2.0 * self.half_width / (self.n - 3)

    def spline_jet(self, q1: FloatArray, q2: FloatArray) -> tuple[FloatArray, ...]:
        """``S, S_1, S_2, S_11, S_12, S_22`` at broadcast ``q1``, ``q2`` (each (...))."""
        q1, q2 = np.broadcast_arrays(np.asarray(q1, dtype=float), np.asarray(q2, dtype=float))
        shape = q1.shape
        h, n, lo = self.spacing, self.n, -self.half_width
        m1, u1 = _cell(q1.ravel(), lo, h, n)
        m2, u2 = _cell(q2.ravel(), lo, h, n)
        b1, d1, dd1 = _bases(u1, h)
        b2, d2, dd2 = _bases(u2, h)
        offsets = np.arange(4)
        patch = self.coefficients[
            (m1[:, None] + offsets)[:, :, None], (m2[:, None] + offsets)[:, None, :]
        ]  # (N, 4, 4)

        def contract(x: FloatArray, y: FloatArray) -> FloatArray:
            return np.einsum("ni,nij,nj->n", x, patch, y).reshape(shape)

        return (
            contract(b1, b2),
            contract(d1, b2),
            contract(b1, d2),
            contract(dd1, b2),
            contract(d1, d2),
            contract(b1, dd2),
        )

    def jet(
        self, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``r, r_a, r_b, r_aa, r_ab, r_bb`` at broadcast ``a``, ``b`` (each (...)), metres.

        With ``q_i = f x_i`` (``x = (a, b)``): ``dq_i/dx_j = f d_ij + g x_i x_j`` and
        ``d2q_i/dx_j dx_k = g (d_ij x_k + d_ik x_j + d_jk x_i) + h x_i x_j x_k``
        (:func:`_warp`), so ``r_j = S_i dq_i/dx_j`` and
        ``r_jk = S_il dq_i/dx_j dq_l/dx_k + S_i d2q_i/dx_j dx_k``.
        """
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        f, g, h = _warp(np.hypot(a, b))
        s, s1, s2, s11, s12, s22 = self.spline_jet(a * f, b * f)
        # Jacobian J[i][j] = dq_i / dx_j (symmetric).
        j11, j12, j22 = f + g * a * a, g * a * b, f + g * b * b
        r_a = s1 * j11 + s2 * j12
        r_b = s1 * j12 + s2 * j22
        # Second derivatives of q: q1 = f a, q2 = f b.
        q1_aa = g * 3.0 * a + h * a**3
        q1_ab = g * b + h * a * a * b
        q1_bb = g * a + h * a * b * b
        q2_aa = g * b + h * a * a * b
        q2_ab = g * a + h * a * b * b
        q2_bb = g * 3.0 * b + h * b**3

        def hess(j_first: tuple[FloatArray, FloatArray], j_second: tuple[FloatArray, FloatArray]):
            (x1, x2), (y1, y2) = j_first, j_second  # dq/dx_j and dq/dx_k
            return s11 * x1 * y1 + s12 * (x1 * y2 + x2 * y1) + s22 * x2 * y2

        col_a, col_b = (j11, j12), (j12, j22)
        r_aa = hess(col_a, col_a) + s1 * q1_aa + s2 * q2_aa
        r_ab = hess(col_a, col_b) + s1 * q1_ab + s2 * q2_ab
        r_bb = hess(col_b, col_b) + s1 * q1_bb + s2 * q2_bb
        return s, r_a, r_b, r_aa, r_ab, r_bb


def design_matrix(a: FloatArray, b: FloatArray, half_width: float, n: int) -> sp.csr_matrix:
    """Sparse (N, K^2) matrix of the tensor bases at the points (16 non-zeros per row)."""
    h = 2.0 * half_width / (n - 3)
    ma, ua = _cell(a, -half_width, h, n)
    mb, ub = _cell(b, -half_width, h, n)
    ba, bb = _bases(ua, h)[0], _bases(ub, h)[0]
    offsets = np.arange(4)
    cols = ((ma[:, None] + offsets)[:, :, None] * n + (mb[:, None] + offsets)[:, None, :]).reshape(
        a.size, 16
    )
    values = (ba[:, :, None] * bb[:, None, :]).reshape(a.size, 16)
    rows = np.repeat(np.arange(a.size), 16)
    return sp.csr_matrix((values.ravel(), (rows, cols.ravel())), shape=(a.size, n * n))


def thin_plate_penalty(n: int, h: float) -> sp.csr_matrix:
    """Discrete ``int r_aa^2 + 2 r_ab^2 + r_bb^2 da db`` on the coefficients, (K^2, K^2)."""
    eye = sp.identity(n, format="csr")
    d1 = sp.diags([-1.0, 1.0], [0, 1], shape=(n - 1, n)) / h
    d2 = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n)) / h**2
    p2, p1 = (d2.T @ d2).tocsr(), (d1.T @ d1).tocsr()
    return ((sp.kron(p2, eye) + sp.kron(eye, p2) + 2.0 * sp.kron(p1, p1)) * h * h).tocsr()


def _solve(
    normal: sp.csr_matrix, rhs: FloatArray, penalty: sp.csr_matrix, lam: float
) -> FloatArray:
    matrix = (normal + lam * penalty + 1e-12 * sp.identity(normal.shape[0])).tocsc()
    # Minimum degree on A + A^T suits the symmetric matrix (0.12 s at K = 60 against 0.16 s
    # for the default COLAMD ordering).
    lu = splu(matrix, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
    return np.asarray(lu.solve(rhs))


def fit_spline_radius(
    a: FloatArray,
    b: FloatArray,
    r: FloatArray,
    half_width: float,
    n: int,
    weights: FloatArray | None = None,
    lam: float | None = None,
    seed: int = 0,
    smoothest_within_error: bool = False,
) -> tuple[SplineRadius, float]:
    """Penalised least-squares :class:`SplineRadius` through scattered ``(a, b, r)``.

    :param a, b: gnomonic coordinates (N,); ``r`` the radii (N,), metres.
    :param half_width: ``A`` of the square of angular coordinates (radians); ``n`` bases
        per axis (``K``, 4..200).
    :param weights: per-point weights (N,), default 1.
    :param lam: relative smoothing weight; None chooses it from :data:`LAMBDA_LADDER` by
        the error on a held-out :data:`HOLDOUT_FRACTION` of the points (a descent from
        the ladder's middle).
    :param smoothest_within_error: with ``lam`` None, then take the largest weight of the
        ladder whose held-out error is within one standard error of the smallest (the
        "one standard error" rule: as good a fit within its own uncertainty, and the
        smoothest such). The smallest error alone weighs the radius only; its second
        derivatives, the surface's curvature, can carry noise that costs nothing in
        distance (on the carrot's thin end: dents of -27,000 1/m; :mod:`.fitted_atlas`).
    :return: the spline and the relative ``lambda`` used.
    :raises GeometryError: too few points, non-finite data or a bad size.
    """
    a, b, r = (np.asarray(x, dtype=float).ravel() for x in (a, b, r))
    if not 4 <= n <= 200:
        raise GeometryError(f"the cap spline needs 4..200 bases per axis, got {n}")
    if a.size < 16 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise GeometryError(f"the cap spline needs >= 16 finite points, got {a.size}")
    if not np.all(np.isfinite(r)):
        raise GeometryError("the cap radii are not finite")
    w = np.ones_like(r) if weights is None else np.asarray(weights, dtype=float).ravel()
    q = angular_coordinates(a, b)
    design = design_matrix(q[:, 0], q[:, 1], half_width, n)
    penalty = thin_plate_penalty(n, 2.0 * half_width / (n - 3))
    scale = float(np.sum(w)) / max(a.size, 1)  # the data term's diagonal is ~ sum(w) / K^2

    def normal_of(mask: NDArray[np.bool_]) -> tuple[sp.csr_matrix, FloatArray]:
        weighted = design[mask].multiply(w[mask][:, None]).tocsr()
        return (design[mask].T @ weighted).tocsr(), design[mask].T @ (w[mask] * r[mask])

    if lam is None:
        rng = np.random.default_rng(seed)
        held = rng.random(a.size) < HOLDOUT_FRACTION
        normal, rhs = normal_of(~held)
        cache: dict[int, FloatArray] = {}

        def held_errors(i: int) -> FloatArray:
            if i not in cache:
                c = _solve(normal, rhs, penalty, LAMBDA_LADDER[i] * scale * a.size)
                cache[i] = w[held] * (design[held] @ c - r[held]) ** 2
            return cache[i]

        def held_error(i: int) -> float:
            return float(np.mean(held_errors(i)))

        # Walk down the ladder from its middle while the held-out error falls (it is
        # unimodal in lambda in practice): 3-4 solves instead of the whole ladder.
        i = LADDER_START
        step = -1 if held_error(i - 1) < held_error(i) else 1
        while 0 <= i + step < len(LAMBDA_LADDER) and held_error(i + step) < held_error(i):
            i += step
        if smoothest_within_error:
            errors = held_errors(i)
            limit = held_error(i) + float(np.std(errors)) / np.sqrt(max(errors.size, 1))
            while i + 1 < len(LAMBDA_LADDER) and held_error(i + 1) <= limit:
                i += 1
        lam = LAMBDA_LADDER[i]
    normal, rhs = normal_of(np.ones(a.size, dtype=bool))
    c = _solve(normal, rhs, penalty, lam * scale * a.size)
    if not np.all(np.isfinite(c)):
        raise GeometryError("the cap spline's coefficients are not finite")
    return SplineRadius(float(half_width), c.reshape(n, n)), float(lam)
