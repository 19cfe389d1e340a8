"""Compiled (numba) kernels of the exact model (:mod:`rolling_env.kinematics.exact`).

The numpy functions of :mod:`~rolling_env.kinematics.exact` are the reference; these kernels
compute the same numbers (tested to ~1e-12) from coefficient tables, for the batched RK4.
A surface is packed (:func:`pack_exact_surface`) into one float64 array::

    [alpha, R_s, dt, v_min, v_max, K, 2n + 1, J, breaks (K + 1), table (K, 4, 2n + 1),
     skeleton_breaks (J + 1), skeleton_table (J, 4, 6)]

``table`` is the Fourier radius table of ``coefficient_tables()``
(interval-major); ``skeleton_table`` holds, per interval of the skeleton spline (in v), the
cubic coefficients (highest power first) of the skeleton point ``C(v)`` (columns 0-2) and of
the un-normalised section normal ``m(v)`` (3-5), stacked the same way
(``surface.skeleton_tables()``). From them the kernel builds ``T = C_v/|C_v|``,
``N = (m - (m . T) T)`` normalised, ``B = T x N`` and their v-derivatives up to order 2, then
``X_u, X_v, X_uu, X_uv, X_vv`` of ``X = C + R (cos u N + sin u B)``, exactly as the surfaces'
``embedding_derivatives``. States and status codes are those of
:mod:`rolling_env.kinematics.compiled_surface` (chart ``(B, 5)``, pose ``(B, 6)``; ``OK``,
``BAD_INPUT``, ``OUT_OF_RANGE``, ``NON_FINITE``).

3-vectors are passed as tuples of floats so that numba keeps them in registers.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba
import numpy as np

from rolling_env.kinematics.compiled_surface import (
    NON_FINITE,
    OK,
    TERM_COS_U,
    TERM_GEOMETRY,
    TERM_K_MAX,
    TERM_MARGIN,
    TERM_R,
    TERM_R_U,
    TERM_R_UU,
    TERM_SIN_U,
    all_finite,
    check_inputs,
    kernel,
    section_interval,
    surface_tables,
)
from rolling_env.kinematics.paper_rk4 import _sincos_small, _wrap_angle

if TYPE_CHECKING:
    from rolling_env.surfaces import SurfaceLike

SINGULAR_EPS = 1e-12
"""``|det(I + R_s K)| <= SINGULAR_EPS`` or ``|cos u_s| <= SINGULAR_EPS`` counts as singular
(the numpy reference's threshold)."""

__all__ = ["NON_FINITE", "OK"]


def _inline(function):
    """:func:`~rolling_env.kinematics.compiled_surface.kernel`, inlined into its callers.

    Used for everything the RK4 evaluates per stage (radius and skeleton jets, contact
    geometry, rates), whose many-float tuple results otherwise cross a call boundary at
    every stage. The pose RK4 row has a single call site of the surface (its stages run in
    a loop), so inlining costs one copy per entry kernel: ~1.2x faster than inlining only
    the geometry and rates (measured interleaved in one process). The 3-vector helpers
    (:func:`_dot`, :func:`_cross`, :func:`_lin`, :func:`_lin3`) are plain :func:`kernel`
    functions instead: LLVM inlines them into the same machine code (the kernels' results
    are bit for bit those of inlining them here, and as fast), while inlining their ~40
    call sites at the numba level made numba's inlining, typing and lowering passes take
    2-3 times longer (benchmarks/results/cold_start.md). So is :func:`_cubic`, compiled for
    its one signature when this module is imported (without it numba would compile it once
    per literal column index of its callers)."""
    return numba.njit(
        cache=True, nogil=True, error_model="numpy", fastmath={"contract"}, inline="always"
    )(function)


HEAD = 8  # [alpha, R_s, dt, v_min, v_max, K, 2n + 1, J]


# ----------------------------------------------------------------------------- 3-vectors
@kernel
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@kernel
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def _lin(s, a, t, b):
    """``s a + t b``."""
    return (s * a[0] + t * b[0], s * a[1] + t * b[1], s * a[2] + t * b[2])


@kernel
def _lin3(s, a, t, b, r, c):
    """``s a + t b + r c``."""
    return (
        s * a[0] + t * b[0] + r * c[0],
        s * a[1] + t * b[1] + r * c[1],
        s * a[2] + t * b[2] + r * c[2],
    )


@_inline
def _unit_jet(w0, w1, w2):
    """``n = w/|w|`` and its first two derivatives (see geometry.curve._unit_jet)."""
    rho = math.sqrt(_dot(w0, w0))
    n0 = _lin(1.0 / rho, w0, 0.0, w0)
    rho1 = _dot(n0, w1)
    n1 = _lin(1.0 / rho, w1, -rho1 / rho, n0)
    rho2 = _dot(n1, w1) + _dot(n0, w2)
    n2 = _lin3(1.0 / rho, w2, -2.0 * rho1 / rho, n1, -rho2 / rho, n0)
    return n0, n1, n2


# ----------------------------------------------------------------------------- geometry
@numba.njit(  # one signature: the column index is never a literal (see _inline)
    "UniTuple(float64, 4)(float64[:, ::1], int64, float64)",
    cache=True, nogil=True, error_model="numpy", fastmath={"contract"},
)  # fmt: skip
def _cubic(c, k, x):
    """Column ``k`` of a (4, M) cubic-coefficient block at offset ``x``: value, 1st-3rd
    derivatives."""
    return (
        ((c[0, k] * x + c[1, k]) * x + c[2, k]) * x + c[3, k],
        (3.0 * c[0, k] * x + 2.0 * c[1, k]) * x + c[2, k],
        6.0 * c[0, k] * x + 2.0 * c[1, k],
        6.0 * c[0, k],
    )


@kernel
def radius_jet(u, v, breaks, table):
    """``R, R_u, R_v, R_uu, R_uv, R_vv`` at one (u, v) (FourierSurface.radius_jet)."""
    return radius_jet_sincos(math.sin(u), math.cos(u), v, breaks, table)


@_inline
def radius_jet_sincos(sin_u, cos_u, v, breaks, table):
    """:func:`radius_jet` for a caller that has ``sin u`` and ``cos u``."""
    lo = section_interval(v, breaks)
    c = table[lo]
    x = v - breaks[lo]
    n = (c.shape[1] - 1) // 2
    r, r_v, r_vv, _ = _cubic(c, 0, x)
    r_u = 0.0
    r_uu = 0.0
    r_uv = 0.0
    two_c1 = 2.0 * cos_u
    s_prev, s = 0.0, sin_u
    co_prev, co = 1.0, cos_u
    for i in range(1, n + 1):
        a, a1, a2, _ = _cubic(c, i, x)
        b, b1, b2, _ = _cubic(c, n + i, x)
        term = a * s + b * co
        r += term
        r_u += i * (a * co - b * s)
        r_uu -= i * i * term
        r_v += a1 * s + b1 * co
        r_uv += i * (a1 * co - b1 * s)
        r_vv += a2 * s + b2 * co
        s_prev, s = s, two_c1 * s - s_prev
        co_prev, co = co, two_c1 * co - co_prev
    return r, r_u, r_v, r_uu, r_uv, r_vv


@_inline
def skeleton_jet(v, sk_breaks, sk_table):
    """``C, C_v, C_vv`` and ``N, N_v, N_vv``, ``B, B_v, B_vv`` at one v (tuples of 3-tuples)."""
    # Clamped to the curve's ends like SkeletonCurve (only reached by RK4 stages of a step
    # that leaves v_range).
    v = min(max(v, sk_breaks[0]), sk_breaks[sk_breaks.shape[0] - 1])
    lo = section_interval(v, sk_breaks)
    c = sk_table[lo]
    x = v - sk_breaks[lo]
    px, py, pz = _cubic(c, 0, x), _cubic(c, 1, x), _cubic(c, 2, x)
    mx, my, mz = _cubic(c, 3, x), _cubic(c, 4, x), _cubic(c, 5, x)
    c0 = (px[0], py[0], pz[0])
    c1 = (px[1], py[1], pz[1])
    c2 = (px[2], py[2], pz[2])
    c3 = (px[3], py[3], pz[3])
    m0 = (mx[0], my[0], mz[0])
    m1 = (mx[1], my[1], mz[1])
    m2 = (mx[2], my[2], mz[2])
    t0, t1, t2 = _unit_jet(c1, c2, c3)
    # w = m - (m . T) T and its derivatives (geometry.curve._reject_jet)
    q0 = _dot(m0, t0)
    q1 = _dot(m1, t0) + _dot(m0, t1)
    q2 = _dot(m2, t0) + 2.0 * _dot(m1, t1) + _dot(m0, t2)
    w0 = _lin(1.0, m0, -q0, t0)
    w1 = _lin3(1.0, m1, -q1, t0, -q0, t1)
    w2 = _lin3(1.0, m2, -q2, t0, -2.0 * q1, t1)
    w2 = _lin(1.0, w2, -q0, t2)
    n0, n1, n2 = _unit_jet(w0, w1, w2)
    b0 = _cross(t0, n0)
    b1 = _lin(1.0, _cross(t1, n0), 1.0, _cross(t0, n1))
    b2 = _lin3(1.0, _cross(t2, n0), 2.0, _cross(t1, n1), 1.0, _cross(t0, n2))
    return c0, c1, c2, n0, n1, n2, b0, b1, b2


@kernel
def contact_geometry(u, v, breaks, table, sk_breaks, sk_table):
    """``m11, m12, m22, k_xx, k_xy, k_yy, c_u, c_v`` at one contact (exact.contact_geometry)."""
    return contact_geometry_sincos(math.sin(u), math.cos(u), v, breaks, table, sk_breaks, sk_table)


@_inline
def contact_geometry_sincos(su, cu, v, breaks, table, sk_breaks, sk_table):
    """:func:`contact_geometry` for a caller that has ``sin u`` and ``cos u``."""
    jet = surface_jet(su, cu, v, breaks, table, sk_breaks, sk_table)
    return jet[3], jet[4], jet[5], jet[6], jet[7], jet[8], jet[9], jet[10]


@_inline
def surface_jet(su, cu, v, breaks, table, sk_breaks, sk_table):
    """``R, R_u, R_uu`` and the contact geometry ``m11, m12, m22, k_xx, k_xy, k_yy, c_u,
    c_v`` (exact.contact_geometry) at one contact with ``sin u = su``, ``cos u = cu``:
    everything the tracked stepper carries (:data:`N_JET` floats)."""
    radius, jet = tube_jet(su, cu, v, breaks, table, sk_breaks, sk_table)
    g = jet_geometry(jet[1], jet[2], jet[3], jet[4], jet[5])
    return radius[0], radius[1], radius[2], g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7]


