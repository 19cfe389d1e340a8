"""The charts of an atlas in compiled (numba) code: kind codes, packed tables, one interface.

Every chart of an :class:`~rolling_env.atlas.Atlas` is packed (:func:`pack_chart`) into one
float64 table with a kind code; the compiled stepper (:mod:`.atlas_kernels`) reaches a
chart only through three dispatch functions over ``(kind, table)``:

- :func:`chart_jet` ``(kind, table, a, b) -> X, X_a, X_b, X_aa, X_ab, X_bb`` (3-tuples,
  metres), the same numbers as the chart's ``embedding_derivatives``;
- :func:`chart_margin` ``(kind, table, a, b)``: :meth:`~rolling_env.atlas.Chart.margin`
  (metres); :func:`stays` its comparison with ``leave_margin`` without the integral where a
  bound decides it;
- :func:`chart_inverse` ``(kind, table, p)``: :meth:`~rolling_env.atlas.Chart.inverse`
  followed by the chart's ``wrap`` (the transition map into the chart).

Kinds come in two families that share their margin and inverse:

- **tube** (:class:`~rolling_env.atlas.TubeChart`; codes below 10): table ``[v_min, v_max,
  v_lo, v_hi, periodic, speed_min, n_grid, body_start, grid_u (n), grid_v (n), grid_x (n,
  3), body]``. The margin is the 8-point Gauss-Legendre arc length of ``|X_v|`` of
  :class:`~rolling_env.atlas.TubeChart` (``speed_min``, half the smallest ``|X_v|`` sampled
  on the trusted band, lets :func:`stays` skip it where ``(v - v_lo) speed_min`` already
  exceeds the leave margin); the inverse is its Newton iteration from the same grid node.
  Kinds: :data:`TUBE_FOURIER` (a FourierSurface/FittedSurface: ``body`` is the packed
  surface of :func:`~.exact_kernels.pack_exact_surface`, evaluated by the exact model's
  own :func:`~.exact_kernels.tube_jet`), :data:`TUBE_ELLIPSOID`, :data:`TUBE_CAPSULE`,
  :data:`TUBE_TORUS` (the analytic tubes of :mod:`rolling_env.atlas.analytic`, ``body``
  their parameters then the placement ``centre (3), rotation (9)``), all assembled by
  :func:`~.exact_kernels.embed_section`.
- **radial** (:class:`~rolling_env.atlas.RadialChart`; codes from 10): table ``[centre (3),
  frame (3, 3) rows e1, e2, t, max_angle, body]``, the radius ``r(a, b)`` read from
  ``body``: :data:`RADIAL_CONSTANT` (ConstantRadius: ``[r]``), :data:`RADIAL_QUADRIC`
  (QuadricRadius: ``D (3, 3)``), :data:`RADIAL_SPLINE` (the cap spline
  ``geometry.cap_spline.SplineRadius``: ``[A, K, C (K, K)]``, recognised by its interface
  :class:`TensorSplineRadius`, so kinematics does not import geometry),
  :data:`RADIAL_BLENDED` (the blended cap ``geometry.blended_cap.BlendedRadius``,
  recognised by :class:`RayBlendedRadius`: the spline near the axis, the tube itself along
  each ray beyond ``theta_b``, the quintic blend between; the body of
  :func:`_pack_blended` holds the spline's and the tube's packed bodies, so it reuses
  :func:`_spline_radius` and the exact model's :func:`~.exact_kernels.tube_jet`, and the
  ray solve starts from the numpy radius's own guess table: the same Newton iterates).
  Margin and inverse in closed form (a blended cap's margin is ``-inf`` beyond its
  ``theta_domain``, and :func:`stays` skips its ray solve where ``r_min (max_angle -
  theta)`` decides).

**Adding a chart kind is this module only**: a code, its compiled jet (and, outside the two
families, its margin and inverse), one branch in each dispatch function, and its packer in
:func:`pack_chart`; tests compare the compiled jet, margin and inverse with the numpy chart
(tests/kinematics/test_atlas_kernels.py). Units: metres, radians.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from rolling_env.atlas.analytic import (
    CapsuleTube,
    ConstantRadius,
    EllipsoidTube,
    QuadricRadius,
    TorusTube,
)
from rolling_env.atlas.radial import RadialChart
from rolling_env.atlas.tube import (
    _GAUSS_NODES,
    _GAUSS_WEIGHTS,
    NEWTON_ITERATIONS,
    NEWTON_TOL,
    TubeChart,
)
from rolling_env.errors import KinematicsError
from rolling_env.kinematics.compiled_surface import kernel
from rolling_env.kinematics.exact_kernels import (
    _cross,
    _dot,
    _lin,
    _lin3,
    embed_section,
    exact_tables,
    pack_exact_surface,
    tube_jet,
    unpack,
)

FloatArray = NDArray[np.float64]

TUBE_FOURIER, TUBE_ELLIPSOID, TUBE_CAPSULE, TUBE_TORUS = 0, 1, 2, 3
RADIAL_CONSTANT, RADIAL_QUADRIC, RADIAL_SPLINE, RADIAL_BLENDED = 10, 11, 12, 13
KIND_NAMES = {
    TUBE_FOURIER: "tube (Fourier)", TUBE_ELLIPSOID: "tube (ellipsoid)",
    TUBE_CAPSULE: "tube (capsule)", TUBE_TORUS: "tube (torus)",
    RADIAL_CONSTANT: "radial (constant)", RADIAL_QUADRIC: "radial (quadric)",
    RADIAL_SPLINE: "radial (spline)", RADIAL_BLENDED: "radial (blended cap)",
}  # fmt: skip
"""The kind codes and their names."""

TUBE_HEAD = 8
RADIAL_HEAD = 13
BLEND_HEAD = 30
"""Floats of a blended radius's body before its guess table (layout in :func:`_pack_blended`)."""
RADIUS_SAFETY = 0.5
"""A blended cap's ``r_min`` is this times the smallest radius on a 48 x 96 polar grid of its
cone: a smooth radius does not halve within one grid cell. :func:`stays` keeps a contact
where ``r_min (max_angle - theta)`` already exceeds the leave margin, without the ray solve."""
SPEED_SAFETY = 0.5
"""``speed_min`` is this times the smallest ``|X_v|`` on a 64 x 257 grid of the trusted band:
``|X_v|`` of a smooth tube does not halve within one grid cell."""

