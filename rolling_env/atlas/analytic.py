"""Closed analytic surfaces as atlases with exact geometry (for tests, docs and later envs).

Each surface is built in a local frame (centre at the origin, the object's axis along
``z``) and placed by ``centre`` (3,) and ``rotation`` (3, 3, body -> world). The tubes are
assembled by :func:`~rolling_env.surfaces.embed_sections` (the one assembly of ``C(v) +
R(u, v) e(u, v)``), so they are the paper's chart with an analytic skeleton and radius.

- :func:`ellipsoid_atlas`: semi-axes ``(a, b, c)`` along local ``x, y, z``; a tube around
  ``z`` (``v`` the polar angle from the ``-z`` pole, ``R = rho(u) sin v`` with ``rho`` the
  polar radius of the ``(a, b)`` ellipse) trusted on ``[tube_end, pi - tube_end]``, and a
  :class:`~rolling_env.atlas.radial.RadialChart` at each pole centred at the ellipsoid's
  centre, trusted within ``cap_angle`` of the pole. A tube point at ``v`` is seen from the
  centre at ``tan(theta) = (rho(u) / c) tan(v)`` from the pole, so the overlap is
  ``atan((rho / c) tan(tube_end)) <= theta <= cap_angle``: the tube there has ``R >= a_min
  sin(tube_end)`` and the cap's gnomonic coordinates are at most ``tan(cap_angle)``, both
  regular. The ellipsoid of revolution is ``a = b``.
- :func:`capsule_atlas`: a cylinder of ``radius`` r and ``length`` L between two hemispheres;
  one tube over the whole profile with ``v`` the meridian arc length / r (``v`` in
  ``[-pi/2, 0]`` the lower hemisphere, ``[0, L/r]`` the cylinder, then the upper one),
  trusted to ``tube_end`` radians into each hemisphere, and a RadialChart cap at each
  hemisphere's centre trusted within ``cap_angle`` of its pole. The overlap is the band of
  the hemisphere between ``pi/2 - cap_angle`` and ``tube_end`` from the rim, where the tube's
  radius is at least ``r cos(tube_end)``. The capsule is C^1 (its curvature jumps at the
  rims, inside the tube chart).
- :func:`torus_atlas`: ring radius R, tube radius r; one tube periodic in ``u`` and ``v``
  (``split=False``) or two open tubes half a turn apart (``split=True``, each trusted on
  ``|v| <= trusted_half`` of its own ``v``: an atlas on a loop with real switches).

Units: metres; ``u``, ``v`` and angles in radians.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.atlas.atlas import Atlas
from rolling_env.atlas.chart import Chart
from rolling_env.atlas.radial import RadialChart
from rolling_env.atlas.tube import TubeChart
from rolling_env.errors import AtlasError, SurfaceError
from rolling_env.surfaces import EmbeddingDerivatives, embed_sections

FloatArray = NDArray[np.float64]


class Placement(NamedTuple):
    """Where a local-frame surface sits in the world: ``x_world = centre + rotation x``.

    :ivar centre: (3,) metres.
    :ivar rotation: (3, 3) proper rotation, body -> world.
    """

    centre: FloatArray
    rotation: FloatArray

    def apply(self, jet: EmbeddingDerivatives) -> EmbeddingDerivatives:
        """The placed embedding (point moved and rotated, derivatives rotated)."""
        r = self.rotation
        return EmbeddingDerivatives(
            x=self.centre + jet.x @ r.T, x_u=jet.x_u @ r.T, x_v=jet.x_v @ r.T,
            x_uu=jet.x_uu @ r.T, x_uv=jet.x_uv @ r.T, x_vv=jet.x_vv @ r.T,
        )  # fmt: skip


def placement(centre: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None) -> Placement:
    """A checked :class:`Placement`.

    :raises SurfaceError: a non-finite centre or a matrix that is not a proper rotation.
    """
    c = np.asarray(centre, dtype=float)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise SurfaceError(f"centre must be a finite 3-vector, got {c!r}")
    r = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    if (
        r.shape != (3, 3)
        or not np.all(np.isfinite(r))
        or not np.allclose(r @ r.T, np.eye(3), atol=1e-9)
        or np.linalg.det(r) < 0
    ):
        raise SurfaceError(f"rotation must be a proper 3x3 rotation matrix, got {r!r}")
    return Placement(c, r)


def _const(vector: ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    return np.broadcast_to(np.asarray(vector, dtype=float), (*shape, 3))


def _jets(*rows: FloatArray) -> FloatArray:
    """Stack ``(value, d/dv, d2/dv2)`` (each (..., 3)) into a (..., 3, 3) jet."""
    return np.stack(rows, axis=-2)


def _straight_tube(
    u: FloatArray, radius_jet: FloatArray, height: tuple[FloatArray, FloatArray, FloatArray]
) -> EmbeddingDerivatives:
    """A tube on the ``z`` axis: skeleton ``(0, 0, z(v))`` with its jet ``height`` (z, z_v,
    z_vv), fixed section axes ``N = e_x``, ``B = e_y``, and ``radius_jet`` (..., 6)."""
    zero = np.zeros_like(height[0])
    axis = _jets(*(np.stack([zero, zero, z], -1) for z in height))
    shape = zero.shape
    none = _const([0, 0, 0], shape)
    return embed_sections(
        u, radius_jet, axis, _jets(_const([1, 0, 0], shape), none, none),
        _jets(_const([0, 1, 0], shape), none, none),
    )  # fmt: skip


class _AnalyticTube:
    """Shared plumbing of the analytic tubes: placement, ``point``, ``normal``, ``v_range``."""

    def __init__(self, v_range: tuple[float, float], alpha: float, where: Placement) -> None:
        self.v_range = (float(v_range[0]), float(v_range[1]))
        self.alpha = float(alpha)
        self.placement = where

    def _local(self, u: FloatArray, v: FloatArray) -> EmbeddingDerivatives:
        raise NotImplementedError

    def embedding_derivatives(self, u: ArrayLike, v: ArrayLike) -> EmbeddingDerivatives:
        """``X, X_u, X_v, X_uu, X_uv, X_vv`` at broadcast ``(u, v)``, each (..., 3), metres."""
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        return self.placement.apply(self._local(u, v))

    def point(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """``X(u, v)``, (..., 3), metres."""
        return self.embedding_derivatives(u, v).x

    def normal(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Outward unit normal, (..., 3)."""
        return self.embedding_derivatives(u, v).normal()