@_inline
def tube_jet(su, cu, v, breaks, table, sk_breaks, sk_table):
    """``(R, R_u, R_uu)`` and the embedding jet ``(X, X_u, X_v, X_uu, X_uv, X_vv)`` (each a
    3-tuple, metres) of the Fourier tube at one ``(u, v)`` with ``sin u = su``,
    ``cos u = cu`` (FourierSurface.embedding_derivatives)."""
    r, r_u, r_v, r_uu, r_uv, r_vv = radius_jet_sincos(su, cu, v, breaks, table)
    c0, c1, c2, n0, n1, n2, b0, b1, b2 = skeleton_jet(v, sk_breaks, sk_table)
    jet = embed_section(su, cu, r, r_u, r_v, r_uu, r_uv, r_vv, c0, c1, c2, n0, n1, n2, b0, b1, b2)
    return (r, r_u, r_uu), jet


@_inline
def embed_section(su, cu, r, r_u, r_v, r_uu, r_uv, r_vv, c0, c1, c2, n0, n1, n2, b0, b1, b2):
    """``X = C + R e``, ``e = cos u N + sin u B``, and its derivatives ``(X, X_u, X_v,
    X_uu, X_uv, X_vv)`` at one point (surfaces.embed_sections): the radius jet, the
    skeleton ``C, C_v, C_vv`` and the section axes ``N``, ``B`` with two v-derivatives."""
    e0 = _lin(cu, n0, su, b0)
    e1 = _lin(cu, n1, su, b1)
    e2 = _lin(cu, n2, su, b2)
    f0 = _lin(-su, n0, cu, b0)  # e_u
    f1 = _lin(-su, n1, cu, b1)
    x = _lin(1.0, c0, r, e0)
    x_u = _lin(r_u, e0, r, f0)
    x_v = _lin3(1.0, c1, r_v, e0, r, e1)
    x_uu = _lin(r_uu - r, e0, 2.0 * r_u, f0)
    x_uv = _lin3(r_uv, e0, r_u, e1, r_v, f0)
    x_uv = _lin(1.0, x_uv, r, f1)
    x_vv = _lin3(1.0, c2, r_vv, e0, 2.0 * r_v, e1)
    x_vv = _lin(1.0, x_vv, r, e2)
    return x, x_u, x_v, x_uu, x_uv, x_vv


