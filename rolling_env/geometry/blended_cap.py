"""A cap chart that equals the tube exactly where it overlaps it: a blended radius.

The fitted tube and the fitted cap spline (:mod:`.caps`) agree in their overlap only to fit
accuracy (0.04-0.25 mm RMS on the built-ins), so a contact switching between them would
jump. The blended cap is a :class:`~rolling_env.atlas.radial.RadialChart` ``X = c + r d``
over the gnomonic coordinates ``(a, b)`` of the fitted cap, whose radius is

    r(a, b) = W(sigma) r_spline(a, b) + (1 - W(sigma)) r_tube(a, b),   sigma = a^2 + b^2,

- ``r_spline`` the fitted :class:`~.cap_spline.SplineRadius`;
- ``r_tube(a, b)`` the distance from ``c`` along the ray ``w = t + a e1 + b e2`` to the
  tube surface ``X_t(u, v)``: the root ``(u, v, s)`` of ``G = X_t(u, v) - c - s w = 0``
  (Newton's method, :func:`ray_newton_step`), ``r_tube = s |w|``;
- ``W`` a C^2 quintic step (:func:`step_jet`) from 1 at ``sigma_a = tan^2(theta_a)`` to 0
  at ``sigma_b = tan^2(theta_b)`` (``theta`` the angle from the cap's axis; ``sigma`` is
  monotone in it and, unlike ``theta``, smooth at the axis).

So for ``theta >= theta_b`` the cap *is* the tube (``X = X_t(u, v)``, to the Newton
solve's rounding), and the atlas is one C^2 surface when the switching between the two
charts happens there (:mod:`.fitted_atlas`). Inside ``theta_a`` it is the fitted spline;
in between a convex combination of two radii along each ray (its distance to the truth is
at most the worse of the two).

Exact derivatives of ``r_tube`` by the implicit function theorem (:func:`ray_jet`): with
``z = (u, v, s)`` and ``J = dG/dz = [X_u, X_v, -w]``,

    J z_a = s e1,    J z_b = s e2,
    J z_aa = 2 s_a e1 - Q(z_a, z_a),   J z_ab = s_a e2 + s_b e1 - Q(z_a, z_b),
    J z_bb = 2 s_b e2 - Q(z_b, z_b),

``Q(p, q) = X_uu p_u q_u + X_uv (p_u q_v + p_v q_u) + X_vv p_v q_v``.

The math is in plain numpy functions over arrays (the tube's jet, the ray, the blend
angles, the spline's values); :class:`BlendedRadius` composes them with the numpy tube
surface and spline. It is the reference of the compiled chart kind ``RADIAL_BLENDED``
(:mod:`rolling_env.kinematics.atlas_charts`, which evaluates the same formulas in the same
order at one point, reading the radius's attributes and its :class:`RaySolve` settings;
geometry does not import kinematics, so the two are kept equal by
tests/kinematics/test_blended_kind.py to rounding). Units: metres; ``a``, ``b``
dimensionless; ``u``, ``v`` radians.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from rolling_env.atlas.radial import RadialChart, RadialFunction
from rolling_env.errors import SurfaceError
from rolling_env.surfaces import EmbeddingDerivatives, HasEmbeddingDerivatives

FloatArray = NDArray[np.float64]
Jet = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]

NEWTON_ITERATIONS = 30
"""Most Newton steps of the ray solve (from the table's guess it takes 3-5)."""
NEWTON_TOL = 1e-8
"""The ray solve stops after a step whose ``|du|, |dv|`` (radians) and ``|ds| |w|`` / ``s``
are below this. Newton's method converges quadratically: on the egg's caps, from the
table's guess, the third step is <= 5.8e-9 and the fourth (the error left after the third)
<= 3.3e-15 rad, i.e. <= 1e-16 m on the surface. So the solve takes 3 steps (4 tube jets
with the final one) where a 1e-14 tolerance takes 4 (5 jets) for no change above rounding."""
RAY_RESIDUAL = 1e-11
"""Largest ``|X_t(u, v) - c - s w|`` (metres) of a converged ray solve; above it (a ray
that misses the tube) the radius is NaN."""


class RaySolve(NamedTuple):
    """The ray solve's settings (one record, read by the compiled chart kind too).

    :ivar iterations: most Newton steps (:data:`NEWTON_ITERATIONS`).
    :ivar tol: the stopping step (:data:`NEWTON_TOL`).
    :ivar residual: the largest residual of a converged solve (:data:`RAY_RESIDUAL`, m).
    :ivar clip: the largest Newton step in ``u`` and ``v`` (radians).
    :ivar v_pad: the ``v`` range's widening for rounding, as a fraction of its length.
    :ivar domain_pad: radians beyond ``theta_domain`` still solved (rounding of ``theta``).
    """

    iterations: int = NEWTON_ITERATIONS
    tol: float = NEWTON_TOL
    residual: float = RAY_RESIDUAL
    clip: float = 0.3
    v_pad: float = 1e-9
    domain_pad: float = 1e-12


RAY_SOLVE = RaySolve()
"""The settings of every :class:`BlendedRadius`."""


def step_jet(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The C^2 quintic step ``S(x) = 10 x^3 - 15 x^4 + 6 x^5`` on [0, 1] (0 below, 1 above)
    and its first two derivatives, each (...)."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    x2 = x * x
    return (
        x2 * x * (10.0 - 15.0 * x + 6.0 * x2),
        30.0 * x2 * (1.0 - x) ** 2,
        60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
    )


def blend_weight_jet(a: FloatArray, b: FloatArray, sigma_a: float, sigma_b: float) -> Jet:
    """``W, W_a, W_b, W_aa, W_ab, W_bb`` of ``W = S((sigma_b - sigma) / (sigma_b -
    sigma_a))``, ``sigma = a^2 + b^2`` (1 inside ``sigma_a``, 0 beyond ``sigma_b``)."""
    width = sigma_b - sigma_a
    s, s1, s2 = step_jet((sigma_b - (a * a + b * b)) / width)
    d1 = -s1 / width  # dW / dsigma
    d2 = s2 / (width * width)
    return (
        s,
        2.0 * a * d1,
        2.0 * b * d1,
        4.0 * a * a * d2 + 2.0 * d1,
        4.0 * a * b * d2,
        4.0 * b * b * d2 + 2.0 * d1,
    )


def ray_direction(frame: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """``w = t + a e1 + b e2`` (..., 3) for the frame rows ``(e1, e2, t)``."""
    return frame[2] + a[..., None] * frame[0] + b[..., None] * frame[1]


def _solve3(columns: tuple[FloatArray, FloatArray, FloatArray], rhs: FloatArray) -> FloatArray:
    """Solve ``[c0 c1 c2] x = rhs`` (each (..., 3)) by Cramer's rule, x (..., 3)."""
    c0, c1, c2 = columns
    det = np.sum(c0 * np.cross(c1, c2), axis=-1)
    x0 = np.sum(rhs * np.cross(c1, c2), axis=-1) / det
    x1 = np.sum(c0 * np.cross(rhs, c2), axis=-1) / det
    x2 = np.sum(c0 * np.cross(c1, rhs), axis=-1) / det
    return np.stack([x0, x1, x2], axis=-1)


def ray_newton_step(
    x: FloatArray,
    x_u: FloatArray,
    x_v: FloatArray,
    centre: FloatArray,
    s: FloatArray,
    w: FloatArray,
) -> FloatArray:
    """The Newton step ``-J^{-1} G`` (..., 3) in ``(u, v, s)`` of ``G = X - c - s w``.

    :param x: the tube's point at ``(u, v)``, (..., 3).
    :param x_u: its first derivative in ``u``; ``x_v`` in ``v``.
    :param centre: (3,) ``c``; ``s`` (...) the ray parameter; ``w`` (..., 3) the ray.
    """
    residual = x - centre - s[..., None] * w
    return -_solve3((x_u, x_v, -w), residual)


def ray_jet(
    jet: EmbeddingDerivatives, s: FloatArray, w: FloatArray, frame: FloatArray
) -> tuple[Jet, Jet, Jet]:
    """Derivatives of the ray solution ``(u, v, s)`` w.r.t. ``(a, b)`` (module docstring).

    :param jet: the tube's embedding derivatives at the solution ``(u, v)``, (..., 3).
    :param s: (...) the ray parameter there; ``w`` (..., 3) the ray; ``frame`` (3, 3) rows
        ``e1, e2, t``.
    :return: three jets ``(value, _a, _b, _aa, _ab, _bb)`` of ``u``, ``v`` and ``s`` (the
        values of ``u``, ``v`` are NaN placeholders: the caller has them).
    """
    e1, e2 = np.broadcast_to(frame[0], w.shape), np.broadcast_to(frame[1], w.shape)
    columns = (jet.x_u, jet.x_v, -w)
    sv = s[..., None]
    z_a = _solve3(columns, sv * e1)
    z_b = _solve3(columns, sv * e2)

    def quad(p: FloatArray, q: FloatArray) -> FloatArray:
        return (
            jet.x_uu * (p[..., 0] * q[..., 0])[..., None]
            + jet.x_uv * (p[..., 0] * q[..., 1] + p[..., 1] * q[..., 0])[..., None]
            + jet.x_vv * (p[..., 1] * q[..., 1])[..., None]
        )

    s_a, s_b = z_a[..., 2:3], z_b[..., 2:3]
    z_aa = _solve3(columns, 2.0 * s_a * e1 - quad(z_a, z_a))
    z_ab = _solve3(columns, s_a * e2 + s_b * e1 - quad(z_a, z_b))
    z_bb = _solve3(columns, 2.0 * s_b * e2 - quad(z_b, z_b))
    nan = np.full(s.shape, np.nan)
    jets = []
    for k in range(3):
        value = s if k == 2 else nan
        jets.append((value, z_a[..., k], z_b[..., k], z_aa[..., k], z_ab[..., k], z_bb[..., k]))
    return jets[0], jets[1], jets[2]


def radius_of_ray(a: FloatArray, b: FloatArray, s_jet: Jet) -> Jet:
    """The jet of ``r = s |w|`` (``|w| = sqrt(1 + a^2 + b^2)``) from the jet of ``s``."""
    s, s_a, s_b, s_aa, s_ab, s_bb = s_jet
    m = np.sqrt(1.0 + a * a + b * b)
    m3 = m**3
    m_a, m_b = a / m, b / m
    m_aa, m_ab, m_bb = 1.0 / m - a * a / m3, -a * b / m3, 1.0 / m - b * b / m3
    return (
        s * m,
        s_a * m + s * m_a,
        s_b * m + s * m_b,
        s_aa * m + 2.0 * s_a * m_a + s * m_aa,
        s_ab * m + s_a * m_b + s_b * m_a + s * m_ab,
        s_bb * m + 2.0 * s_b * m_b + s * m_bb,
    )


def blend_jets(weight: Jet, inner: Jet, outer: Jet) -> Jet:
    """The jet of ``W f + (1 - W) g = g + W (f - g)`` from the jets of ``W``, ``f``, ``g``."""
    w, w_a, w_b, w_aa, w_ab, w_bb = weight
    d = tuple(f - g for f, g in zip(inner, outer, strict=True))
    return (
        outer[0] + w * d[0],
        outer[1] + w * d[1] + w_a * d[0],
        outer[2] + w * d[2] + w_b * d[0],
        outer[3] + w * d[3] + 2.0 * w_a * d[1] + w_aa * d[0],
        outer[4] + w * d[4] + w_a * d[2] + w_b * d[1] + w_ab * d[0],
        outer[5] + w * d[5] + 2.0 * w_b * d[2] + w_bb * d[0],
    )


class RayTable(NamedTuple):
    """Starting guesses of the ray solve on a polar grid of directions.

    :ivar theta0: angle of the first row (radians); ``d_theta`` the row spacing.
    :ivar n_phi: columns over the azimuth ``phi`` in [0, 2 pi) (``atan2(b, a)``).
    :ivar u: (n_theta, n_phi) the solution's ``u`` at each node (radians).
    :ivar v: its ``v`` (radians).
    :ivar s: its ray parameter ``s`` (metres).
    """

    theta0: float
    d_theta: float
    n_phi: int
    u: FloatArray
    v: FloatArray
    s: FloatArray


def table_guess(table: RayTable, a: FloatArray, b: FloatArray) -> tuple[FloatArray, ...]:
    """``(u, v, s)`` of the table node nearest to the directions ``(a, b)`` (...)."""
    theta = np.arctan(np.hypot(a, b))
    i = np.clip(np.rint((theta - table.theta0) / table.d_theta), 0, table.u.shape[0] - 1)
    phi = np.mod(np.arctan2(b, a), 2.0 * math.pi)
    j = np.mod(np.rint(phi / (2.0 * math.pi / table.n_phi)), table.n_phi)
    i, j = i.astype(np.intp), j.astype(np.intp)
    return table.u[i, j], table.v[i, j], table.s[i, j]


class BlendedRadius:
    """The blended radius of the module docstring (a
    :class:`~rolling_env.atlas.radial.RadialFunction`).

    :param spline: the fitted cap radius (a RadialFunction, metres).
    :param tube: the tube surface (``embedding_derivatives``), ``X_u x X_v`` outward.
    :param centre: (3,) the cap's centre ``c``; ``frame`` (3, 3) rows ``e1, e2, t`` (those
        of the cap's RadialChart).
    :param theta_a: angle (radians) inside which the cap is the spline;
    :param theta_b: angle beyond which it is the tube (> ``theta_a``);
    :param theta_domain: largest angle (radians, < pi/2) where ``r_tube`` is defined (the
        ray solve's table reaches it); beyond it the radius is NaN.
    :param v_range: the ``v`` interval of the tube the rays must hit (radians).
    :param grid: ``(n_theta, n_phi)`` nodes of the guess table.
    :param table: the guess table this radius built before (its :attr:`table`, stored with
        it: :mod:`.atlas_cache`), used instead of building it; None builds it.
    :raises SurfaceError: bad angles, or a ray of the table that misses the tube.
    """

    def __init__(
        self,
        spline: RadialFunction,
        tube: HasEmbeddingDerivatives,
        centre: ArrayLike,
        frame: ArrayLike,
        theta_a: float,
        theta_b: float,
        theta_domain: float,
        v_range: tuple[float, float],
        grid: tuple[int, int] = (60, 180),
        table: RayTable | None = None,
    ) -> None:
        if not (0.0 < theta_a < theta_b < theta_domain < 0.5 * math.pi):
            raise SurfaceError(
                "the blend angles must satisfy 0 < theta_a < theta_b < theta_domain < pi/2, "
                f"got {theta_a!r}, {theta_b!r}, {theta_domain!r}"
            )
        self.spline, self.tube = spline, tube
        self.centre = np.asarray(centre, dtype=float)
        self.frame = np.asarray(frame, dtype=float)
        self.theta_a, self.theta_b, self.theta_domain = theta_a, theta_b, theta_domain
        self.sigma_a, self.sigma_b = math.tan(theta_a) ** 2, math.tan(theta_b) ** 2
        self.v_range = (float(v_range[0]), float(v_range[1]))
        self.solve = RAY_SOLVE
        self.table = self._build_table(*grid) if table is None else table

    def _build_table(self, n_theta: int, n_phi: int) -> RayTable:
        """Solve the rays of a polar grid over ``[theta_a, theta_domain]``, each
        started from the nearest of a dense sample of the tube (by direction)."""
        theta0 = self.theta_a
        theta = np.linspace(theta0, self.theta_domain, n_theta)
        phi = np.linspace(0.0, 2.0 * math.pi, n_phi, endpoint=False)
        a = np.tan(theta)[:, None] * np.cos(phi)[None, :]
        b = np.tan(theta)[:, None] * np.sin(phi)[None, :]
        u_s = np.linspace(-math.pi, math.pi, 2 * n_phi, endpoint=False)
        v_s = np.linspace(*self.v_range, 4 * n_theta)
        uu, vv = np.meshgrid(u_s, v_s, indexing="ij")
        x = self.tube.embedding_derivatives(uu, vv).x.reshape(-1, 3) - self.centre
        unit = x / np.linalg.norm(x, axis=1, keepdims=True)
        w = ray_direction(self.frame, a, b)
        rays = (w / np.linalg.norm(w, axis=-1, keepdims=True)).reshape(-1, 3)
        _, nearest = cKDTree(unit).query(rays)
        u0, v0 = uu.ravel()[nearest].reshape(a.shape), vv.ravel()[nearest].reshape(a.shape)
        s0 = np.linalg.norm(x[nearest], axis=1).reshape(a.shape) / np.linalg.norm(w, axis=-1)
        u, v, s, ok = self._newton(a, b, u0, v0, s0)
        if not np.all(ok):
            bad = np.degrees(theta[np.flatnonzero(~ok.all(axis=1))[0]])
            raise SurfaceError(
                f"the cap's rays at {bad:.1f} degrees from its axis do not meet the tube "
                f"within v in {self.v_range}: the tube is too short for the blend"
            )
        return RayTable(float(theta0), float(theta[1] - theta[0]), n_phi, u, v, s)

    def _newton(
        self, a: FloatArray, b: FloatArray, u: FloatArray, v: FloatArray, s: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        """Newton's method on ``G = 0`` from ``(u, v, s)``; ``ok`` where it converged to a
        point of the tube within ``v_range`` (slightly widened for rounding)."""
        shape = np.shape(a)
        a, b = np.ravel(a), np.ravel(b)
        u, v, s = (np.array(x, dtype=float).ravel() for x in (u, v, s))
        w = ray_direction(self.frame, a, b)
        active = np.ones(a.shape, dtype=bool)
        solve = self.solve
        for _ in range(solve.iterations):
            jet = self.tube.embedding_derivatives(u[active], v[active])
            step = ray_newton_step(jet.x, jet.x_u, jet.x_v, self.centre, s[active], w[active])
            step = np.nan_to_num(step, nan=0.0)
            step[..., :2] = np.clip(step[..., :2], -solve.clip, solve.clip)
            u[active] += step[..., 0]
            v[active] += step[..., 1]
            s[active] += step[..., 2]
            scale = np.linalg.norm(w[active], axis=-1) / np.maximum(s[active], 1e-300)
            done = np.maximum(np.abs(step[..., :2]).max(-1), np.abs(step[..., 2]) * scale)
            active[np.flatnonzero(active)[done < solve.tol]] = False
            if not active.any():
                break
        x = self.tube.embedding_derivatives(u, v).x
        miss = np.linalg.norm(x - self.centre - s[..., None] * w, axis=-1)
        pad = solve.v_pad * (self.v_range[1] - self.v_range[0])
        ok = (miss < solve.residual) & (v >= self.v_range[0] - pad) & (v <= self.v_range[1] + pad)
        ok &= s > 0.0
        return u.reshape(shape), v.reshape(shape), s.reshape(shape), ok.reshape(shape)

    def tube_ray(self, a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(u, v, s)`` of the rays ``(a, b)`` on the tube (NaN where they miss it or lie
        outside the table's directions)."""
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        theta = np.arctan(np.hypot(a, b))
        inside = theta <= self.theta_domain + self.solve.domain_pad
        u0, v0, s0 = table_guess(self.table, a, b)
        u, v, s, ok = self._newton(a, b, u0, v0, s0)
        bad = ~(ok & inside)
        return np.where(bad, np.nan, u), np.where(bad, np.nan, v), np.where(bad, np.nan, s)

    def tube_jet(self, a: FloatArray, b: FloatArray) -> Jet:
        """``r_tube`` and its derivatives at ``(a, b)`` (NaN where the ray misses)."""
        u, v, s = self.tube_ray(a, b)
        jet = self.tube.embedding_derivatives(np.nan_to_num(u), np.nan_to_num(v))
        w = ray_direction(self.frame, a, b)
        s_jet = ray_jet(jet, s, w, self.frame)[2]
        return radius_of_ray(a, b, s_jet)

    def jet(self, a: FloatArray, b: FloatArray) -> Jet:
        """``r, r_a, r_b, r_aa, r_ab, r_bb`` (each (...)), metres (module docstring); NaN
        beyond ``theta_domain``."""
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        shape = a.shape
        a, b = a.ravel(), b.ravel()
        sigma = a * a + b * b
        weight = blend_weight_jet(a, b, self.sigma_a, self.sigma_b)
        out = [np.full(a.shape, np.nan) for _ in range(6)]
        inner = sigma < self.sigma_b  # the spline contributes
        outer = sigma > self.sigma_a  # the tube contributes
        only_inner = inner & ~outer
        if only_inner.any():
            for k, value in enumerate(self.spline.jet(a[only_inner], b[only_inner])):
                out[k][only_inner] = value
        if outer.any():
            for k, value in enumerate(self.tube_jet(a[outer], b[outer])):
                out[k][outer] = value
        mixed = inner & outer
        if mixed.any():
            blended = blend_jets(
                tuple(x[mixed] for x in weight),  # type: ignore[arg-type]
                self.spline.jet(a[mixed], b[mixed]),
                tuple(x[mixed] for x in out),  # type: ignore[arg-type]
            )
            for k, value in enumerate(blended):
                out[k][mixed] = value
        return tuple(x.reshape(shape) for x in out)  # type: ignore[return-value]


class BlendedCapChart(RadialChart):
    """A :class:`~rolling_env.atlas.radial.RadialChart` over a :class:`BlendedRadius`,
    whose margin is ``-inf`` beyond the radius's ``theta_domain`` (no chart point there)."""

    radius: BlendedRadius

    def margin(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """As :meth:`RadialChart.margin`, ``-inf`` beyond ``theta_domain``."""
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        theta = np.arctan(np.hypot(a, b))
        inside = np.isfinite(theta) & (theta <= self.radius.theta_domain)
        safe_a, safe_b = np.where(inside, a, 0.0), np.where(inside, b, 0.0)
        return np.where(inside, super().margin(safe_a, safe_b), -np.inf)