class EllipsoidTube(_AnalyticTube):
    """The ellipsoid ``x^2/a^2 + y^2/b^2 + z^2/c^2 = 1`` as a tube around ``z``.

    ``C(v) = (0, 0, -c cos v)``, ``R(u, v) = rho(u) sin v`` with ``rho(u) = (cos^2 u / a^2 +
    sin^2 u / b^2)^(-1/2)`` and ``e = (cos u, sin u, 0)``; ``v`` in ``v_range`` inside
    ``(0, pi)`` (the poles ``v = 0, pi`` are singular). ``alpha = c``.
    """

    def __init__(
        self, semi_axes: ArrayLike, v_range: tuple[float, float], where: Placement
    ) -> None:
        self.semi_axes = _semi_axes(semi_axes)
        if not (0.0 < v_range[0] < v_range[1] < math.pi):
            raise SurfaceError(f"v_range must lie inside (0, pi), got {v_range!r}")
        super().__init__(v_range, self.semi_axes[2], where)

    def polar_radius(self, u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``rho, rho', rho''`` of the ``(a, b)`` section ellipse at polar angle ``u``."""
        a, b, _ = self.semi_axes
        k = 1.0 / b**2 - 1.0 / a**2
        q = 1.0 / a**2 + k * np.sin(u) ** 2
        q_u, q_uu = k * np.sin(2.0 * u), 2.0 * k * np.cos(2.0 * u)
        rho = q**-0.5
        return rho, -0.5 * q**-1.5 * q_u, 0.75 * q**-2.5 * q_u**2 - 0.5 * q**-1.5 * q_uu

    def _local(self, u: FloatArray, v: FloatArray) -> EmbeddingDerivatives:
        c = self.semi_axes[2]
        rho, rho_u, rho_uu = self.polar_radius(u)
        sv, cv = np.sin(v), np.cos(v)
        radius = np.stack([rho * sv, rho_u * sv, rho * cv, rho_uu * sv, rho_u * cv, -rho * sv], -1)
        return _straight_tube(u, radius, (-c * cv, c * sv, c * cv))


class CapsuleTube(_AnalyticTube):
    """A capsule's whole profile as one tube around ``z``: cylinder of ``radius`` r on ``z``
    in ``[0, L]`` with hemispheres below and above.

    ``v`` is the meridian arc length / r: on ``[-pi/2, 0]`` the lower hemisphere (``R = r
    cos v``, ``z = r sin v``), on ``[0, L/r]`` the cylinder (``R = r``, ``z = r v``), beyond
    the upper hemisphere. ``X`` is C^1 in ``v`` (second derivatives jump at the rims).
    ``alpha = r``.
    """

    def __init__(
        self, radius: float, length: float, v_range: tuple[float, float], where: Placement
    ) -> None:
        self.radius, self.length = _positive(radius, "radius"), _positive(length, "length")
        top = self.length / self.radius
        if not (-0.5 * math.pi < v_range[0] < v_range[1] < top + 0.5 * math.pi):
            raise SurfaceError(f"v_range must lie inside (-pi/2, L/r + pi/2), got {v_range!r}")
        super().__init__(v_range, self.radius, where)

    def _local(self, u: FloatArray, v: FloatArray) -> EmbeddingDerivatives:
        r, top = self.radius, self.length / self.radius
        below, above = v < 0.0, v > top
        w = np.where(below, v, np.where(above, v - top, 0.0))  # angle into a hemisphere
        cap = below | above
        rad = np.where(cap, r * np.cos(w), r)
        rad_v = np.where(cap, -r * np.sin(w), 0.0)
        rad_vv = np.where(cap, -r * np.cos(w), 0.0)
        z = np.where(below, r * np.sin(w), np.where(above, self.length + r * np.sin(w), r * v))
        z_v = np.where(cap, r * np.cos(w), r)
        z_vv = np.where(cap, -r * np.sin(w), 0.0)
        zero = np.zeros_like(v)
        radius = np.stack([rad, zero, rad_v, zero, zero, rad_vv], -1)
        return _straight_tube(u, radius, (z, z_v, z_vv))


class TorusTube(_AnalyticTube):
    """A torus about ``z``: ring radius R, tube radius r < R, as a tube along the ring.

    ``C(v) = R (cos w, sin w, 0)`` with ``w = v + phase``, ``N = (cos w, sin w, 0)`` (outward
    in the ring's plane), ``B = (0, 0, -1)``, ``R(u, v) = r``; ``u = 0`` is the outer
    equator. ``alpha = R``.
    """

    def __init__(
        self,
        ring_radius: float,
        tube_radius: float,
        v_range: tuple[float, float],
        where: Placement,
        phase: float = 0.0,
    ) -> None:
        self.ring_radius = _positive(ring_radius, "ring_radius")
        self.tube_radius = _positive(tube_radius, "tube_radius")
        if self.tube_radius >= self.ring_radius:
            raise SurfaceError(
                f"tube_radius must be below ring_radius, got {tube_radius!r} >= {ring_radius!r}"
            )
        self.phase = float(phase)
        super().__init__(v_range, self.ring_radius, where)

    def _local(self, u: FloatArray, v: FloatArray) -> EmbeddingDerivatives:
        big = self.ring_radius
        w = v + self.phase
        zero = np.zeros_like(w)
        out = np.stack([np.cos(w), np.sin(w), zero], -1)
        along = np.stack([-np.sin(w), np.cos(w), zero], -1)
        radius = np.stack([zero + self.tube_radius, zero, zero, zero, zero, zero], -1)
        none = _const([0, 0, 0], w.shape)
        return embed_sections(
            u, radius, _jets(big * out, big * along, -big * out), _jets(out, along, -out),
            _jets(_const([0, 0, -1], w.shape), none, none),
        )  # fmt: skip


class ConstantRadius:
    """``r(a, b) = radius``: a RadialChart on a sphere about its centre (metres)."""

    def __init__(self, radius: float) -> None:
        self.radius = _positive(radius, "radius")

    def jet(
        self, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``r, r_a, r_b, r_aa, r_ab, r_bb`` (constant, zero derivatives)."""
        zero = np.zeros(np.broadcast_shapes(np.shape(a), np.shape(b)))
        return zero + self.radius, zero, zero, zero, zero, zero


class QuadricRadius:
    """``r = 1 / sqrt(d^T D d)``: the distance from the centre of the quadric ``x^T D x = 1``
    (``D`` symmetric positive definite, world frame, 1/m^2) along the chart directions.

    With ``w = t + a e1 + b e2`` and ``d = w / |w|``: ``r^2 = S / P``, ``S = |w|^2``, ``P =
    w^T D w``. The chart frame (rows ``e1, e2, t``) is bound by :meth:`bind` once the
    :class:`~rolling_env.atlas.radial.RadialChart` has made it.
    """

    def __init__(self, quadric: ArrayLike) -> None:
        self.quadric = np.asarray(quadric, dtype=float)
        self.frame: FloatArray | None = None

    def bind(self, frame: FloatArray) -> None:
        """Use the chart frame ``frame`` (3, 3), rows ``e1, e2, t``."""
        self.frame = np.asarray(frame, dtype=float)

    def jet(
        self, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``r, r_a, r_b, r_aa, r_ab, r_bb`` at broadcast ``a``, ``b`` (metres)."""
        if self.frame is None:
            raise SurfaceError("QuadricRadius.jet before bind(frame): no chart frame")
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        e1, e2, t = self.frame
        d = self.quadric
        w = t + a[..., None] * e1 + b[..., None] * e2
        dw = w @ d
        s = 1.0 + a * a + b * b
        p = np.sum(w * dw, -1)
        p_a, p_b = 2.0 * (dw @ e1), 2.0 * (dw @ e2)
        p_aa, p_ab, p_bb = 2.0 * e1 @ d @ e1, 2.0 * e1 @ d @ e2, 2.0 * e2 @ d @ e2
        f = s / p  # f P = S, differentiated once and twice
        f_a, f_b = (2.0 * a - f * p_a) / p, (2.0 * b - f * p_b) / p
        f_aa = (2.0 - 2.0 * f_a * p_a - f * p_aa) / p
        f_ab = (-f_a * p_b - f_b * p_a - f * p_ab) / p
        f_bb = (2.0 - 2.0 * f_b * p_b - f * p_bb) / p
        r = np.sqrt(f)  # r^2 = f: 2 r r_i = f_i, 2 r r_ij + 2 r_i r_j = f_ij
        r_a, r_b = f_a / (2.0 * r), f_b / (2.0 * r)
        return (
            r, r_a, r_b,
            (f_aa - 2.0 * r_a * r_a) / (2.0 * r),
            (f_ab - 2.0 * r_a * r_b) / (2.0 * r),
            (f_bb - 2.0 * r_b * r_b) / (2.0 * r),
        )  # fmt: skip


def _positive(value: float, what: str) -> float:
    x = float(value)
    if not (math.isfinite(x) and x > 0.0):
        raise SurfaceError(f"{what} must be a positive length in metres, got {value!r}")
    return x


def _semi_axes(semi_axes: ArrayLike) -> FloatArray:
    axes = np.asarray(semi_axes, dtype=float)
    if axes.shape != (3,) or not np.all(np.isfinite(axes)) or np.any(axes <= 0.0):
        raise SurfaceError(f"semi_axes must be three positive lengths in metres, got {axes!r}")
    return axes


def _margins(
    scale: float, enter_margin: float | None, leave_margin: float | None
) -> tuple[float, float]:
    """Default hysteresis margins: 10 % and 3 % of the object's smallest radius."""
    enter = 0.1 * scale if enter_margin is None else float(enter_margin)
    leave = 0.03 * scale if leave_margin is None else float(leave_margin)
    return enter, leave


def _cap(
    centre: FloatArray, axis: FloatArray, radius: ConstantRadius | QuadricRadius,
    max_angle: float, reference: FloatArray, name: str,
) -> RadialChart:  # fmt: skip
    chart = RadialChart(centre, axis, radius, max_angle, reference=reference, name=name)
    if isinstance(radius, QuadricRadius):
        radius.bind(chart.frame)
    return chart


def ellipsoid_atlas(
    semi_axes: ArrayLike,
    centre: ArrayLike = (0.0, 0.0, 0.0),
    rotation: ArrayLike | None = None,
    tube_end: float = 0.6,
    cap_angle: float = 1.1,
    enter_margin: float | None = None,
    leave_margin: float | None = None,
) -> Atlas:
    """An ellipsoid as a tube around its local ``z`` axis and two pole caps (module doc).

    :param semi_axes: ``(a, b, c)`` along local ``x, y, z`` (metres); put the long axis on
        ``z`` (``c`` largest) for the widest overlaps.
    :param centre: (3,) the ellipsoid's centre (metres); also the caps' centre.
    :param rotation: (3, 3) local -> world (default identity).
    :param tube_end: the tube is trusted on ``v`` in ``[tube_end, pi - tube_end]`` (rad) and
        defined on ``[tube_end / 4, pi - tube_end / 4]``.
    :param cap_angle: each cap is trusted within this angle of its pole (rad, < pi/2).
    :param enter_margin, leave_margin: hysteresis (metres; default 10 % and 3 % of the
        smallest semi-axis).
    :raises AtlasError: a tube end not inside the caps (no overlap).
    """
    where = placement(centre, rotation)
    axes = _semi_axes(semi_axes)
    a, b, c = axes
    # the tube's trusted end seen from the centre, at the widest section direction
    end_angle = math.atan(max(a, b) / c * math.tan(tube_end))
    if not (0.0 < tube_end < 0.5 * math.pi and end_angle < cap_angle):
        raise AtlasError(
            f"the tube end (tube_end={tube_end!r} rad, seen at {end_angle:.3f} rad from the "
            f"pole) must lie inside the caps (cap_angle={cap_angle!r} rad)"
        )
    tube = EllipsoidTube(axes, (0.25 * tube_end, math.pi - 0.25 * tube_end), where)
    quadric = where.rotation @ np.diag(1.0 / axes**2) @ where.rotation.T
    x_axis, z_axis = where.rotation[:, 0], where.rotation[:, 2]
    charts: list[Chart] = [
        TubeChart(tube, trusted=(tube_end, math.pi - tube_end), name="tube"),
        _cap(where.centre, -z_axis, QuadricRadius(quadric), cap_angle, x_axis, "cap-"),
        _cap(where.centre, z_axis, QuadricRadius(quadric), cap_angle, x_axis, "cap+"),
    ]
    return Atlas(charts, *_margins(float(axes.min()), enter_margin, leave_margin))


def capsule_atlas(
    radius: float,
    length: float,
    centre: ArrayLike = (0.0, 0.0, 0.0),
    rotation: ArrayLike | None = None,
    tube_end: float = 1.0,
    cap_angle: float = 1.2,
    enter_margin: float | None = None,
    leave_margin: float | None = None,
) -> Atlas:
    """A capsule: one tube over its profile and a cap on each hemisphere (module doc).

    :param radius: r (metres); :param length: L of the cylinder (metres), local ``z`` from
        0 to L; ``centre`` is the lower hemisphere's centre.
    :param tube_end: the tube is trusted to this angle into each hemisphere (rad) and defined
        to ``pi/2 - 0.2``.
    :param cap_angle: each cap is trusted within this angle of its pole (rad).
    :raises AtlasError: ``tube_end + cap_angle <= pi/2`` (no overlap) or ``tube_end`` beyond
        the tube's domain.
    """
    where = placement(centre, rotation)
    r, top = _positive(radius, "radius"), _positive(length, "length") / float(radius)
    reach = 0.5 * math.pi - 0.2
    if not (0.0 < tube_end < reach and tube_end + cap_angle > 0.5 * math.pi):
        raise AtlasError(
            f"need 0 < tube_end < {reach:.3f} and tube_end + cap_angle > pi/2 for an overlap, "
            f"got tube_end={tube_end!r}, cap_angle={cap_angle!r}"
        )
    tube = CapsuleTube(r, float(length), (-reach, top + reach), where)
    x_axis, z_axis = where.rotation[:, 0], where.rotation[:, 2]
    upper = where.centre + float(length) * z_axis
    charts: list[Chart] = [
        TubeChart(tube, trusted=(-tube_end, top + tube_end), name="tube"),
        _cap(where.centre, -z_axis, ConstantRadius(r), cap_angle, x_axis, "cap-"),
        _cap(upper, z_axis, ConstantRadius(r), cap_angle, x_axis, "cap+"),
    ]
    return Atlas(charts, *_margins(r, enter_margin, leave_margin))


def torus_atlas(
    ring_radius: float,
    tube_radius: float,
    centre: ArrayLike = (0.0, 0.0, 0.0),
    rotation: ArrayLike | None = None,
    split: bool = False,
    trusted_half: float = 2.2,
    enter_margin: float | None = None,
    leave_margin: float | None = None,
) -> Atlas:
    """A torus about local ``z``: one periodic tube, or two open tubes half a turn apart.

    :param ring_radius: R (metres); :param tube_radius: r < R (metres).
    :param split: two open charts ``"tube0"`` (``v`` from the ``+x`` side) and ``"tube1"``
        (from ``-x``), each defined on ``|v| < pi - 0.1`` and trusted on ``|v| <=
        trusted_half`` (rad, in (pi/2, pi - 0.1)); they overlap on two arcs of ``2
        trusted_half - pi`` rad of the ring.
    :raises AtlasError: ``trusted_half`` outside (pi/2, pi - 0.1).
    """
    where = placement(centre, rotation)
    big, small = _positive(ring_radius, "ring_radius"), _positive(tube_radius, "tube_radius")
    margins = _margins(small, enter_margin, leave_margin)
    if not split:
        tube = TorusTube(big, small, (-math.pi, math.pi), where)
        return Atlas([TubeChart(tube, periodic_v=True, name="tube")], *margins)
    if not (0.5 * math.pi < trusted_half < math.pi - 0.1):
        raise AtlasError(f"trusted_half must lie in (pi/2, pi - 0.1), got {trusted_half!r}")
    domain = (-math.pi + 0.1, math.pi - 0.1)
    charts: list[Chart] = [
        TubeChart(
            TorusTube(big, small, domain, where, phase=phase),
            trusted=(-trusted_half, trusted_half),
            name=f"tube{k}",
        )
        for k, phase in enumerate((0.0, math.pi))
    ]
    return Atlas(charts, *margins)