@_inline
def jet_geometry(x_u, x_v, x_uu, x_uv, x_vv):
    """The contact geometry ``m11, m12, m22, k_xx, k_xy, k_yy, c_u, c_v`` and the frame
    rows ``x_g, y_g, z_g`` (3-tuples) of a chart's first and second derivatives at one
    point (exact.contact_geometry): the one definition for every chart kind."""
    m11 = math.sqrt(_dot(x_u, x_u))
    x_g = _lin(1.0 / m11, x_u, 0.0, x_u)
    z = _cross(x_u, x_v)
    z_g = _lin(1.0 / math.sqrt(_dot(z, z)), z, 0.0, z)
    y_g = _cross(z_g, x_g)
    m12 = _dot(x_v, x_g)
    m22 = _dot(x_v, y_g)
    ell = _dot(x_uu, z_g)
    eff = _dot(x_uv, z_g)
    enn = _dot(x_vv, z_g)
    p11, p12, p22 = 1.0 / m11, -m12 / (m11 * m22), 1.0 / m22
    k_xx = -ell * p11 * p11
    k_xy = -p11 * (ell * p12 + eff * p22)
    k_yy = -(ell * p12 * p12 + 2.0 * eff * p12 * p22 + enn * p22 * p22)
    c_u = _dot(y_g, x_uu) / m11
    c_v = _dot(y_g, x_uv) / m11
    return m11, m12, m22, k_xx, k_xy, k_yy, c_u, c_v, x_g, y_g, z_g


