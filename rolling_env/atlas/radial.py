"""A radial chart: the surface as a distance ``r`` from a centre along directions ``d``.

Around an axis ``t`` with a right-handed orthonormal frame ``(e1, e2, t)`` and a centre
``c`` inside the object, the chart's coordinates ``(a, b)`` are the gnomonic (central)
coordinates of a direction::

    w(a, b) = t + a e1 + b e2,    d = w / |w|,    X(a, b) = c + r(a, b) d(a, b)

so ``(a, b) = (0, 0)`` is the axis and ``sqrt(a^2 + b^2) = tan(theta)`` for a direction at
angle ``theta`` from it. Every surface that is star-shaped from ``c`` over the directions
within ``max_angle`` of ``t`` is such a chart: a tip, an egg's pole, a blunt end, a flat lid
with a rounded rim (seen from a centre about one radius below the lid, the rim lies near
45 degrees), or one face of a compact body. The inverse is closed-form: a point's chart
coordinates are those of its direction from ``c``.

With ``s = r / |w|`` the embedding is ``X = c + s w`` and, as ``w`` is linear in ``(a, b)``,

    X_a = s_a w + s e1,   X_b = s_b w + s e2,
    X_aa = s_aa w + 2 s_a e1,   X_ab = s_ab w + s_a e2 + s_b e1,   X_bb = s_bb w + 2 s_b e2;

``X_a x X_b = s^2 t + ...`` points out of the object. Units: metres for ``c`` and ``r``,
``a`` and ``b`` dimensionless.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import SurfaceError
from rolling_env.surfaces import EmbeddingDerivatives

FloatArray = NDArray[np.float64]


@runtime_checkable
class RadialFunction(Protocol):
    """The radius ``r(a, b)`` of a :class:`RadialChart` and its derivatives (metres)."""

    def jet(
        self, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``r, r_a, r_b, r_aa, r_ab, r_bb`` at broadcast ``a``, ``b`` (each (...))."""
        ...


def _unit(vector: ArrayLike, what: str) -> FloatArray:
    v = np.asarray(vector, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SurfaceError(f"{what} must be a finite 3-vector, got {v!r}")
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        raise SurfaceError(f"{what} must be non-zero, got {v!r}")
    return v / norm


class RadialChart:
    """The chart ``X = c + r(a, b) d(a, b)`` of the module docstring.

    :param centre: (3,) ``c``, a point inside the object from which the charted part of the
        surface is star-shaped (metres).
    :param axis: (3,) ``t``, the direction of the chart's middle (normalised here).
    :param radius: the :class:`RadialFunction` ``r``.
    :param max_angle: the trusted region: directions within this angle of ``t`` (radians,
        in (0, pi/2)).
    :param reference: (3,) a direction not parallel to ``t`` that fixes ``e1`` (its part
        orthogonal to ``t``); by default the world axis least aligned with ``t``.
    :param name: the chart's label in its atlas.
    :raises SurfaceError: a non-finite or zero vector, or ``max_angle`` outside (0, pi/2).
    """

    def __init__(
        self,
        centre: ArrayLike,
        axis: ArrayLike,
        radius: RadialFunction,
        max_angle: float,
        reference: ArrayLike | None = None,
        name: str = "radial",
    ) -> None:
        self.centre = np.asarray(centre, dtype=float)
        if self.centre.shape != (3,) or not np.all(np.isfinite(self.centre)):
            raise SurfaceError(f"centre must be a finite 3-vector, got {self.centre!r}")
        t = _unit(axis, "axis")
        if reference is None:
            reference = np.eye(3)[int(np.argmin(np.abs(t)))]
        r = _unit(reference, "reference")
        e1 = r - np.dot(r, t) * t
        if np.linalg.norm(e1) < 1e-6:
            raise SurfaceError(f"reference {r!r} is parallel to the axis {t!r}")
        e1 /= np.linalg.norm(e1)
        self.frame = np.stack([e1, np.cross(t, e1), t])  # rows e1, e2, t; e1 x e2 = t
        if not (0.0 < max_angle < 0.5 * math.pi):
            raise SurfaceError(f"max_angle must lie in (0, pi/2) radians, got {max_angle!r}")
        self.max_angle = float(max_angle)
        self.radius = radius
        self._name = name

    @property
    def name(self) -> str:
        return self._name

    def _w(self, a: FloatArray, b: FloatArray) -> FloatArray:
        e1, e2, t = self.frame
        return t + a[..., None] * e1 + b[..., None] * e2

    def embedding_derivatives(self, a: ArrayLike, b: ArrayLike) -> EmbeddingDerivatives:
        """``X, X_a, X_b, X_aa, X_ab, X_bb`` at broadcast ``a``, ``b``, each (..., 3), metres."""
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        r, r_a, r_b, r_aa, r_ab, r_bb = self.radius.jet(a, b)
        g = 1.0 / np.sqrt(1.0 + a * a + b * b)  # 1 / |w| and its derivatives
        g3, g5 = g**3, g**5
        g_a, g_b = -a * g3, -b * g3
        g_aa, g_ab, g_bb = 3.0 * a * a * g5 - g3, 3.0 * a * b * g5, 3.0 * b * b * g5 - g3
        s = r * g
        s_a = r_a * g + r * g_a
        s_b = r_b * g + r * g_b
        s_aa = r_aa * g + 2.0 * r_a * g_a + r * g_aa
        s_ab = r_ab * g + r_a * g_b + r_b * g_a + r * g_ab
        s_bb = r_bb * g + 2.0 * r_b * g_b + r * g_bb
        w = self._w(a, b)
        e1, e2, _ = self.frame
        return EmbeddingDerivatives(
            x=self.centre + s[..., None] * w,
            x_u=s_a[..., None] * w + s[..., None] * e1,
            x_v=s_b[..., None] * w + s[..., None] * e2,
            x_uu=s_aa[..., None] * w + 2.0 * s_a[..., None] * e1,
            x_uv=s_ab[..., None] * w + s_a[..., None] * e2 + s_b[..., None] * e1,
            x_vv=s_bb[..., None] * w + 2.0 * s_b[..., None] * e2,
        )

    def margin(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """``r (max_angle - theta)``: the arc at radius ``r`` to the edge of the trusted
        cone, (...), metres (exact on a sphere about ``c``)."""
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        rho = np.hypot(a, b)
        inside = np.isfinite(rho)
        r = self.radius.jet(np.where(inside, a, 0.0), np.where(inside, b, 0.0))[0]
        return np.where(
            inside, r * (self.max_angle - np.arctan(np.where(inside, rho, 0.0))), -np.inf
        )

    def inverse(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(a, b)`` of the directions of ``points`` (..., 3) from the centre.

        Exact for points on the surface; a point off it maps to the surface point on its
        ray from ``c``. Directions at or beyond 90 degrees from the axis give non-finite
        coordinates (no chart point), which :meth:`margin` reports as outside.
        """
        local = (np.asarray(points, dtype=float) - self.centre) @ self.frame.T
        x, y, z = local[..., 0], local[..., 1], local[..., 2]
        in_front = z > 0.0
        safe_z = np.where(in_front, z, 1.0)
        return np.where(in_front, x / safe_z, np.inf), np.where(in_front, y / safe_z, np.inf)