GAUSS_NODES = tuple(float(x) for x in _GAUSS_NODES)
GAUSS_WEIGHTS = tuple(float(w) for w in _GAUSS_WEIGHTS)


@runtime_checkable
class TensorSplineRadius(Protocol):
    """The interface of the cap spline radius (``geometry.cap_spline.SplineRadius``):
    ``r(a, b) = S(q)``, ``S`` the uniform tensor cubic B-spline of the coefficients ``C``
    (K, K) on ``[-A, A]^2`` of the angular coordinates ``q = (a, b) atan(rho) / rho``."""

    half_width: float
    coefficients: FloatArray

    def spline_jet(self, q1: FloatArray, q2: FloatArray) -> tuple[FloatArray, ...]: ...


@runtime_checkable
class RayBlendedRadius(Protocol):
    """The interface of the blended cap's radius (``geometry.blended_cap.BlendedRadius``):
    ``r = W r_spline + (1 - W) r_tube`` with ``W`` the quintic step in ``sigma = a^2 + b^2``
    from 1 at ``sigma_a`` to 0 at ``sigma_b`` and ``r_tube`` the ray solve on ``tube``
    (the formulas are that module's; :data:`RADIAL_BLENDED` evaluates them compiled).

    :ivar spline: the cap spline (a :class:`TensorSplineRadius`).
    :ivar tube: the tube surface (a FourierSurface/FittedSurface).
    :ivar centre: (3,) the rays' origin; ``frame`` (3, 3) rows ``e1, e2, t``.
    :ivar table: the guess table (``theta0, d_theta, n_phi, u, v, s``).
    :ivar solve: the ray solve's settings (``iterations, tol, residual, clip, v_pad,
        domain_pad``).
    """

    spline: object
    tube: object
    centre: FloatArray
    frame: FloatArray
    sigma_a: float
    sigma_b: float
    theta_domain: float
    v_range: tuple[float, float]
    table: object
    solve: tuple[float, ...]

    def jet(self, a: FloatArray, b: FloatArray) -> tuple[FloatArray, ...]: ...


# ----------------------------------------------------------------------------- helpers
@kernel
def _rotate(rot, x):
    """``rot @ x`` for a row-major (3, 3) block ``rot`` (9 floats of a table)."""
    return (
        rot[0] * x[0] + rot[1] * x[1] + rot[2] * x[2],
        rot[3] * x[0] + rot[4] * x[1] + rot[5] * x[2],
        rot[6] * x[0] + rot[7] * x[1] + rot[8] * x[2],
    )


@kernel
def _placed(body, k, jet):
    """The jet placed by ``centre = body[k:k+3]``, ``rotation = body[k+3:k+12]``."""
    rot = body[k + 3 : k + 12]
    x = _rotate(rot, jet[0])
    return (
        (body[k] + x[0], body[k + 1] + x[1], body[k + 2] + x[2]),
        _rotate(rot, jet[1]), _rotate(rot, jet[2]), _rotate(rot, jet[3]),
        _rotate(rot, jet[4]), _rotate(rot, jet[5]),
    )  # fmt: skip


_ZERO = (0.0, 0.0, 0.0)
_EX = (1.0, 0.0, 0.0)
_EY = (0.0, 1.0, 0.0)


@kernel
def _straight(su, cu, radius, z, z_v, z_vv):
    """A tube on the local ``z`` axis (analytic._straight_tube): ``N = e_x``, ``B = e_y``."""
    r, r_u, r_v, r_uu, r_uv, r_vv = radius
    return embed_section(
        su, cu, r, r_u, r_v, r_uu, r_uv, r_vv, (0.0, 0.0, z), (0.0, 0.0, z_v),
        (0.0, 0.0, z_vv), _EX, _ZERO, _ZERO, _EY, _ZERO, _ZERO,
    )  # fmt: skip


# ----------------------------------------------------------------------------- tube kinds
@kernel
def _fourier_jet(body, u, v):
    breaks, table, sk_breaks, sk_table, _ = unpack(body)
    return tube_jet(math.sin(u), math.cos(u), v, breaks, table, sk_breaks, sk_table)[1]


@kernel
def _ellipsoid_jet(body, u, v):
    """analytic.EllipsoidTube: ``body = [a, b, c, placement]``."""
    a, b, c = body[0], body[1], body[2]
    su, cu = math.sin(u), math.cos(u)
    k = 1.0 / b**2 - 1.0 / a**2
    q = 1.0 / a**2 + k * su**2
    q_u, q_uu = k * math.sin(2.0 * u), 2.0 * k * math.cos(2.0 * u)
    rho = q**-0.5
    rho_u = -0.5 * q**-1.5 * q_u
    rho_uu = 0.75 * q**-2.5 * q_u**2 - 0.5 * q**-1.5 * q_uu
    sv, cv = math.sin(v), math.cos(v)
    radius = (rho * sv, rho_u * sv, rho * cv, rho_uu * sv, rho_u * cv, -rho * sv)
    return _placed(body, 3, _straight(su, cu, radius, -c * cv, c * sv, c * cv))