@_inline
def _contact_rates(su, cu, v, w_x, w_y, v_x, v_y, breaks, table, sk_breaks, sk_table, rs):
    """``u_dot, v_dot, a_x, a_y, b_x, b_y, spin`` (exact._contact_rates) at one contact with
    ``sin u_g = su``, ``cos u_g = cu``."""
    geometry = contact_geometry_sincos(su, cu, v, breaks, table, sk_breaks, sk_table)
    return _rates(geometry, w_x, w_y, v_x, v_y, rs)


@_inline
def _rates(geometry, w_x, w_y, v_x, v_y, rs):
    """:func:`_contact_rates` from the contact geometry (the last 8 floats of
    :func:`surface_jet`)."""
    m11, m12, m22, k_xx, k_xy, k_yy, c_u, c_v = geometry
    b_x = -rs * w_y - v_x
    b_y = rs * w_x - v_y
    a11, a12, a22 = 1.0 + rs * k_xx, rs * k_xy, 1.0 + rs * k_yy
    det = a11 * a22 - a12 * a12
    if abs(det) <= SINGULAR_EPS:
        det = math.nan
    a_x = (a22 * b_x - a12 * b_y) / det
    a_y = (a11 * b_y - a12 * b_x) / det
    v_dot = a_y / m22
    u_dot = (a_x - m12 * v_dot) / m11
    return u_dot, v_dot, a_x, a_y, b_x, b_y, c_u * u_dot + c_v * v_dot


@kernel
def chart_rhs(x0, x1, x2, x4, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs):
    """Exact chart-state derivative at one state (``v_s`` does not enter); 5 floats."""
    u_dot, v_dot, a_x, a_y, _, _, spin = _contact_rates(
        math.sin(x0), math.cos(x0), x1, w_x, w_y, v_x, v_y, breaks, table, sk_breaks, sk_table,
        rs,
    )  # fmt: skip
    cos_us = math.cos(x2)
    if abs(cos_us) <= SINGULAR_EPS:
        cos_us = math.nan
    cp, sp = math.cos(x4), math.sin(x4)
    s_x = a_x + v_x
    s_y = a_y + v_y
    v_s_dot = (-sp * s_x - cp * s_y) / (rs * cos_us)
    return (
        u_dot,
        v_dot,
        (cp * s_x - sp * s_y) / rs,
        v_s_dot,
        w_z - math.sin(x2) * v_s_dot + spin,
    )


