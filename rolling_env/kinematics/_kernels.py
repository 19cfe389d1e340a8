"""Compiled (numba) kernels of the kinematics over FourierSurface coefficient tables.

These are the fast path of :mod:`rolling_env.kinematics.integrators`; the numpy functions of
:mod:`rolling_env.kinematics.fields` are the reference path and the tests check that both
agree. A surface is passed as ``breaks`` (K + 1,) and ``table`` (K, 4, 2n + 1): the
FourierSurface coefficient array transposed so one interval is contiguous; the entry kernels
take both, with ``[alpha, R_s, dt, v_min, v_max]``, packed in one array (:func:`pack_surface`).

Every kernel returns ``(status, row)``: status ``OK``, ``BAD_INPUT`` (a non-finite input in
row ``row``), ``OUT_OF_RANGE`` (``v_g`` of an input row outside ``[v_min, v_max]``) or
``NON_FINITE`` (the result of row ``row`` is not finite: a singularity was hit).
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba

    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - numba is a declared dependency
    numba = None
    NUMBA_AVAILABLE = False

OK, BAD_INPUT, OUT_OF_RANGE, NON_FINITE = 0, 1, 2, 3
SINGULAR_EPS = 1e-12
"""``|D| <= SINGULAR_EPS S1^(3/2)`` or ``|cos u_s| <= SINGULAR_EPS`` counts as singular."""


def _jit(function):
    if numba is None:  # pragma: no cover
        return function
    # error_model="numpy": a division by zero yields inf/NaN (caught by the status checks)
    # instead of raising ZeroDivisionError from inside the kernel.
    return numba.njit(cache=True, nogil=True, error_model="numpy")(function)


@_jit
def radius_terms(u, v, breaks, table):
    """R, R_u, R_uu at one (u, v); the interval index is clamped like FourierSurface's."""
    return radius_terms_sincos(math.sin(u), math.cos(u), v, breaks, table)


@_jit
def radius_terms_sincos(sin_u, cos_u, v, breaks, table):
    """:func:`radius_terms` for a caller that already has ``sin u`` and ``cos u``."""
    # interval: the largest k with breaks[k] <= v, clamped to [0, K - 1]. Fitted surfaces
    # have uniform breaks, so guess from the first spacing and search only if it is wrong.
    last = breaks.shape[0] - 2
    guess = (v - breaks[0]) / (breaks[1] - breaks[0])
    lo = 0 if guess < 0.0 else (last if guess >= last else int(guess))
    if not ((lo == 0 or breaks[lo] <= v) and (lo == last or v < breaks[lo + 1])):
        lo, hi = 0, last + 1
        while hi - lo > 1:
            mid = (lo + hi) >> 1
            if breaks[mid] <= v:
                lo = mid
            else:
                hi = mid
    c = table[lo]
    x = v - breaks[lo]
    n = (c.shape[1] - 1) // 2
    r = ((c[0, 0] * x + c[1, 0]) * x + c[2, 0]) * x + c[3, 0]
    r_u = 0.0
    r_uu = 0.0
    # sin(iu), cos(iu) by the Chebyshev recurrence f_(i+1) = 2 cos(u) f_i - f_(i-1)
    two_c1 = 2.0 * cos_u
    s_prev, s = 0.0, sin_u
    co_prev, co = 1.0, 0.5 * two_c1
    for i in range(1, n + 1):
        a = ((c[0, i] * x + c[1, i]) * x + c[2, i]) * x + c[3, i]
        b = ((c[0, n + i] * x + c[1, n + i]) * x + c[2, n + i]) * x + c[3, n + i]
        term = a * s + b * co
        r += term
        r_u += i * (a * co - b * s)
        r_uu -= i * i * term
        s_prev, s = s, two_c1 * s - s_prev
        co_prev, co = co, two_c1 * co - co_prev
    return r, r_u, r_uu