@kernel
def _capsule_jet(body, u, v):
    """analytic.CapsuleTube: ``body = [r, L, placement]``."""
    r, length = body[0], body[1]
    top = length / r
    below, above = v < 0.0, v > top
    w = v if below else (v - top if above else 0.0)
    if below or above:
        rad, rad_v, rad_vv = r * math.cos(w), -r * math.sin(w), -r * math.cos(w)
        z = r * math.sin(w) if below else length + r * math.sin(w)
        z_v, z_vv = r * math.cos(w), -r * math.sin(w)
    else:
        rad, rad_v, rad_vv = r, 0.0, 0.0
        z, z_v, z_vv = r * v, r, 0.0
    radius = (rad, 0.0, rad_v, 0.0, 0.0, rad_vv)
    return _placed(body, 2, _straight(math.sin(u), math.cos(u), radius, z, z_v, z_vv))


@kernel
def _torus_jet(body, u, v):
    """analytic.TorusTube: ``body = [R, r, phase, placement]``."""
    big, small = body[0], body[1]
    w = v + body[2]
    sw, cw = math.sin(w), math.cos(w)
    out = (cw, sw, 0.0)
    along = (-sw, cw, 0.0)
    back = (-cw, -sw, 0.0)
    jet = embed_section(
        math.sin(u), math.cos(u), small, 0.0, 0.0, 0.0, 0.0, 0.0,
        (big * cw, big * sw, 0.0), (-big * sw, big * cw, 0.0), (-big * cw, -big * sw, 0.0),
        out, along, back, (0.0, 0.0, -1.0), _ZERO, _ZERO,
    )  # fmt: skip
    return _placed(body, 3, jet)


# ----------------------------------------------------------------------------- radial kinds
@kernel
def _quadric_radius(table, body, a, b):
    """analytic.QuadricRadius: ``r = 1 / sqrt(d^T D d)``, ``D = body[0:9]``."""
    e1, e2, t = table[3:6], table[6:9], table[9:12]
    w = (t[0] + a * e1[0] + b * e2[0], t[1] + a * e1[1] + b * e2[1], t[2] + a * e1[2] + b * e2[2])
    dw = (
        w[0] * body[0] + w[1] * body[3] + w[2] * body[6],
        w[0] * body[1] + w[1] * body[4] + w[2] * body[7],
        w[0] * body[2] + w[1] * body[5] + w[2] * body[8],
    )
    de1 = (
        e1[0] * body[0] + e1[1] * body[3] + e1[2] * body[6],
        e1[0] * body[1] + e1[1] * body[4] + e1[2] * body[7],
        e1[0] * body[2] + e1[1] * body[5] + e1[2] * body[8],
    )
    de2 = (
        e2[0] * body[0] + e2[1] * body[3] + e2[2] * body[6],
        e2[0] * body[1] + e2[1] * body[4] + e2[2] * body[7],
        e2[0] * body[2] + e2[1] * body[5] + e2[2] * body[8],
    )
    s = 1.0 + a * a + b * b
    p = _dot(w, dw)
    p_a, p_b = 2.0 * _dot(dw, e1), 2.0 * _dot(dw, e2)
    p_aa, p_ab, p_bb = 2.0 * _dot(de1, e1), 2.0 * _dot(de1, e2), 2.0 * _dot(de2, e2)
    f = s / p
    f_a, f_b = (2.0 * a - f * p_a) / p, (2.0 * b - f * p_b) / p
    f_aa = (2.0 - 2.0 * f_a * p_a - f * p_aa) / p
    f_ab = (-f_a * p_b - f_b * p_a - f * p_ab) / p
    f_bb = (2.0 - 2.0 * f_b * p_b - f * p_bb) / p
    r = math.sqrt(f)
    r_a, r_b = f_a / (2.0 * r), f_b / (2.0 * r)
    return (
        r, r_a, r_b, (f_aa - 2.0 * r_a * r_a) / (2.0 * r), (f_ab - 2.0 * r_a * r_b) / (2.0 * r),
        (f_bb - 2.0 * r_b * r_b) / (2.0 * r),
    )  # fmt: skip


@kernel
def _warp(rho):
    """cap_spline._warp: ``f = atan(rho)/rho``, ``g = f'/rho``, ``h = g'/rho``."""
    if rho < 0.05:
        p = rho * rho
        f = 1.0 - p / 3.0 + p * p / 5.0 - p**3 / 7.0
        g = -2.0 / 3.0 + 4.0 * p / 5.0 - 6.0 * p * p / 7.0 + 8.0 * p**3 / 9.0
        h = 8.0 / 5.0 - 24.0 * p / 7.0 + 48.0 * p * p / 9.0 - 80.0 * p**3 / 11.0
        return f, g, h
    x = rho
    x2, at = x * x, math.atan(x)
    f = at / x
    g = 1.0 / (x2 * (1.0 + x2)) - at / (x2 * x)
    h = (-3.0 / (x2 * x * (1.0 + x2)) - 2.0 / (x * (1.0 + x2) ** 2) + 3.0 * at / (x2 * x2)) / x
    return f, g, h


@kernel
def _bases(x, lo, h, n):
    """cap_spline._cell and _bases: the first active basis and the 4 bases with their first
    two derivatives at ``x``."""
    s = (x - lo) / h
    m = math.floor(s)
    if not m >= 0.0:  # also NaN: an index stays in the table whatever the input
        m = 0.0
    m = min(m, n - 4.0)
    u = s - m
    v = 1.0 - u
    b = (v**3 / 6.0, (3 * u**3 - 6 * u**2 + 4) / 6.0, (-3 * u**3 + 3 * u**2 + 3 * u + 1) / 6.0,
         u**3 / 6.0)  # fmt: skip
    h1, h2 = 6.0 * h, 6.0 * h * h
    d1 = (-3 * v**2 / h1, (9 * u**2 - 12 * u) / h1, (-9 * u**2 + 6 * u + 3) / h1, 3 * u**2 / h1)
    d2 = (6 * v / h2, (18 * u - 12) / h2, (-18 * u + 6) / h2, 6 * u / h2)
    return int(m), b, d1, d2