@kernel
def pose_rhs(
    x0, x1, qw, qx, qy, qz, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs
):  # fmt: skip
    """Exact pose derivative at one pose; 6 floats (see exact.pose_derivative)."""
    return pose_rhs_sincos(
        math.sin(x0), math.cos(x0), x1, qw, qx, qy, qz, w_x, w_y, w_z, v_x, v_y,
        breaks, table, sk_breaks, sk_table, rs,
    )  # fmt: skip


@_inline
def pose_rhs_sincos(
    su, cu, x1, qw, qx, qy, qz, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs
):  # fmt: skip
    """:func:`pose_rhs` given ``sin u_g``, ``cos u_g`` instead of ``u_g``."""
    geometry = contact_geometry_sincos(su, cu, x1, breaks, table, sk_breaks, sk_table)
    return _pose_rates(geometry, qw, qx, qy, qz, w_x, w_y, w_z, v_x, v_y, rs)


@_inline
def _pose_rates(geometry, qw, qx, qy, qz, w_x, w_y, w_z, v_x, v_y, rs):
    """:func:`pose_rhs` from the contact geometry (8 floats, as :func:`_rates`)."""
    u_dot, v_dot, a_x, a_y, b_x, b_y, spin = _rates(geometry, w_x, w_y, v_x, v_y, rs)
    ax = -w_x + (b_y - a_y) / rs
    ay = -w_y - (b_x - a_x) / rs
    az = -w_z - spin
    return (
        u_dot,
        v_dot,
        -0.5 * (ax * qx + ay * qy + az * qz),
        0.5 * (ax * qw + ay * qz - az * qy),
        0.5 * (ay * qw + az * qx - ax * qz),
        0.5 * (az * qw + ax * qy - ay * qx),
    )


# ----------------------------------------------------------------------------- packing
def exact_tables(surface: SurfaceLike) -> tuple[np.ndarray, ...] | None:
    """``(breaks, table, skeleton_breaks, skeleton_table)`` or None (numpy path only).

    Only for surfaces whose radius is FourierSurface's stock evaluation and whose embedding
    is the stock assembly from ``skeleton_tables`` (FourierSurface, FittedSurface).
    """
    from rolling_env.surfaces import FourierSurface

    tables = surface_tables(surface)
    if tables is None or not isinstance(surface, FourierSurface):
        return None
    cls = type(surface)
    if cls.embedding_derivatives is not FourierSurface.embedding_derivatives:
        return None
    if _defining_class(cls, "skeleton_jet") is not _defining_class(cls, "skeleton_tables"):
        return None  # the tables would not describe the skeleton the surface evaluates
    sk_breaks, sk_table = surface.skeleton_tables()
    return (
        *tables,
        np.ascontiguousarray(sk_breaks, dtype=np.float64),
        np.ascontiguousarray(sk_table, dtype=np.float64),
    )


def _defining_class(cls: type, name: str) -> type | None:
    """The class of ``cls``'s MRO whose own namespace defines ``name``."""
    return next((k for k in cls.__mro__ if name in vars(k)), None)


def pack_exact_surface(
    tables: tuple[np.ndarray, ...], alpha: float, sphere_radius: float, dt: float,
    v_range: tuple[float, float],
) -> np.ndarray:  # fmt: skip
    """One float64 array holding the tables and parameters (layout: module docstring)."""
    breaks, table, sk_breaks, sk_table = tables
    k, _, m = table.shape
    head = [alpha, sphere_radius, dt, v_range[0], v_range[1], k, m, sk_table.shape[0]]
    return np.concatenate(
        [np.asarray(head, np.float64), breaks, table.ravel(), sk_breaks, sk_table.ravel()]
    )


@kernel
def unpack(surf):
    """``(breaks, table, skeleton_breaks, skeleton_table, params)`` views of a packed surface."""
    k = int(surf[5])
    m = int(surf[6])
    j = int(surf[7])
    start = HEAD
    breaks = surf[start : start + k + 1]
    start += k + 1
    table = surf[start : start + 4 * k * m].reshape((k, 4, m))
    start += 4 * k * m
    sk_breaks = surf[start : start + j + 1]
    start += j + 1
    sk_table = surf[start : start + 24 * j].reshape((j, 4, 6))
    return breaks, table, sk_breaks, sk_table, surf[:5]