@_jit
def chart_rhs(x0, x1, x2, x4, w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs):
    """Corrected Eq. 11-12 at one state (``v_s`` does not enter); returns 5 floats."""
    r, r_u, r_uu = radius_terms(x0, x1, breaks, table)
    s1 = r * r + r_u * r_u
    s2 = r * r - r * r_uu + 2.0 * r_u * r_u
    s32 = s1 * math.sqrt(s1)
    d = rs * s2 + s32
    if abs(d) <= SINGULAR_EPS * s32:  # at D = 0: report it rather than return 1e16
        d = math.nan
    cos_us = math.cos(x2)
    if abs(cos_us) <= SINGULAR_EPS:  # at a sphere-chart pole
        cos_us = math.nan
    cp = math.cos(x4)
    sp = math.sin(x4)
    normal_rate = (s2 * v_x - s32 * w_y) / d
    v_s_dot = -(sp * normal_rate + cp * w_x) / cos_us
    return (
        -s1 * (rs * w_y + v_x) / d,
        (rs * w_x - v_y) / alpha,
        cp * normal_rate - sp * w_x,
        v_s_dot,
        w_z - math.sin(x2) * v_s_dot,
    )


@_jit
def pose_rhs(x0, x1, qw, qx, qy, qz, w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs):
    """Pose derivative (see fields.pose_rhs) at one pose; returns 6 floats."""
    r, r_u, r_uu = radius_terms(x0, x1, breaks, table)
    s1 = r * r + r_u * r_u
    s2 = r * r - r * r_uu + 2.0 * r_u * r_u
    s32 = s1 * math.sqrt(s1)
    d = rs * s2 + s32
    if abs(d) <= SINGULAR_EPS * s32:
        d = math.nan
    u_dot = -s1 * (rs * w_y + v_x) / d
    a_x = -w_x
    a_y = -w_y - (s2 / s1) * u_dot
    a_z = -w_z
    return (
        u_dot,
        (rs * w_x - v_y) / alpha,
        -0.5 * (a_x * qx + a_y * qy + a_z * qz),
        0.5 * (a_x * qw + a_y * qz - a_z * qy),
        0.5 * (a_y * qw + a_z * qx - a_x * qz),
        0.5 * (a_z * qw + a_x * qy - a_y * qx),
    )


@_jit
def unpack(surf):
    """``(breaks, table, params)`` views of a packed surface (see :func:`pack_surface`)."""
    k = int(surf[5])
    m = int(surf[6])
    breaks = surf[7 : 8 + k]
    table = surf[8 + k : 8 + k + 4 * k * m].reshape((k, 4, m))
    return breaks, table, surf[:5]


def pack_surface(
    breaks: np.ndarray, table: np.ndarray, alpha: float, sphere_radius: float, dt: float,
    v_range: tuple[float, float],
) -> np.ndarray:  # fmt: skip
    """One float64 array ``[alpha, R_s, dt, v_min, v_max, K, 2n + 1, breaks, table]``.

    Packing keeps the kernels' argument count (and numba's per-call dispatch cost) small.
    """
    k, _, m = table.shape
    head = [alpha, sphere_radius, dt, v_range[0], v_range[1], k, m]
    return np.concatenate([np.asarray(head, np.float64), breaks, table.ravel()])


@_jit
def _check_inputs(states, omega, slip, b, params, check_range):
    ok = True
    for j in range(states.shape[1]):
        ok = ok and math.isfinite(states[b, j])
    ib = b if omega.shape[0] > 1 else 0
    for j in range(3):
        ok = ok and math.isfinite(omega[ib, j])
    ib = b if slip.shape[0] > 1 else 0
    for j in range(2):
        ok = ok and math.isfinite(slip[ib, j])
    if not ok:
        return BAD_INPUT
    if check_range and not (params[3] <= states[b, 1] <= params[4]):
        return OUT_OF_RANGE
    return OK