@kernel
def _spline_radius(body, a, b):
    """geometry.cap_spline.SplineRadius.jet: ``body = [A, K, C (K, K)]``."""
    half, n = body[0], int(body[1])
    h = 2.0 * half / (n - 3)
    f, g, hh = _warp(math.hypot(a, b))
    m1, b1, d1, dd1 = _bases(a * f, -half, h, n)
    m2, b2, d2, dd2 = _bases(b * f, -half, h, n)
    s = s1 = s2 = s11 = s12 = s22 = 0.0
    for i in range(4):
        row = 2 + (m1 + i) * n + m2
        t0 = t1 = t2 = 0.0
        for j in range(4):
            c = body[row + j]
            t0 += c * b2[j]
            t1 += c * d2[j]
            t2 += c * dd2[j]
        s += b1[i] * t0
        s1 += d1[i] * t0
        s2 += b1[i] * t1
        s11 += dd1[i] * t0
        s12 += d1[i] * t1
        s22 += b1[i] * t2
    j11, j12, j22 = f + g * a * a, g * a * b, f + g * b * b
    r_a = s1 * j11 + s2 * j12
    r_b = s1 * j12 + s2 * j22
    q1_aa = g * 3.0 * a + hh * a**3
    q1_ab = g * b + hh * a * a * b
    q1_bb = g * a + hh * a * b * b
    q2_aa = g * b + hh * a * a * b
    q2_ab = g * a + hh * a * b * b
    q2_bb = g * 3.0 * b + hh * b**3
    r_aa = s11 * j11 * j11 + s12 * (j11 * j12 + j12 * j11) + s22 * j12 * j12
    r_ab = s11 * j11 * j12 + s12 * (j11 * j22 + j12 * j12) + s22 * j12 * j22
    r_bb = s11 * j12 * j12 + s12 * (j12 * j22 + j22 * j12) + s22 * j22 * j22
    return (
        s, r_a, r_b, r_aa + s1 * q1_aa + s2 * q2_aa, r_ab + s1 * q1_ab + s2 * q2_ab,
        r_bb + s1 * q1_bb + s2 * q2_bb,
    )  # fmt: skip


# ----------------------------------------------------------------------------- blended cap
# geometry.blended_cap.BlendedRadius at one point: the same formulas in the same order
# (each function names its numpy twin there; tests/kinematics/test_blended_kind.py).
@kernel
def step_jet(x):
    """blended_cap.step_jet: ``S = 10 x^3 - 15 x^4 + 6 x^5`` on [0, 1], ``S'``, ``S''``."""
    x = min(max(x, 0.0), 1.0)
    x2 = x * x
    return (
        x2 * x * (10.0 - 15.0 * x + 6.0 * x2),
        30.0 * x2 * (1.0 - x) ** 2,
        60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
    )


@kernel
def blend_weight_jet(a, b, sigma_a, sigma_b):
    """blended_cap.blend_weight_jet: ``W, W_a, W_b, W_aa, W_ab, W_bb``."""
    width = sigma_b - sigma_a
    s, s1, s2 = step_jet((sigma_b - (a * a + b * b)) / width)
    d1 = -s1 / width
    d2 = s2 / (width * width)
    return (
        s, 2.0 * a * d1, 2.0 * b * d1, 4.0 * a * a * d2 + 2.0 * d1, 4.0 * a * b * d2,
        4.0 * b * b * d2 + 2.0 * d1,
    )  # fmt: skip


@kernel
def _solve3(c0, c1, c2, rhs):
    """blended_cap._solve3: ``[c0 c1 c2] x = rhs`` by Cramer's rule."""
    k = _cross(c1, c2)
    det = _dot(c0, k)
    return _dot(rhs, k) / det, _dot(c0, _cross(rhs, c2)) / det, _dot(c0, _cross(c1, rhs)) / det


@kernel
def _finite_step(x):
    """numpy.nan_to_num of one float (NaN -> 0, +-inf -> the largest float)."""
    if math.isnan(x):
        return 0.0
    if math.isinf(x):
        return 1.7976931348623157e308 if x > 0.0 else -1.7976931348623157e308
    return x


@kernel
def _ray_w(body, a, b):
    """blended_cap.ray_direction: ``w = t + a e1 + b e2`` of the radius's frame."""
    return (
        body[26] + a * body[20] + b * body[23],
        body[27] + a * body[21] + b * body[24],
        body[28] + a * body[22] + b * body[25],
    )


@kernel
def ray_guess(body, a, b):
    """blended_cap.table_guess: ``(u, v, s)`` of the guess table's node nearest ``(a, b)``."""
    n_theta, n_phi = int(body[7]), int(body[8])
    theta = math.atan(math.hypot(a, b))
    i = min(max(np.rint((theta - body[5]) / body[6]), 0.0), n_theta - 1.0)
    phi = math.atan2(b, a) % (2.0 * math.pi)
    j = np.rint(phi / (2.0 * math.pi / n_phi)) % n_phi
    if not (i >= 0.0 and j >= 0.0):  # a non-finite direction: any node (the caller refuses it)
        i = j = 0.0
    k = int(i) * n_phi + int(j)
    size = n_theta * n_phi
    return body[BLEND_HEAD + k], body[BLEND_HEAD + size + k], body[BLEND_HEAD + 2 * size + k]