# ----------------------------------------------------------------------------- batches
@kernel
def chart_rhs_batch(states, omega, slip, surf, check_range, out):
    """Exact ``x_dot`` for states (B, 5); omega (B|1, 3), slip (B|1, 2); out (B, 5)."""
    breaks, table, sk_breaks, sk_table, params = unpack(surf)
    rs = params[1]
    for b in range(states.shape[0]):
        status = check_inputs(states, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        k = chart_rhs(
            states[b, 0], states[b, 1], states[b, 2], states[b, 4],
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, sk_breaks, sk_table, rs,
        )  # fmt: skip
        for c in range(5):
            out[b, c] = k[c]
        if not all_finite(k):
            return NON_FINITE, b
    return OK, -1


@kernel
def pose_rhs_batch(poses, omega, slip, surf, check_range, out):
    """Exact pose derivative for poses (B, 6); out (B, 6)."""
    breaks, table, sk_breaks, sk_table, params = unpack(surf)
    rs = params[1]
    for b in range(poses.shape[0]):
        status = check_inputs(poses, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        k = pose_rhs(
            poses[b, 0], poses[b, 1], poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5],
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, sk_breaks, sk_table, rs,
        )  # fmt: skip
        for c in range(6):
            out[b, c] = k[c]
        if not all_finite(k):
            return NON_FINITE, b
    return OK, -1


@kernel
def chart_rk4(states, omega, slip, surf, substeps, check_range, out):
    """``substeps`` RK4 steps of size ``dt / substeps`` for states (B, 5); out may alias."""
    breaks, table, sk_breaks, sk_table, params = unpack(surf)
    rs = params[1]
    h = params[2] / substeps
    g = 0.5 * h
    sixth = h / 6.0
    for b in range(states.shape[0]):
        status = check_inputs(states, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        w_x, w_y, w_z = omega[iw, 0], omega[iw, 1], omega[iw, 2]
        v_x, v_y = slip[iv, 0], slip[iv, 1]
        x0, x1, x2, x3, x4 = states[b, 0], states[b, 1], states[b, 2], states[b, 3], states[b, 4]
        for _ in range(substeps):
            k1 = chart_rhs(
                x0, x1, x2, x4, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs
            )
            k2 = chart_rhs(
                x0 + g * k1[0], x1 + g * k1[1], x2 + g * k1[2], x4 + g * k1[4],
                w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs,
            )  # fmt: skip
            k3 = chart_rhs(
                x0 + g * k2[0], x1 + g * k2[1], x2 + g * k2[2], x4 + g * k2[4],
                w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs,
            )  # fmt: skip
            k4 = chart_rhs(
                x0 + h * k3[0], x1 + h * k3[1], x2 + h * k3[2], x4 + h * k3[4],
                w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs,
            )  # fmt: skip
            x0 += sixth * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
            x1 += sixth * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
            x2 += sixth * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
            x3 += sixth * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
            x4 += sixth * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
        out[b, 0], out[b, 1], out[b, 2], out[b, 3], out[b, 4] = x0, x1, x2, x3, x4
        if not all_finite((x0, x1, x2, x3, x4)):
            return NON_FINITE, b
    return OK, -1


@_inline
def _pose_rk4_row(
    y, su, cu, jet, carried, end_jet, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks,
    sk_table, params, substeps,
):  # fmt: skip
    """``substeps`` RK4 steps of one pose ``y`` (6-tuple); the quaternion is renormalised
    after every substep.

    ``su, cu`` are ``sin u_g, cos u_g`` of ``y``; if ``carried``, ``jet`` is
    :func:`surface_jet` there (the tracked stepper's terms), so the first stage evaluates
    no surface. The surface is evaluated at the three later stages of every substep and at
    the end of each substep (the next substep's first stage); with ``end_jet`` False the
    last of these (only the caller would use it) is skipped.

    The stages run in one loop with a single (inlined) call site of the surface and of the
    rates, so each is compiled once; the sums are formed in the order
    ``k1 + 2 (k2 + k3) + k4`` of the classical formula.

    :return: ``(y, su, cu, jet)`` after the step (``jet`` at ``y`` if ``end_jet``).
    """
    rs = params[1]
    h = params[2] / substeps
    g = 0.5 * h
    sixth = h / 6.0
    n_stages = 4 * substeps
    # Stage angles are u_0 + small increments: their sines and cosines by angle addition
    # from u_0's (one libm pair per substep instead of four).
    s0, c0 = su, cu
    z = y
    k1 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    mid = k1
    e = 0
    have = carried
    while True:
        if not have:
            jet = surface_jet(su, cu, z[1], breaks, table, sk_breaks, sk_table)
        have = False
        if e == n_stages:
            break
        geometry = (jet[3], jet[4], jet[5], jet[6], jet[7], jet[8], jet[9], jet[10])
        k = _pose_rates(geometry, z[2], z[3], z[4], z[5], w_x, w_y, w_z, v_x, v_y, rs)
        stage = e % 4
        e += 1
        if stage == 3:
            u = y[0] + sixth * (k1[0] + 2.0 * mid[0] + k[0])
            v = y[1] + sixth * (k1[1] + 2.0 * mid[1] + k[1])
            q0 = y[2] + sixth * (k1[2] + 2.0 * mid[2] + k[2])
            q1 = y[3] + sixth * (k1[3] + 2.0 * mid[3] + k[3])
            q2 = y[4] + sixth * (k1[4] + 2.0 * mid[4] + k[4])
            q3 = y[5] + sixth * (k1[5] + 2.0 * mid[5] + k[5])
            norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            y = (u, v, q0 / norm, q1 / norm, q2 / norm, q3 / norm)
            s0, c0 = math.sin(u), math.cos(u)
            su, cu = s0, c0
            z = y
            if e == n_stages and not end_jet:
                break
            continue
        if stage == 0:
            k1 = k
        elif stage == 1:
            mid = k
        else:
            mid = (
                mid[0] + k[0], mid[1] + k[1], mid[2] + k[2], mid[3] + k[3], mid[4] + k[4],
                mid[5] + k[5],
            )  # fmt: skip
        f = h if stage == 2 else g  # the next stage's offset along k
        sd, cd = _sincos_small(f * k[0])
        su, cu = s0 * cd + c0 * sd, c0 * cd - s0 * sd
        z = (
            y[0], y[1] + f * k[1], y[2] + f * k[2], y[3] + f * k[3], y[4] + f * k[4],
            y[5] + f * k[5],
        )  # fmt: skip
    return y, su, cu, jet


_NO_JET = (0.0,) * 11


@kernel
def _pose_rk4_plain(y, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, params,
                    substeps):  # fmt: skip
    """:func:`_pose_rk4_row` of a pose without carried terms; returns the new 6-tuple."""
    y, _, _, _ = _pose_rk4_row(
        y, math.sin(y[0]), math.cos(y[0]), _NO_JET, False, False, w_x, w_y, w_z, v_x, v_y,
        breaks, table, sk_breaks, sk_table, params, substeps,
    )  # fmt: skip
    return y


@kernel
def pose_rk4(poses, omega, slip, surf, substeps, check_range, out):
    """RK4 for poses (B, 6); the quaternion is renormalised after every substep."""
    breaks, table, sk_breaks, sk_table, params = unpack(surf)
    for b in range(poses.shape[0]):
        status = check_inputs(poses, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        y = _pose_rk4_plain(
            (poses[b, 0], poses[b, 1], poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5]),
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, sk_breaks, sk_table, params, substeps,
        )  # fmt: skip
        for c in range(6):
            out[b, c] = y[c]
        if not all_finite(y):
            return NON_FINITE, b
    return OK, -1


# ----------------------------------------------------------------------------- model seam
@_inline
def _write_terms(su, cu, jet, rs, out, b):
    """Contact terms (compiled_surface.N_TERMS layout) of one contact into ``out[b]``:
    ``R, R_u, R_uu, sin u, cos u``, ``TERM_MARGIN = R_s k_1`` and ``TERM_K_MAX = R_s k_2``
    (the principal curvatures, ``k_1 <= k_2``, as exact.principal_curvatures) and, from
    ``TERM_GEOMETRY`` on, the contact geometry of :func:`surface_jet` (what the tracked
    stepper's next first stage uses)."""
    k_xx, k_xy, k_yy = jet[6], jet[7], jet[8]
    half_trace = 0.5 * (k_xx + k_yy)
    radius = math.sqrt(0.25 * (k_xx - k_yy) ** 2 + k_xy * k_xy)
    out[b, TERM_R], out[b, TERM_R_U], out[b, TERM_R_UU] = jet[0], jet[1], jet[2]
    out[b, TERM_SIN_U], out[b, TERM_COS_U] = su, cu
    out[b, TERM_MARGIN] = rs * (half_trace - radius)
    out[b, TERM_K_MAX] = rs * (half_trace + radius)
    for c in range(8):
        out[b, TERM_GEOMETRY + c] = jet[3 + c]


@kernel
def contact_terms(poses, surf, out):
    """Contact terms of poses (B, 6) into out (B, N_TERMS), for the tracked stepper."""
    breaks, table, sk_breaks, sk_table, params = unpack(surf)
    for b in range(poses.shape[0]):
        su, cu = math.sin(poses[b, 0]), math.cos(poses[b, 0])
        jet = surface_jet(su, cu, poses[b, 1], breaks, table, sk_breaks, sk_table)
        _write_terms(su, cu, jet, params[1], out, b)


@kernel
def pose_rk4_tracked(poses, omega, slip, surf, substeps, terms, out, failed):
    """Unchecked RK4 of poses (B, 6) for a caller that carries their contact terms
    (B, N_TERMS) (paper_rk4.pose_rk4_tracked's contract); returns the number of failures.

    Inputs are the caller's contract (finite; omega (B|1, 3), slip (B|1, 2); ``out`` may be
    ``poses``). The step's first stage reads the surface geometry from ``terms`` instead of
    evaluating it; ``out[:, 0]`` is ``u_g`` wrapped to [-pi, pi) and the terms of the
    stepped rows are updated. A row whose step is not finite (it met ``D = 0``) keeps its
    pose and terms and gets ``failed[b] = True``, the others False."""
    breaks, table, sk_breaks, sk_table, params = unpack(surf)
    n_failed = 0
    for b in range(poses.shape[0]):
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        t = terms[b]
        y, su, cu, jet = _pose_rk4_row(
            (poses[b, 0], poses[b, 1], poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5]),
            t[TERM_SIN_U], t[TERM_COS_U], carried_jet(t), True, True,
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, sk_breaks, sk_table, params, substeps,
        )  # fmt: skip
        finite = all_finite(y) and all_finite(jet)
        failed[b] = not finite
        n_failed += finish_row(poses, out, terms, b, finite, y, su, cu, jet, params[1])
    return n_failed


@_inline
def carried_jet(t):
    """The :func:`surface_jet` a row ``t`` of contact terms carries (compiled_surface
    layout): what a tracked step's first stage uses instead of evaluating the surface."""
    return (
        t[TERM_R], t[TERM_R_U], t[TERM_R_UU], t[TERM_GEOMETRY], t[TERM_GEOMETRY + 1],
        t[TERM_GEOMETRY + 2], t[TERM_GEOMETRY + 3], t[TERM_GEOMETRY + 4],
        t[TERM_GEOMETRY + 5], t[TERM_GEOMETRY + 6], t[TERM_GEOMETRY + 7],
    )  # fmt: skip


@_inline
def finish_row(poses, out, terms, b, ok, y, su, cu, jet, rs):
    """Store tracked row ``b``'s step: if ``ok``, ``out[b] = y`` (``u_g`` wrapped to
    [-pi, pi)) and its terms from ``su, cu, jet``; else ``out[b] = poses[b]`` and the terms
    kept. Returns 0 if ``ok``, else 1 (a failed row)."""
    if not ok:
        for c in range(6):
            out[b, c] = poses[b, c]
        return 1
    out[b, 0] = _wrap_angle(y[0])
    for c in range(1, 6):
        out[b, c] = y[c]
    _write_terms(su, cu, jet, rs, terms, b)
    return 0


@kernel
def chart_rk4_one(x, omega, slip, surf, substeps, check_range, out):
    """:func:`chart_rk4` for one state: x (5,), omega (3,), slip (2,), out (5,)."""
    status, _ = chart_rk4(
        x.reshape((1, 5)), omega.reshape((1, 3)), slip.reshape((1, 2)), surf, substeps,
        check_range, out.reshape((1, 5)),
    )  # fmt: skip
    return status, 0


@kernel
def pose_rk4_one(x, omega, slip, surf, substeps, check_range, out):
    """:func:`pose_rk4` for one pose: x (6,), omega (3,), slip (2,), out (6,)."""
    status, _ = pose_rk4(
        x.reshape((1, 6)), omega.reshape((1, 3)), slip.reshape((1, 2)), surf, substeps,
        check_range, out.reshape((1, 6)),
    )  # fmt: skip
    return status, 0