@_jit
def chart_rhs_batch(states, omega, slip, surf, check_range, out):
    """x_dot for states (B, 5); omega (B or 1, 3); slip (B or 1, 2); writes out (B, 5)."""
    breaks, table, params = unpack(surf)
    alpha, rs = params[0], params[1]
    for b in range(states.shape[0]):
        status = _check_inputs(states, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        k = chart_rhs(
            states[b, 0], states[b, 1], states[b, 2], states[b, 4],
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, alpha, rs,
        )  # fmt: skip
        for j in range(5):
            out[b, j] = k[j]
            if not math.isfinite(k[j]):
                return NON_FINITE, b
    return OK, -1


@_jit
def pose_rhs_batch(poses, omega, slip, surf, check_range, out):
    """Pose derivative for poses (B, 6); writes out (B, 6)."""
    breaks, table, params = unpack(surf)
    alpha, rs = params[0], params[1]
    for b in range(poses.shape[0]):
        status = _check_inputs(poses, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        k = pose_rhs(
            poses[b, 0], poses[b, 1], poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5],
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, alpha, rs,
        )  # fmt: skip
        for j in range(6):
            out[b, j] = k[j]
            if not math.isfinite(k[j]):
                return NON_FINITE, b
    return OK, -1


@_jit
def _chart_rk4_row(x0, x1, x2, x3, x4, w_x, w_y, w_z, v_x, v_y, breaks, table, params, substeps):
    """``substeps`` RK4 steps of one chart state; returns the 5 new components."""
    alpha, rs = params[0], params[1]
    h = params[2] / substeps
    g = 0.5 * h
    s = h / 6.0
    for _ in range(substeps):
        a0, a1, a2, a3, a4 = chart_rhs(
            x0, x1, x2, x4, w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs
        )
        b0, b1, b2, b3, b4 = chart_rhs(
            x0 + g * a0, x1 + g * a1, x2 + g * a2, x4 + g * a4,
            w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs,
        )  # fmt: skip
        c0, c1, c2, c3, c4 = chart_rhs(
            x0 + g * b0, x1 + g * b1, x2 + g * b2, x4 + g * b4,
            w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs,
        )  # fmt: skip
        d0, d1, d2, d3, d4 = chart_rhs(
            x0 + h * c0, x1 + h * c1, x2 + h * c2, x4 + h * c4,
            w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs,
        )  # fmt: skip
        x0 += s * (a0 + 2.0 * (b0 + c0) + d0)
        x1 += s * (a1 + 2.0 * (b1 + c1) + d1)
        x2 += s * (a2 + 2.0 * (b2 + c2) + d2)
        x3 += s * (a3 + 2.0 * (b3 + c3) + d3)
        x4 += s * (a4 + 2.0 * (b4 + c4) + d4)
    return x0, x1, x2, x3, x4


@_jit
def _pose_rk4_row(x0, x1, q0, q1, q2, q3, w_x, w_y, w_z, v_x, v_y, breaks, table, params, substeps):
    """``substeps`` RK4 steps of one pose, renormalising the quaternion after each."""
    alpha, rs = params[0], params[1]
    h = params[2] / substeps
    g = 0.5 * h
    s = h / 6.0
    for _ in range(substeps):
        a = pose_rhs(x0, x1, q0, q1, q2, q3, w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs)
        k = pose_rhs(
            x0 + g * a[0], x1 + g * a[1], q0 + g * a[2], q1 + g * a[3], q2 + g * a[4],
            q3 + g * a[5], w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs,
        )  # fmt: skip
        m = pose_rhs(
            x0 + g * k[0], x1 + g * k[1], q0 + g * k[2], q1 + g * k[3], q2 + g * k[4],
            q3 + g * k[5], w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs,
        )  # fmt: skip
        e = pose_rhs(
            x0 + h * m[0], x1 + h * m[1], q0 + h * m[2], q1 + h * m[3], q2 + h * m[4],
            q3 + h * m[5], w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs,
        )  # fmt: skip
        x0 += s * (a[0] + 2.0 * (k[0] + m[0]) + e[0])
        x1 += s * (a[1] + 2.0 * (k[1] + m[1]) + e[1])
        q0 += s * (a[2] + 2.0 * (k[2] + m[2]) + e[2])
        q1 += s * (a[3] + 2.0 * (k[3] + m[3]) + e[3])
        q2 += s * (a[4] + 2.0 * (k[4] + m[4]) + e[4])
        q3 += s * (a[5] + 2.0 * (k[5] + m[5]) + e[5])
        norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        q0 /= norm
        q1 /= norm
        q2 /= norm
        q3 /= norm
    return x0, x1, q0, q1, q2, q3


@_jit
def _all_finite(values):
    for value in values:  # noqa: SIM110 (numba cannot compile all() of a generator)
        if not math.isfinite(value):
            return False
    return True


@_jit
def chart_rk4(states, omega, slip, surf, substeps, check_range, out):
    """``substeps`` classical RK4 steps of size ``params[2] / substeps`` for states (B, 5).

    Inputs are held constant over the step (zero-order hold). ``out`` may alias ``states``.
    """
    breaks, table, params = unpack(surf)
    for b in range(states.shape[0]):
        status = _check_inputs(states, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        y = _chart_rk4_row(
            states[b, 0], states[b, 1], states[b, 2], states[b, 3], states[b, 4],
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, params, substeps,
        )  # fmt: skip
        out[b, 0], out[b, 1], out[b, 2], out[b, 3], out[b, 4] = y
        if not _all_finite(y):
            return NON_FINITE, b
    return OK, -1


@_jit
def pose_rk4(poses, omega, slip, surf, substeps, check_range, out):
    """RK4 for poses (B, 6); the quaternion is renormalised after every substep."""
    breaks, table, params = unpack(surf)
    for b in range(poses.shape[0]):
        status = _check_inputs(poses, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        y = _pose_rk4_row(
            poses[b, 0], poses[b, 1], poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5],
            omega[iw, 0], omega[iw, 1], omega[iw, 2], slip[iv, 0], slip[iv, 1],
            breaks, table, params, substeps,
        )  # fmt: skip
        out[b, 0], out[b, 1], out[b, 2], out[b, 3], out[b, 4], out[b, 5] = y
        if not _all_finite(y):
            return NON_FINITE, b
    return OK, -1


@_jit
def _check_one(x, omega, slip, params, check_range):
    if not (_all_finite(x) and _all_finite(omega) and _all_finite(slip)):
        return BAD_INPUT
    if check_range and not (params[3] <= x[1] <= params[4]):
        return OUT_OF_RANGE
    return OK


@_jit
def chart_rk4_one(x, omega, slip, surf, substeps, check_range, out):
    """:func:`chart_rk4` for one state: x (5,), omega (3,), slip (2,), out (5,)."""
    breaks, table, params = unpack(surf)
    status = _check_one(x, omega, slip, params, check_range)
    if status != OK:
        return status, 0
    y = _chart_rk4_row(
        x[0], x[1], x[2], x[3], x[4], omega[0], omega[1], omega[2], slip[0], slip[1],
        breaks, table, params, substeps,
    )  # fmt: skip
    out[0], out[1], out[2], out[3], out[4] = y
    return (OK if _all_finite(y) else NON_FINITE), 0


@_jit
def pose_rk4_one(x, omega, slip, surf, substeps, check_range, out):
    """:func:`pose_rk4` for one pose: x (6,), omega (3,), slip (2,), out (6,)."""
    breaks, table, params = unpack(surf)
    status = _check_one(x, omega, slip, params, check_range)
    if status != OK:
        return status, 0
    y = _pose_rk4_row(
        x[0], x[1], x[2], x[3], x[4], x[5], omega[0], omega[1], omega[2], slip[0], slip[1],
        breaks, table, params, substeps,
    )  # fmt: skip
    out[0], out[1], out[2], out[3], out[4], out[5] = y
    return (OK if _all_finite(y) else NON_FINITE), 0


def fourier_tables(surface: object) -> tuple[np.ndarray, np.ndarray] | None:
    """``(breaks, table)`` of a surface whose radius is the stock FourierSurface evaluation.

    Returns None for other surfaces (analytic test surfaces, or a subclass that overrides the
    radius evaluation), which then take the numpy path.
    """
    from rolling_env.surfaces import FourierSurface

    if not isinstance(surface, FourierSurface):
        return None
    cls = type(surface)
    for name in ("radius", "radius_derivatives", "fourier_coefficients"):
        if getattr(cls, name) is not getattr(FourierSurface, name):
            return None
    breaks = np.ascontiguousarray(surface.breaks, dtype=np.float64)
    table = np.ascontiguousarray(np.transpose(surface.coefficients, (1, 0, 2)), dtype=np.float64)
    return breaks, table