@kernel
def ray_solve(body, a, b, u, v, s):
    """BlendedRadius._newton for one ray from ``(u, v, s)``: ``(ok, u, v, s)`` and the tube's
    jet at the solution (``ok``: converged onto the tube within ``v_range``, ``s > 0``)."""
    tube = body[int(body[16]) :]
    c = (body[17], body[18], body[19])
    w = _ray_w(body, a, b)
    norm_w = math.sqrt(_dot(w, w))
    minus_w = (-w[0], -w[1], -w[2])
    clip = body[12]
    for _ in range(int(body[9])):
        x, x_u, x_v, _, _, _ = _fourier_jet(tube, u, v)
        residual = (x[0] - c[0] - s * w[0], x[1] - c[1] - s * w[1], x[2] - c[2] - s * w[2])
        z0, z1, z2 = _solve3(x_u, x_v, minus_w, residual)
        du = min(max(_finite_step(-z0), -clip), clip)
        dv = min(max(_finite_step(-z1), -clip), clip)
        ds = _finite_step(-z2)
        u += du
        v += dv
        s += ds
        scale = norm_w / max(s, 1e-300)
        if max(max(abs(du), abs(dv)), abs(ds) * scale) < body[10]:
            break
    jet = _fourier_jet(tube, u, v)
    x = jet[0]
    d = (x[0] - c[0] - s * w[0], x[1] - c[1] - s * w[1], x[2] - c[2] - s * w[2])
    pad = body[13] * (body[4] - body[3])
    ok = math.sqrt(_dot(d, d)) < body[11] and body[3] - pad <= v <= body[4] + pad and s > 0.0
    return ok, u, v, s, jet


@kernel
def _ray_s_jet(jet, s, w, e1, e2):
    """blended_cap.ray_jet's ``s`` jet: the implicit-function derivatives of the ray solve
    (``J z_a = s e1``, ``J z_aa = 2 s_a e1 - Q(z_a, z_a)``, ...; J = [X_u, X_v, -w])."""
    _, x_u, x_v, x_uu, x_uv, x_vv = jet
    c2 = (-w[0], -w[1], -w[2])
    za = _solve3(x_u, x_v, c2, _lin(s, e1, 0.0, e1))
    zb = _solve3(x_u, x_v, c2, _lin(s, e2, 0.0, e2))
    q_aa = _lin3(za[0] * za[0], x_uu, za[0] * za[1] + za[1] * za[0], x_uv, za[1] * za[1], x_vv)
    q_ab = _lin3(za[0] * zb[0], x_uu, za[0] * zb[1] + za[1] * zb[0], x_uv, za[1] * zb[1], x_vv)
    q_bb = _lin3(zb[0] * zb[0], x_uu, zb[0] * zb[1] + zb[1] * zb[0], x_uv, zb[1] * zb[1], x_vv)
    s_a, s_b = za[2], zb[2]
    s_aa = _solve3(x_u, x_v, c2, _lin(2.0 * s_a, e1, -1.0, q_aa))[2]
    s_ab = _solve3(x_u, x_v, c2, _lin3(s_a, e2, s_b, e1, -1.0, q_ab))[2]
    s_bb = _solve3(x_u, x_v, c2, _lin(2.0 * s_b, e2, -1.0, q_bb))[2]
    return s, s_a, s_b, s_aa, s_ab, s_bb


@kernel
def _radius_of_ray(a, b, s_jet):
    """blended_cap.radius_of_ray: the jet of ``r = s |w|``."""
    s, s_a, s_b, s_aa, s_ab, s_bb = s_jet
    m = math.sqrt(1.0 + a * a + b * b)
    m3 = m**3
    m_a, m_b = a / m, b / m
    m_aa, m_ab, m_bb = 1.0 / m - a * a / m3, -a * b / m3, 1.0 / m - b * b / m3
    return (
        s * m, s_a * m + s * m_a, s_b * m + s * m_b, s_aa * m + 2.0 * s_a * m_a + s * m_aa,
        s_ab * m + s_a * m_b + s_b * m_a + s * m_ab, s_bb * m + 2.0 * s_b * m_b + s * m_bb,
    )  # fmt: skip


@kernel
def _blend_jets(weight, inner, outer):
    """blended_cap.blend_jets: the jet of ``g + W (f - g)``."""
    w, w_a, w_b, w_aa, w_ab, w_bb = weight
    d0, d1, d2 = inner[0] - outer[0], inner[1] - outer[1], inner[2] - outer[2]
    d3, d4, d5 = inner[3] - outer[3], inner[4] - outer[4], inner[5] - outer[5]
    return (
        outer[0] + w * d0, outer[1] + w * d1 + w_a * d0, outer[2] + w * d2 + w_b * d0,
        outer[3] + w * d3 + 2.0 * w_a * d1 + w_aa * d0,
        outer[4] + w * d4 + w_a * d2 + w_b * d1 + w_ab * d0,
        outer[5] + w * d5 + 2.0 * w_b * d2 + w_bb * d0,
    )  # fmt: skip


_NAN6 = (math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)


@kernel
def _tube_radius(body, a, b):
    """BlendedRadius.tube_jet: ``r_tube`` and its derivatives (NaN where the ray misses or
    lies beyond ``theta_domain``)."""
    if not math.atan(math.hypot(a, b)) <= body[2] + body[14]:
        return _NAN6
    u, v, s = ray_guess(body, a, b)
    ok, u, v, s, jet = ray_solve(body, a, b, u, v, s)
    if not ok:
        return _NAN6
    e1 = (body[20], body[21], body[22])
    e2 = (body[23], body[24], body[25])
    return _radius_of_ray(a, b, _ray_s_jet(jet, s, _ray_w(body, a, b), e1, e2))


