"""The paper's tube chart ``X(u, v) = C(v) + R(u, v) e(u, v)`` as a chart of an atlas.

:class:`TubeChart` wraps an existing tube surface (a
:class:`~rolling_env.surfaces.FourierSurface`, a fitted surface, or an analytic tube of
:mod:`rolling_env.atlas.analytic`) through the protocols of :mod:`rolling_env.surfaces`:
``embedding_derivatives`` and, optionally, ``v_range``. Its coordinates are ``(a, b) = (u,
v)`` (radians): ``u`` is periodic, ``v`` runs along the skeleton and is either

- open: the chart is trusted on a sub-interval ``[v_lo, v_hi]`` of the surface's
  ``v_range`` (away from the ends, where the tube degenerates: a pole, a tip, a lid), and
  :meth:`TubeChart.margin` is the arc length on the surface along the ``v`` line to the
  nearer trusted end (negative beyond it); or
- periodic (a closed skeleton loop: a torus, a ring, a handle): the period is the length of
  ``v_range`` and the whole chart is trusted (margin ``+inf``).

The inverse is the closest point of the surface: Newton's method on ``|X(u, v) - p|^2``
with the exact second derivatives, started from the nearest node of a grid over the
domain (or from a given guess). On the surface it is exact to rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import SurfaceError
from rolling_env.surfaces import EmbeddingDerivatives, HasEmbeddingDerivatives, HasVRange

FloatArray = NDArray[np.float64]

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)
NEWTON_ITERATIONS = 40
"""Most Newton steps of the inverse (it converges quadratically from the grid guess)."""
NEWTON_TOL = 1e-13
"""Newton stops once every step is below this (radians); the next would be ~1e-26."""


def wrap_pi(angle: FloatArray) -> FloatArray:
    """Angles wrapped to [-pi, pi)."""
    return np.mod(angle + math.pi, 2.0 * math.pi) - math.pi


class TubeChart:
    """A tube surface as a chart of an atlas (see the module docstring).

    :param surface: a :class:`~rolling_env.surfaces.HasEmbeddingDerivatives` tube with
        ``X_u x X_v`` outward; its ``v_range`` (:class:`~rolling_env.surfaces.HasVRange`)
        is the chart's domain in ``v``.
    :param trusted: ``(v_lo, v_hi)`` within the domain, where the chart is trusted (radians);
        by default the whole domain. Not allowed with ``periodic_v``.
    :param periodic_v: the skeleton is a closed loop: ``v`` is periodic with the period
        ``v_max - v_min`` of ``v_range``.
    :param name: the chart's label in its atlas.
    :param grid: ``(n_u, n_v)`` nodes of the grid the inverse starts from.
    :raises SurfaceError: no ``embedding_derivatives``, a bad or missing ``v_range``, or a
        ``trusted`` interval outside it.
    """

    def __init__(
        self,
        surface: HasEmbeddingDerivatives,
        trusted: tuple[float, float] | None = None,
        periodic_v: bool = False,
        name: str = "tube",
        grid: tuple[int, int] = (48, 48),
    ) -> None:
        if not callable(getattr(surface, "embedding_derivatives", None)):
            raise SurfaceError(
                f"a TubeChart needs surface.embedding_derivatives(u, v), got {type(surface)!r}"
            )
        if not isinstance(surface, HasVRange):
            raise SurfaceError(f"a TubeChart needs surface.v_range, got {type(surface)!r}")
        v_min, v_max = (float(v) for v in surface.v_range)
        if not (math.isfinite(v_min) and math.isfinite(v_max) and v_min < v_max):
            raise SurfaceError(
                f"surface.v_range must be finite and increasing, got {surface.v_range!r}"
            )
        if periodic_v and trusted is not None:
            raise SurfaceError(
                f"a periodic TubeChart is trusted everywhere, got trusted={trusted!r}"
            )
        lo, hi = (v_min, v_max) if trusted is None else (float(t) for t in trusted)
        if not (v_min <= lo < hi <= v_max):
            raise SurfaceError(
                f"trusted must satisfy v_min <= v_lo < v_hi <= v_max = ({v_min}, {v_max}), "
                f"got {trusted!r}"
            )
        n_u, n_v = (int(n) for n in grid)
        if n_u < 4 or n_v < 2:
            raise SurfaceError(f"grid must have n_u >= 4 and n_v >= 2 nodes, got {grid!r}")
        self.surface = surface
        self.domain = (v_min, v_max)
        self.trusted = (lo, hi)
        self.periodic_v = bool(periodic_v)
        self._name = name
        u = np.linspace(-math.pi, math.pi, n_u, endpoint=False)
        v = np.linspace(v_min, v_max, n_v, endpoint=not self.periodic_v)
        self._grid_u, self._grid_v = (g.ravel() for g in np.meshgrid(u, v, indexing="ij"))
        self._grid_x = surface.embedding_derivatives(self._grid_u, self._grid_v).x

    @property
    def name(self) -> str:
        return self._name

    def wrap(self, a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Canonical coordinates: ``u`` in [-pi, pi), a periodic ``v`` in
        ``[v_min, v_max)`` (an open ``v`` unchanged)."""
        u = wrap_pi(np.asarray(a, dtype=float))
        v = np.asarray(b, dtype=float)
        if self.periodic_v:
            v_min, v_max = self.domain
            v = v_min + np.mod(v - v_min, v_max - v_min)
        return u, v

    def embedding_derivatives(self, a: ArrayLike, b: ArrayLike) -> EmbeddingDerivatives:
        """``X, X_u, X_v, X_uu, X_uv, X_vv`` of the surface at ``(u, v) = (a, b)``, (..., 3)."""
        return self.surface.embedding_derivatives(a, b)

    def _arc(self, u: FloatArray, v0: FloatArray, v1: FloatArray) -> FloatArray:
        """Signed arc length along the ``v`` line at ``u`` from ``v0`` to ``v1`` (metres)."""
        half = 0.5 * (v1 - v0)
        nodes = (0.5 * (v0 + v1))[..., None] + half[..., None] * _GAUSS_NODES
        speed = np.linalg.norm(self.surface.embedding_derivatives(u[..., None], nodes).x_v, axis=-1)
        return half * (speed @ _GAUSS_WEIGHTS)

    def margin(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """Arc length along the ``v`` line to the nearer trusted end, (...), metres.

        Positive inside ``trusted``, negative beyond it (8-point Gauss-Legendre of
        ``|X_v|``); ``-inf`` outside the domain or for non-finite coordinates, ``+inf``
        everywhere for a periodic ``v``.
        """
        u, v = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        finite = np.isfinite(u) & np.isfinite(v)
        if self.periodic_v:
            return np.where(finite, np.inf, -np.inf)
        v_min, v_max = self.domain
        inside = finite & (v >= v_min) & (v <= v_max)
        u_safe, v_safe = np.where(inside, u, 0.0), np.where(inside, v, 0.5 * (v_min + v_max))
        lo, hi = self.trusted
        to_lo = self._arc(u_safe, np.full_like(v_safe, lo), v_safe)
        to_hi = self._arc(u_safe, v_safe, np.full_like(v_safe, hi))
        return np.where(inside, np.minimum(to_lo, to_hi), -np.inf)

    def inverse(
        self, points: ArrayLike, guess: tuple[ArrayLike, ArrayLike] | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """``(u, v)`` of the closest surface points to ``points`` (..., 3), radians.

        Newton's method on ``|X(u, v) - p|^2`` from the nearest grid node (or ``guess``),
        steps limited to 0.5 rad, an open ``v`` kept in the domain (a point beyond an end
        maps to the closest point on the end's section). Exact to rounding for points on
        the surface; the caller checks ``X(inverse(p))`` against ``p`` where it matters.
        Returns canonical coordinates (:meth:`wrap`).

        :raises SurfaceError: non-finite points.
        """
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (3,) or not np.all(np.isfinite(p)):
            raise SurfaceError(f"points must be finite (..., 3) arrays, got shape {p.shape}")
        flat = p.reshape(-1, 3)
        if guess is None:
            distance = np.linalg.norm(flat[:, None, :] - self._grid_x[None], axis=-1)
            nearest = np.argmin(distance, axis=1)
            u, v = self._grid_u[nearest], self._grid_v[nearest]
        else:
            u, v = (
                np.broadcast_to(np.asarray(g, dtype=float), p.shape[:-1]).ravel() for g in guess
            )
            u, v = u.copy(), v.copy()
        v_min, v_max = self.domain
        active = np.ones(len(flat), dtype=bool)
        for _ in range(NEWTON_ITERATIONS):
            jet = self.surface.embedding_derivatives(u[active], v[active])
            d = jet.x - flat[active]
            g_u, g_v = np.sum(d * jet.x_u, -1), np.sum(d * jet.x_v, -1)
            h_uu = np.sum(jet.x_u * jet.x_u, -1) + np.sum(d * jet.x_uu, -1)
            h_uv = np.sum(jet.x_u * jet.x_v, -1) + np.sum(d * jet.x_uv, -1)
            h_vv = np.sum(jet.x_v * jet.x_v, -1) + np.sum(d * jet.x_vv, -1)
            det = h_uu * h_vv - h_uv * h_uv
            det = np.where(np.abs(det) > 0.0, det, 1.0)
            du = np.clip(-(h_vv * g_u - h_uv * g_v) / det, -0.5, 0.5)
            dv = np.clip(-(h_uu * g_v - h_uv * g_u) / det, -0.5, 0.5)
            u[active] += du
            v_new = v[active] + dv
            v[active] = v_new if self.periodic_v else np.clip(v_new, v_min, v_max)
            done = np.maximum(np.abs(du), np.abs(dv)) < NEWTON_TOL
            active[np.flatnonzero(active)[done]] = False
            if not active.any():
                break
        u, v = self.wrap(u, v)
        return u.reshape(p.shape[:-1]), v.reshape(p.shape[:-1])
