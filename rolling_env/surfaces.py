"""Fourier-series radius surfaces: the contract between geometry, kinematics and the envs.

A surface is described, as in the paper (Eq. 3 and 6), by a skeleton parameter
``v`` in (0, pi) (arc length ``t = alpha * v``, metres) and a polar angle ``u`` in the
cross-section, with the radius

    R(u, v) = a_0(v) + sum_{i=1..n} [a_i(v) sin(i u) + b_i(v) cos(i u)]     (metres).

The coefficient functions are stored as one C^2 piecewise cubic in ``v`` (the layout of
:class:`scipy.interpolate.PPoly`), so R and its derivatives are continuous in both ``u``
and ``v``. The coefficient vector is ordered ``[a_0, a_1..a_n, b_1..b_n]``.

Derivatives follow the *corrected* Eq. 5 (the printed one swaps the coefficients)::

    R_u  =  sum_i i   (a_i cos(i u) - b_i sin(i u))
    R_uu = -sum_i i^2 (a_i sin(i u) + b_i cos(i u))

:class:`FourierSurface` places the sections along a straight skeleton (the z axis), which
is exactly the paper's local chart ``f_g = [R cos u, R sin u, alpha v]``; the fitted
surface of :mod:`rolling_env.geometry` subclasses it and bends the skeleton.
Anything with ``radius(u, v, du=0)`` and ``alpha`` can drive the kinematics: that is the
:class:`SurfaceLike` protocol. Optional capabilities are protocols of their own, checked
explicitly (``isinstance(surface, HasCoefficientTables)``), never by comparing methods:

- :class:`HasRadiusDerivatives`: ``R, R_u, R_uu`` in one call (else three ``radius`` calls);
- :class:`HasVRange`: the valid ``v_range`` (else every ``v`` is valid);
- :class:`HasCoefficientTables`: the piecewise-cubic Fourier tables that the compiled
  kernels evaluate (``coefficient_tables()`` returns None to opt out, e.g. in a subclass
  that changes the radius);
- :class:`EmbeddedSurface`: the 3-D embedding ``X(u, v)`` (point and normal);
- :class:`HasEmbeddingDerivatives`: ``X`` and its first and second derivatives
  (:class:`EmbeddingDerivatives`), which the exact 3-D rolling model
  (:mod:`rolling_env.kinematics.exact`) needs beyond the local radius chart.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import GeometryError, SurfaceError

FloatArray = NDArray[np.float64]


class EmbeddingDerivatives(NamedTuple):
    """The 3-D surface point ``X(u, v)`` and its exact partial derivatives, each (..., 3).

    Units: ``x`` and every derivative are metres per radian^order (``u`` and ``v`` are both
    angles). ``x_u x x_v`` points out of the object.
    """

    x: FloatArray
    x_u: FloatArray
    x_v: FloatArray
    x_uu: FloatArray
    x_uv: FloatArray
    x_vv: FloatArray

    def normal(self) -> FloatArray:
        """Outward unit normal ``x_u x x_v / |x_u x x_v|``, shape (..., 3)."""
        n = np.cross(self.x_u, self.x_v)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def embed_sections(
    u: FloatArray,
    radius_jet: FloatArray,
    centre_jet: FloatArray,
    normal_jet: FloatArray,
    binormal_jet: FloatArray,
) -> EmbeddingDerivatives:
    """``X = C(v) + R(u, v) e(u, v)``, ``e = cos u N(v) + sin u B(v)``, and its derivatives.

    The one assembly of the embedding from its parts, for straight and bent skeletons.

    :param u: polar angle (radians), shape (...).
    :param radius_jet: (..., 6) ``[R, R_u, R_v, R_uu, R_uv, R_vv]`` (metres).
    :param centre_jet: (..., 3, 3) ``C, C_v, C_vv`` (metres per radian^k).
    :param normal_jet, binormal_jet: (..., 3, 3) ``N, N_v, N_vv`` and ``B, B_v, B_vv``.
    """
    cos_u, sin_u = np.cos(u)[..., None], np.sin(u)[..., None]
    r, r_u, r_v, r_uu, r_uv, r_vv = (radius_jet[..., k, None] for k in range(6))
    # e and e_u = de/du at the three v-orders; e_uu = -e.
    e = [cos_u * normal_jet[..., k, :] + sin_u * binormal_jet[..., k, :] for k in range(3)]
    e_u = [-sin_u * normal_jet[..., k, :] + cos_u * binormal_jet[..., k, :] for k in range(3)]
    return EmbeddingDerivatives(
        x=centre_jet[..., 0, :] + r * e[0],
        x_u=r_u * e[0] + r * e_u[0],
        x_v=centre_jet[..., 1, :] + r_v * e[0] + r * e[1],
        x_uu=(r_uu - r) * e[0] + 2.0 * r_u * e_u[0],
        x_uv=r_uv * e[0] + r_u * e[1] + r_v * e_u[0] + r * e_u[1],
        x_vv=centre_jet[..., 2, :] + r_vv * e[0] + 2.0 * r_v * e[1] + r * e[2],
    )


@runtime_checkable
class SurfaceLike(Protocol):
    """What the kinematics needs from an object surface (all lengths in metres).

    ``alpha`` is the skeleton arc length per radian of ``v``; ``radius(u, v, du)`` is
    ``R`` or its ``du``-th derivative in ``u`` at the section angle ``u`` and skeleton
    parameter ``v`` (radians), broadcasting like numpy.
    """

    @property
    def alpha(self) -> float: ...

    def radius(self, u: ArrayLike, v: ArrayLike, du: int = 0) -> FloatArray: ...


@runtime_checkable
class HasRadiusDerivatives(Protocol):
    """``R, R_u, R_uu`` at ``(u, v)`` in one call (metres)."""

    def radius_derivatives(
        self, u: ArrayLike, v: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]: ...


@runtime_checkable
class HasVRange(Protocol):
    """The ``(v_min, v_max)`` interval (radians) on which the surface is valid."""

    @property
    def v_range(self) -> tuple[float, float]: ...


@runtime_checkable
class HasCoefficientTables(Protocol):
    """The capability the compiled kernels need: the Fourier radius as tables.

    ``coefficient_tables()`` returns ``(breaks, table)``: breaks (K + 1,) and table
    (K, 4, 2n + 1) with ``table[k, m, j]`` multiplying ``(v - breaks[k]) ** (3 - m)`` for
    coefficient ``j`` (``[a_0, a_1..a_n, b_1..b_n]``) on interval ``k``, both C-contiguous
    float64; or None if the radius is not (or no longer, in a subclass) that series.
    """

    def coefficient_tables(self) -> tuple[FloatArray, FloatArray] | None: ...


@runtime_checkable
class EmbeddedSurface(Protocol):
    """The surface as a 3-D embedding ``X(u, v)`` (metres), for models beyond the local chart.

    ``point`` is ``X`` (..., 3) and ``normal`` the outward unit normal (..., 3). The
    derivatives the exact model needs are the separate capability
    :class:`HasEmbeddingDerivatives`.
    """

    def point(self, u: ArrayLike, v: ArrayLike) -> FloatArray: ...

    def normal(self, u: ArrayLike, v: ArrayLike) -> FloatArray: ...


@runtime_checkable
class HasEmbeddingDerivatives(Protocol):
    """The capability the exact 3-D model needs (:mod:`rolling_env.kinematics.exact`).

    ``embedding_derivatives(u, v)`` returns :class:`EmbeddingDerivatives` ``X, X_u, X_v,
    X_uu, X_uv, X_vv`` (each (..., 3), metres per radian^order, ``X_u x X_v`` outward): the
    first and second fundamental forms of ``X``. FourierSurface and FittedSurface have it.
    """

    @property
    def alpha(self) -> float: ...

    def embedding_derivatives(self, u: ArrayLike, v: ArrayLike) -> EmbeddingDerivatives: ...


@runtime_checkable
class RangedSurfaceLike(SurfaceLike, HasVRange, Protocol):
    """:class:`SurfaceLike` with the ``v_range`` it is valid on (planners that keep the
    contact inside it)."""


@runtime_checkable
class ExactSurfaceLike(SurfaceLike, HasEmbeddingDerivatives, Protocol):
    """What the exact 3-D model (:mod:`rolling_env.kinematics.exact`) uses: the radius chart
    (``radius``, ``alpha``, checked by its validation) and ``embedding_derivatives``.

    ``v_range`` stays optional (:class:`HasVRange`, checked where it is used).
    """


@runtime_checkable
class RangedExactSurfaceLike(ExactSurfaceLike, HasVRange, Protocol):
    """:class:`ExactSurfaceLike` with the ``v_range`` it is valid on (maps over the surface)."""


@runtime_checkable
class EmbeddedSurfaceLike(EmbeddedSurface, HasVRange, Protocol):
    """A 3-D embedding ``X(u, v)`` (``point``, ``normal``) with the ``v_range`` it is valid
    on: what meshes and plots sample."""


@runtime_checkable
class ScaledEmbeddedSurfaceLike(EmbeddedSurfaceLike, Protocol):
    """:class:`EmbeddedSurfaceLike` with ``alpha`` (metres of skeleton per radian of ``v``):
    what the geodesic graph samples (it sizes its rows from the skeleton length)."""

    @property
    def alpha(self) -> float: ...


class FourierSurface:
    """Radius surface R(u, v) with Fourier coefficients piecewise cubic in v.

    :param breaks: shape (K + 1,), strictly increasing v break points (radians) covering
        ``v_range``.
    :param coefficients: shape (4, K, 2n + 1); ``coefficients[m, k, j]`` multiplies
        ``(v - breaks[k]) ** (3 - m)`` for coefficient ``j`` on interval ``k``.
    :param alpha: metres of skeleton arc length per radian of v (``L_s / pi``).
    :param v_range: ``(v_min, v_max)``, the v interval on which the surface is valid.
    """

    def __init__(
        self,
        breaks: ArrayLike,
        coefficients: ArrayLike,
        alpha: float,
        v_range: tuple[float, float] = (0.0, np.pi),
    ) -> None:
        breaks = np.ascontiguousarray(breaks, dtype=np.float64)
        coefficients = np.ascontiguousarray(coefficients, dtype=np.float64)
        if breaks.ndim != 1 or breaks.size < 2 or np.any(np.diff(breaks) <= 0):
            raise GeometryError(
                f"breaks must be a strictly increasing 1-D array of >= 2 values, got {breaks!r}"
            )
        n_intervals = breaks.size - 1
        if (
            coefficients.ndim != 3
            or coefficients.shape[0] != 4
            or coefficients.shape[1] != n_intervals
            or coefficients.shape[2] % 2 != 1
        ):
            raise GeometryError(
                "coefficients must have shape (4, K, 2n + 1) with K = len(breaks) - 1 = "
                f"{n_intervals}, got {coefficients.shape}"
            )
        _require_finite(breaks, coefficients)
        if not (np.isfinite(alpha) and alpha > 0):
            raise GeometryError(f"alpha must be a positive length in metres, got {alpha!r}")
        v_min, v_max = (float(v) for v in v_range)
        if not (0.0 <= v_min < v_max <= np.pi):
            raise GeometryError(f"v_range must satisfy 0 <= v_min < v_max <= pi, got {v_range!r}")
        self.breaks: FloatArray = breaks
        self.coefficients: FloatArray = coefficients
        self.alpha: float = float(alpha)
        self.v_range: tuple[float, float] = (v_min, v_max)
        self.n_harmonics: int = (coefficients.shape[2] - 1) // 2
        self._orders = np.arange(1, self.n_harmonics + 1, dtype=np.float64)
        _require_positive_radius(self)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def extrusion(
        cls,
        a0: float,
        a: Sequence[float] = (),
        b: Sequence[float] = (),
        length: float = 1.0,
        v_range: tuple[float, float] = (0.0, np.pi),
    ) -> FourierSurface:
        """A prism of constant cross-section ``R(u) = a0 + sum a_i sin(iu) + b_i cos(iu)``.

        :param a0: mean radius (metres).
        :param a: sine coefficients a_1..a_n (metres).
        :param b: cosine coefficients b_1..b_n (metres), padded with zeros to ``len(a)``.
        :param length: skeleton length L_s (metres); ``alpha = length / pi``.
        """
        n = max(len(a), len(b))
        row = np.zeros(2 * n + 1)
        row[0] = a0
        row[1 : 1 + len(a)] = a
        row[1 + n : 1 + n + len(b)] = b
        coefficients = np.zeros((4, 1, 2 * n + 1))
        coefficients[3, 0] = row
        return cls([0.0, np.pi], coefficients, alpha=length / np.pi, v_range=v_range)

    @classmethod
    def cylinder(cls, radius: float, length: float = 1.0) -> FourierSurface:
        """A circular cylinder of ``radius`` and ``length`` (metres)."""
        return cls.extrusion(radius, length=length)

    # ------------------------------------------------------------------ evaluation
    def coefficient_tables(self) -> tuple[FloatArray, FloatArray] | None:
        """``(breaks, table)`` for the compiled kernels (see :class:`HasCoefficientTables`).

        A subclass that changes what :meth:`radius` returns must override this to return
        None (or its own tables): the compiled path evaluates these tables, not the method.
        """
        table = np.ascontiguousarray(np.transpose(self.coefficients, (1, 0, 2)))
        return self.breaks, table

    def fourier_coefficients(self, v: ArrayLike, dv: int = 0) -> FloatArray:
        """Coefficient vector ``[a_0, a_1..a_n, b_1..b_n]`` (or its v-derivative) at ``v``.

        :param v: skeleton parameter, any shape (...); clamped to the break range.
        :param dv: derivative order in v (0..3).
        :return: shape (..., 2n + 1).
        """
        v = np.asarray(v, dtype=np.float64)
        interval = np.clip(
            np.searchsorted(self.breaks, v, side="right") - 1, 0, self.breaks.size - 2
        )
        x = (v - self.breaks[interval])[..., None]
        c = self.coefficients[:, interval]  # (4, ..., 2n+1)
        if dv == 0:
            return ((c[0] * x + c[1]) * x + c[2]) * x + c[3]
        if dv == 1:
            return (3.0 * c[0] * x + 2.0 * c[1]) * x + c[2]
        if dv == 2:
            return 6.0 * c[0] * x + 2.0 * c[1]
        if dv == 3:
            return 6.0 * c[0] + 0.0 * x
        raise GeometryError(f"dv must be 0, 1, 2 or 3, got {dv!r}")

    def radius_derivatives(
        self, u: ArrayLike, v: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """R, R_u and R_uu at (u, v) with numpy broadcasting (metres).

        :param u: polar angle (radians), any shape broadcastable with ``v``.
        :param v: skeleton parameter (radians).
        """
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        coef = self.fourier_coefficients(v)
        return _fourier_series(u, coef, self.n_harmonics, self._orders)

    def radius(self, u: ArrayLike, v: ArrayLike, du: int = 0, dv: int = 0) -> FloatArray:
        """R(u, v) or a partial derivative ``d^(du+dv) R / du^du dv^dv`` (metres).

        :param u: polar angle (radians).
        :param v: skeleton parameter (radians).
        :param du: derivative order in u (0, 1 or 2).
        :param dv: derivative order in v (0..3).
        """
        if du not in (0, 1, 2):
            raise GeometryError(f"du must be 0, 1 or 2, got {du!r}")
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        coef = self.fourier_coefficients(v, dv=dv)
        return _fourier_series(u, coef, self.n_harmonics, self._orders)[du]

    def curvature(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Normal curvature of the cross-section, ``S2 / S1^(3/2)`` (1/metres).

        ``S1 = R^2 + R_u^2`` and ``S2 = R^2 - R R_uu + 2 R_u^2``; positive where convex.
        """
        r, r_u, r_uu = self.radius_derivatives(u, v)
        s1 = r * r + r_u * r_u
        return (r * r - r * r_uu + 2.0 * r_u * r_u) / s1**1.5

    def point(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """3-D surface point (metres) of shape (..., 3) on a straight skeleton along z."""
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        r = self.radius(u, v)
        return np.stack([r * np.cos(u), r * np.sin(u), self.alpha * v], axis=-1)

    def normal(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Outward unit normal ``f_u x f_v / |f_u x f_v|`` of shape (..., 3).

        Includes the ``R_v`` term, so it is the exact normal of :meth:`point` even where the
        section changes along v (where the paper's local frame of Eq. 7 is approximate).
        """
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        r, r_u, _ = self.radius_derivatives(u, v)
        r_v = self.radius(u, v, dv=1)
        cos_u, sin_u = np.cos(u), np.sin(u)
        n = np.stack(
            [
                self.alpha * (r_u * sin_u + r * cos_u),
                self.alpha * (r * sin_u - r_u * cos_u),
                -r * r_v,
            ],
            axis=-1,
        )
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def radius_jet(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """``[R, R_u, R_v, R_uu, R_uv, R_vv]`` at (u, v), shape (..., 6) (metres).

        :param u: polar angle (radians), broadcast with ``v``.
        :param v: skeleton parameter (radians).
        """
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        n, orders = self.n_harmonics, self._orders
        r, r_u, r_uu = _fourier_series(u, self.fourier_coefficients(v), n, orders)
        r_v, r_uv, _ = _fourier_series(u, self.fourier_coefficients(v, dv=1), n, orders)
        r_vv = _fourier_series(u, self.fourier_coefficients(v, dv=2), n, orders)[0]
        return np.stack([r, r_u, r_v, r_uu, r_uv, r_vv], axis=-1)

    def skeleton_jet(self, v: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Skeleton point ``C`` and section axes ``N`` (u = 0), ``B`` (u = pi/2) with their
        first two v-derivatives, each (..., 3, 3) (``[..., k, :]``: order k).

        The straight skeleton: ``C = (0, 0, alpha v)``, ``N = e_x``, ``B = e_y``.
        """
        v = np.asarray(v, np.float64)
        centre = np.zeros((*v.shape, 3, 3))
        centre[..., 0, 2] = self.alpha * v
        centre[..., 1, 2] = self.alpha
        normal = np.zeros((*v.shape, 3, 3))
        normal[..., 0, 0] = 1.0
        binormal = np.zeros((*v.shape, 3, 3))
        binormal[..., 0, 1] = 1.0
        return centre, normal, binormal

    def embedding_derivatives(self, u: ArrayLike, v: ArrayLike) -> EmbeddingDerivatives:
        """:meth:`point` and its exact first and second partial derivatives at (u, v).

        Analytic (from the spline coefficients and, on a bent skeleton, the frame
        equations), no finite differences. Shapes (..., 3); see :class:`EmbeddingDerivatives`.
        """
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        return embed_sections(u, self.radius_jet(u, v), *self.skeleton_jet(v))

    def skeleton_tables(self) -> tuple[FloatArray, FloatArray]:
        """Skeleton point and normal-spline coefficients in v, for compiled kernels.

        :return: ``breaks`` (J + 1,) (radians of v) and ``table`` (J, 4, 6): per interval the
            cubic coefficients (highest power first, like the Fourier table) of ``C(v)``
            (columns 0-2, metres) and of the un-normalised section normal ``m(v)`` (3-5);
            the kernel builds ``T = C_v/|C_v|``, ``N = m - (m . T) T`` normalised and
            ``B = T x N`` from them. Straight skeleton: one interval over [0, pi].
        """
        table = np.zeros((1, 4, 6))
        table[0, 2, 2] = self.alpha  # C = (0, 0, alpha v) on [0, pi]
        table[0, 3, 3] = 1.0  # m = e_x
        return np.array([0.0, np.pi]), table

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(n_harmonics={self.n_harmonics}, "
            f"intervals={self.breaks.size - 1}, alpha={self.alpha:.6g} m, "
            f"v_range=({self.v_range[0]:.4f}, {self.v_range[1]:.4f}))"
        )


def _fourier_series(
    u: FloatArray, coef: FloatArray, n: int, orders: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """R, R_u, R_uu from coefficients ``coef`` (..., 2n+1) at angles ``u`` (...)."""
    a0 = coef[..., 0]
    if n == 0:
        zero = np.zeros_like(a0)
        return a0, zero, zero.copy()
    a = coef[..., 1 : 1 + n]
    b = coef[..., 1 + n :]
    phase = u[..., None] * orders
    sin_iu, cos_iu = np.sin(phase), np.cos(phase)
    r = a0 + np.sum(a * sin_iu + b * cos_iu, axis=-1)
    r_u = np.sum(orders * (a * cos_iu - b * sin_iu), axis=-1)
    r_uu = -np.sum(orders**2 * (a * sin_iu + b * cos_iu), axis=-1)
    return r, r_u, r_uu


# ---------------------------------------------------------------------- validation
RADIUS_CHECK_MIN_V = 257
"""Fewest v samples of the construction-time radius check (at least 8 per cubic interval)."""
RADIUS_CHECK_MIN_U = 64
"""Fewest u samples of the radius check (at least 8 per harmonic order)."""


def _require_finite(breaks: FloatArray, coefficients: FloatArray) -> None:
    """Raise :class:`SurfaceError` naming the first non-finite break or coefficient."""
    for name, values in (("breaks", breaks), ("coefficients", coefficients)):
        bad = np.argwhere(~np.isfinite(values))
        if bad.size:
            index = tuple(int(i) for i in bad[0])
            raise SurfaceError(
                f"{name} must be finite, got {name}[{', '.join(map(str, index))}] = "
                f"{float(values[index])} ({bad.shape[0]} non-finite value(s))"
            )


def radius_check_grid(surface: FourierSurface) -> tuple[FloatArray, FloatArray]:
    """The (u, v) sample grid on which construction checks ``R > 0``.

    ``v`` spans ``v_range`` with at least 8 samples per cubic interval plus the break points
    inside it; ``u`` spans [-pi, pi) with at least 8 samples per harmonic order, so a
    section's dip between samples is far narrower than its own features.

    :return: ``u`` (n_u,) and ``v`` (n_v,) in radians.
    """
    v_min, v_max = surface.v_range
    n_intervals = surface.breaks.size - 1
    v = np.linspace(v_min, v_max, max(RADIUS_CHECK_MIN_V, 8 * n_intervals + 1))
    inside = surface.breaks[(surface.breaks > v_min) & (surface.breaks < v_max)]
    v = np.union1d(v, inside)
    n_u = max(RADIUS_CHECK_MIN_U, 8 * surface.n_harmonics)
    return np.linspace(-np.pi, np.pi, n_u, endpoint=False), v


def radius_extremes(surface: FourierSurface) -> tuple[float, float, float, float]:
    """Smallest and largest ``R`` on :func:`radius_check_grid`, and where the smallest is.

    One matrix product ``(n_v x (2n + 1)) @ ((2n + 1) x n_u)`` of the coefficient table with
    the ``[1, sin(i u), cos(i u)]`` basis (the series of :func:`_fourier_series`): well under
    a millisecond for a fitted surface, so it can run at every construction.

    :return: ``(r_min, r_max, u_min, v_min)``: metres, metres, and the (u, v) of ``r_min``
        in radians.
    """
    u, v = radius_check_grid(surface)
    phase = np.outer(surface._orders, u)  # (n, n_u)
    basis = np.concatenate([np.ones((1, u.size)), np.sin(phase), np.cos(phase)])
    radius = surface.fourier_coefficients(v) @ basis  # (n_v, n_u), metres
    i, j = np.unravel_index(int(np.argmin(radius)), radius.shape)
    return float(radius[i, j]), float(np.max(radius)), float(u[j]), float(v[i])


def _require_positive_radius(surface: FourierSurface) -> None:
    """Raise :class:`SurfaceError` unless ``R(u, v) > 0`` on :func:`radius_check_grid`.

    A zero or negative radius inside ``v_range`` leaves the contact frame undefined (NaN
    normals and kinematics), so such a surface is refused where it is built.
    """
    r_min, r_max, u_min, v_min = radius_extremes(surface)
    if r_min > 0.0:
        return
    if r_max > 0.0:
        problem = f"the section radius crosses zero (from {r_max:.6g} m to {r_min:.6g} m)"
    else:
        problem = f"the section radius is not positive (largest {r_max:.6g} m)"
    u, v = radius_check_grid(surface)
    raise SurfaceError(
        f"{problem}: R = {r_min:.6g} m at u = {u_min:.4f} rad, v = {v_min:.4f} rad "
        f"(checked on a {v.size} x {u.size} (v, u) grid over v_range "
        f"[{surface.v_range[0]:.4f}, {surface.v_range[1]:.4f}]); the radius must be positive "
        "over v_range"
    )