@kernel
def blended_radius(body, a, b):
    """BlendedRadius.jet at one point: ``r, r_a, r_b, r_aa, r_ab, r_bb`` (metres)."""
    sigma = a * a + b * b
    inner, outer = sigma < body[1], sigma > body[0]
    spline = body[int(body[15]) : int(body[16])]
    if inner and not outer:
        return _spline_radius(spline, a, b)
    if not outer:
        return _NAN6
    tube = _tube_radius(body, a, b)
    if not inner:
        return tube
    weight = blend_weight_jet(a, b, body[0], body[1])
    return _blend_jets(weight, _spline_radius(spline, a, b), tube)


@kernel
def _radius(kind, table, a, b):
    """``r, r_a, r_b, r_aa, r_ab, r_bb`` of a radial chart."""
    body = table[RADIAL_HEAD:]
    if kind == RADIAL_CONSTANT:
        return body[0], 0.0, 0.0, 0.0, 0.0, 0.0
    if kind == RADIAL_QUADRIC:
        return _quadric_radius(table, body, a, b)
    if kind == RADIAL_BLENDED:
        return blended_radius(body, a, b)
    return _spline_radius(body, a, b)


@kernel
def _radial_jet(kind, table, a, b):
    """RadialChart.embedding_derivatives: ``X = c + s w``, ``s = r / |w|``."""
    r, r_a, r_b, r_aa, r_ab, r_bb = _radius(kind, table, a, b)
    g = 1.0 / math.sqrt(1.0 + a * a + b * b)
    g3, g5 = g**3, g**5
    g_a, g_b = -a * g3, -b * g3
    g_aa, g_ab, g_bb = 3.0 * a * a * g5 - g3, 3.0 * a * b * g5, 3.0 * b * b * g5 - g3
    s = r * g
    s_a = r_a * g + r * g_a
    s_b = r_b * g + r * g_b
    s_aa = r_aa * g + 2.0 * r_a * g_a + r * g_aa
    s_ab = r_ab * g + r_a * g_b + r_b * g_a + r * g_ab
    s_bb = r_bb * g + 2.0 * r_b * g_b + r * g_bb
    e1 = (table[3], table[4], table[5])
    e2 = (table[6], table[7], table[8])
    t = (table[9], table[10], table[11])
    w = _lin3(1.0, t, a, e1, b, e2)
    return (
        _lin(1.0, (table[0], table[1], table[2]), s, w),
        _lin(s_a, w, s, e1),
        _lin(s_b, w, s, e2),
        _lin(s_aa, w, 2.0 * s_a, e1),
        _lin3(s_ab, w, s_a, e2, s_b, e1),
        _lin(s_bb, w, 2.0 * s_b, e2),
    )


# ----------------------------------------------------------------------------- dispatch
@kernel
def chart_jet(kind, table, a, b):
    """``X, X_a, X_b, X_aa, X_ab, X_bb`` (3-tuples, metres) of chart ``(kind, table)``."""
    if kind >= RADIAL_CONSTANT:
        return _radial_jet(kind, table, a, b)
    body = table[int(table[7]) :]
    if kind == TUBE_FOURIER:
        return _fourier_jet(body, a, b)
    if kind == TUBE_ELLIPSOID:
        return _ellipsoid_jet(body, a, b)
    if kind == TUBE_CAPSULE:
        return _capsule_jet(body, a, b)
    return _torus_jet(body, a, b)


@kernel
def _tube_arc(kind, table, u, v0, v1):
    """TubeChart._arc: signed arc length along the ``v`` line at ``u`` from v0 to v1."""
    half = 0.5 * (v1 - v0)
    mid = 0.5 * (v0 + v1)
    total = 0.0
    for i in range(8):
        x_v = chart_jet(kind, table, u, mid + half * GAUSS_NODES[i])[2]
        total += math.sqrt(_dot(x_v, x_v)) * GAUSS_WEIGHTS[i]
    return half * total


@kernel
def chart_margin(kind, table, a, b):
    """The chart's margin at ``(a, b)`` (metres; Chart.margin of the module docstring)."""
    if kind >= RADIAL_CONSTANT:
        rho = math.hypot(a, b)
        if not math.isfinite(rho):
            return -math.inf
        theta = math.atan(rho)
        if kind == RADIAL_BLENDED and not theta <= table[RADIAL_HEAD + 2]:
            return -math.inf  # BlendedCapChart.margin: no chart point beyond theta_domain
        return _radius(kind, table, a, b)[0] * (table[12] - theta)
    if not (math.isfinite(a) and math.isfinite(b)):
        return -math.inf
    if table[4] != 0.0:
        return math.inf
    if not (table[0] <= b <= table[1]):
        return -math.inf
    return min(_tube_arc(kind, table, a, table[2], b), _tube_arc(kind, table, a, b, table[3]))


@kernel
def stays(kind, table, a, b, leave):
    """``chart_margin(kind, table, a, b) > leave`` and that margin (NaN where a bound
    decided without it: a tube point at least ``leave / speed_min`` inside ``[v_lo,
    v_hi]``, a blended cap's point at least ``leave / r_min`` inside its cone)."""
    if kind == RADIAL_BLENDED:
        if (table[12] - math.atan(math.hypot(a, b))) * table[RADIAL_HEAD + 29] > leave:
            return True, math.nan
    elif kind < RADIAL_CONSTANT and table[4] == 0.0:
        inside = (b - table[2]) * table[5] > leave and (table[3] - b) * table[5] > leave
        if inside:
            return True, math.nan
    margin = chart_margin(kind, table, a, b)
    return margin > leave, margin


@kernel
def wrap_coordinates(kind, table, a, b):
    """Canonical coordinates (TubeChart.wrap; a radial chart's unchanged)."""
    if kind >= RADIAL_CONSTANT:
        return a, b
    u = (a + math.pi) % (2.0 * math.pi) - math.pi
    if table[4] != 0.0:
        b = table[0] + (b - table[0]) % (table[1] - table[0])
    return u, b


@kernel
def chart_inverse(kind, table, p):
    """Coordinates ``(a, b)`` of the 3-D point ``p`` (3-tuple) in the chart, wrapped
    (Chart.inverse, then wrap): closed form for a radial chart (non-finite behind its
    centre), Newton from the nearest grid node for a tube."""
    if kind >= RADIAL_CONSTANT:
        d = (p[0] - table[0], p[1] - table[1], p[2] - table[2])
        z = table[9] * d[0] + table[10] * d[1] + table[11] * d[2]
        if not z > 0.0:
            return math.inf, math.inf
        x = table[3] * d[0] + table[4] * d[1] + table[5] * d[2]
        y = table[6] * d[0] + table[7] * d[1] + table[8] * d[2]
        return x / z, y / z
    n = int(table[6])
    best, nearest = math.inf, 0
    for i in range(n):
        k = TUBE_HEAD + 2 * n + 3 * i
        e0, e1, e2 = table[k] - p[0], table[k + 1] - p[1], table[k + 2] - p[2]
        dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if dist < best:
            best, nearest = dist, i
    u, v = table[TUBE_HEAD + nearest], table[TUBE_HEAD + n + nearest]
    v_min, v_max, periodic = table[0], table[1], table[4] != 0.0
    for _ in range(NEWTON_ITERATIONS):
        x, x_u, x_v, x_uu, x_uv, x_vv = chart_jet(kind, table, u, v)
        d = (x[0] - p[0], x[1] - p[1], x[2] - p[2])
        g_u, g_v = _dot(d, x_u), _dot(d, x_v)
        h_uu = _dot(x_u, x_u) + _dot(d, x_uu)
        h_uv = _dot(x_u, x_v) + _dot(d, x_uv)
        h_vv = _dot(x_v, x_v) + _dot(d, x_vv)
        det = h_uu * h_vv - h_uv * h_uv
        if not abs(det) > 0.0:
            det = 1.0
        du = -(h_vv * g_u - h_uv * g_v) / det
        dv = -(h_uu * g_v - h_uv * g_u) / det
        if not (math.isfinite(du) and math.isfinite(dv)):
            return math.inf, math.inf
        du = min(max(du, -0.5), 0.5)
        dv = min(max(dv, -0.5), 0.5)
        u += du
        v = v + dv if periodic else min(max(v + dv, v_min), v_max)
        if max(abs(du), abs(dv)) < NEWTON_TOL:
            break
    return wrap_coordinates(kind, table, u, v)


@kernel
def frame_of(kind, table, a, b):
    """The contact frame rows ``x_g, y_g, z_g`` of the chart at ``(a, b)``."""
    _, x_u, x_v, _, _, _ = chart_jet(kind, table, a, b)
    m11 = math.sqrt(_dot(x_u, x_u))
    x_g = _lin(1.0 / m11, x_u, 0.0, x_u)
    z = _cross(x_u, x_v)
    z_g = _lin(1.0 / math.sqrt(_dot(z, z)), z, 0.0, z)
    return x_g, _cross(z_g, x_g), z_g


# ----------------------------------------------------------------------------- packers
def _placement_body(surface: EllipsoidTube | CapsuleTube | TorusTube) -> list[float]:
    where = surface.placement
    return [*where.centre.tolist(), *where.rotation.ravel().tolist()]


def _tube_body(surface: object) -> tuple[int, FloatArray]:
    if type(surface) is EllipsoidTube:
        body = [*surface.semi_axes.tolist(), *_placement_body(surface)]
        return TUBE_ELLIPSOID, np.asarray(body, dtype=np.float64)
    if type(surface) is CapsuleTube:
        body = [surface.radius, surface.length, *_placement_body(surface)]
        return TUBE_CAPSULE, np.asarray(body, dtype=np.float64)
    if type(surface) is TorusTube:
        body = [surface.ring_radius, surface.tube_radius, surface.phase, *_placement_body(surface)]
        return TUBE_TORUS, np.asarray(body, dtype=np.float64)
    tables = exact_tables(surface)  # type: ignore[arg-type]  # None for anything else
    if tables is None:
        raise KinematicsError(
            "no compiled chart kind for a TubeChart over "
            f"{type(surface).__name__}: supported are FourierSurface/FittedSurface and the "
            "analytic EllipsoidTube, CapsuleTube, TorusTube"
        )
    v_range = surface.v_range  # type: ignore[attr-defined]  # a FourierSurface has it
    alpha = float(surface.alpha)  # type: ignore[attr-defined]
    return TUBE_FOURIER, pack_exact_surface(tables, alpha, 0.0, 0.0, tuple(v_range))


def _pack_tube(chart: TubeChart) -> tuple[int, FloatArray]:
    kind, body = _tube_body(chart.surface)
    v_min, v_max = chart.domain
    lo, hi = chart.trusted
    u = np.linspace(-math.pi, math.pi, 64, endpoint=False)
    v = np.linspace(lo, hi, 257)
    speed = np.linalg.norm(chart.surface.embedding_derivatives(u[:, None], v[None]).x_v, axis=-1)
    speed_min = SPEED_SAFETY * float(speed.min())
    # The inverse starts from the nearest node of the numpy chart's own grid (the same
    # guess, so the same Newton iterates).
    grid_u, grid_v, grid_x = chart._grid_u, chart._grid_v, chart._grid_x
    n = grid_u.size
    head = [v_min, v_max, lo, hi, float(chart.periodic_v), speed_min, n, TUBE_HEAD + 5 * n]
    table = np.concatenate([np.asarray(head, np.float64), grid_u, grid_v, grid_x.ravel(), body])
    return kind, table


def _spline_body(radius: TensorSplineRadius) -> FloatArray:
    c = np.asarray(radius.coefficients, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or c.shape[0] < 4:
        raise KinematicsError(f"spline coefficients must be (K, K), K >= 4, got {c.shape}")
    return np.concatenate([[radius.half_width, c.shape[0]], c.ravel()])


def _pack_blended(chart: RadialChart, radius: RayBlendedRadius) -> FloatArray:
    """The body of a :data:`RADIAL_BLENDED` chart: ``[sigma_a, sigma_b, theta_domain, v_0,
    v_1, theta0, d_theta, n_theta, n_phi, iterations, tol, residual, clip, v_pad,
    domain_pad, spline_start, tube_start, centre (3), frame (9), r_min]``
    (:data:`BLEND_HEAD` floats; ``r_min`` of :data:`RADIUS_SAFETY`), the guess table's
    ``u, v, s`` (each n_theta x n_phi, row-major), the spline's body (as
    :data:`RADIAL_SPLINE`'s) and the tube's packed surface (as :data:`TUBE_FOURIER`'s);
    starts relative to the body."""
    if not isinstance(radius.spline, TensorSplineRadius):
        raise KinematicsError(
            f"the blended radius of chart {chart.name!r} has a {type(radius.spline).__name__} "
            "inner radius: the compiled kind takes the cap spline (SplineRadius)"
        )
    if not (
        np.allclose(radius.frame, chart.frame, rtol=0.0, atol=1e-12)
        and np.allclose(radius.centre, chart.centre, rtol=0.0, atol=1e-12)
    ):
        raise KinematicsError(
            f"the blended radius of chart {chart.name!r} is not bound to the chart's centre "
            "and frame"
        )
    tables = exact_tables(radius.tube)  # type: ignore[arg-type]  # None for other tubes
    if tables is None:
        raise KinematicsError(
            f"the blended radius of chart {chart.name!r} rays onto a "
            f"{type(radius.tube).__name__}: the compiled kind takes a FourierSurface/"
            "FittedSurface tube"
        )
    tube = radius.tube
    alpha = float(tube.alpha)  # type: ignore[attr-defined]  # a FourierSurface has it
    tube_body = pack_exact_surface(tables, alpha, 0.0, 0.0, tuple(tube.v_range))  # type: ignore[attr-defined]
    guess = radius.table
    u, v, s = (np.asarray(getattr(guess, k), np.float64) for k in ("u", "v", "s"))
    n_theta, n_phi = u.shape
    if int(guess.n_phi) != n_phi or v.shape != u.shape or s.shape != u.shape:  # type: ignore[attr-defined]
        raise KinematicsError(f"the guess table of chart {chart.name!r} is not (n_theta, n_phi)")
    spline = _spline_body(radius.spline)
    iterations, tol, residual, clip, v_pad, domain_pad = (float(x) for x in radius.solve)
    theta = np.linspace(0.0, chart.max_angle, 48)
    phi = np.linspace(0.0, 2.0 * math.pi, 96, endpoint=False)
    rho = np.tan(theta)[:, None]
    radii = radius.jet(rho * np.cos(phi), rho * np.sin(phi))[0]
    if not np.all(np.isfinite(radii)) or radii.min() <= 0.0:
        raise KinematicsError(f"the blended radius of chart {chart.name!r} is not positive")
    spline_start = BLEND_HEAD + 3 * u.size
    head = [
        radius.sigma_a, radius.sigma_b, radius.theta_domain, *radius.v_range,
        guess.theta0, guess.d_theta, n_theta, n_phi,  # type: ignore[attr-defined]
        iterations, tol, residual, clip, v_pad, domain_pad,
        spline_start, spline_start + spline.size,
        *np.asarray(radius.centre, np.float64).tolist(),
        *np.asarray(radius.frame, np.float64).ravel().tolist(),
        RADIUS_SAFETY * float(radii.min()),
    ]  # fmt: skip
    assert len(head) == BLEND_HEAD
    return np.concatenate(
        [np.asarray(head, np.float64), u.ravel(), v.ravel(), s.ravel(), spline, tube_body]
    )


def _pack_radial(chart: RadialChart) -> tuple[int, FloatArray]:
    radius = chart.radius
    if type(radius) is ConstantRadius:
        kind, body = RADIAL_CONSTANT, np.array([radius.radius])
    elif type(radius) is QuadricRadius:
        if radius.frame is None or not np.array_equal(radius.frame, chart.frame):
            raise KinematicsError(
                f"the QuadricRadius of chart {chart.name!r} is not bound to the chart's frame"
            )
        kind, body = RADIAL_QUADRIC, radius.quadric.ravel()
    elif isinstance(radius, TensorSplineRadius):
        kind, body = RADIAL_SPLINE, _spline_body(radius)
    elif isinstance(radius, RayBlendedRadius):
        kind, body = RADIAL_BLENDED, _pack_blended(chart, radius)
    else:
        raise KinematicsError(
            f"no compiled chart kind for a RadialChart with a {type(radius).__name__} radius: "
            "supported are ConstantRadius, QuadricRadius, the cap spline (SplineRadius) and "
            "the blended cap (BlendedRadius)"
        )
    head = [*chart.centre.tolist(), *chart.frame.ravel().tolist(), chart.max_angle]
    return kind, np.concatenate([np.asarray(head, np.float64), np.asarray(body, np.float64)])


def pack_chart(chart: object) -> tuple[int, FloatArray]:
    """``(kind, table)`` of a chart (layouts in the module docstring).

    :raises KinematicsError: a chart or radius type without a compiled kind.
    """
    if isinstance(chart, TubeChart):
        return _pack_tube(chart)
    if isinstance(chart, RadialChart):
        return _pack_radial(chart)
    raise KinematicsError(
        f"no compiled chart kind for {type(chart).__name__}: supported are TubeChart and "
        "RadialChart"
    )
