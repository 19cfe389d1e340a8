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
    return numba.njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})(function)


@_jit
def radius_terms(u, v, breaks, table):
    """R, R_u, R_uu at one (u, v); the interval index is clamped like FourierSurface's."""
    return radius_terms_sincos(math.sin(u), math.cos(u), v, breaks, table)


@_jit
def section_interval(v, breaks):
    """The largest k with ``breaks[k] <= v``, clamped to [0, K - 1] (FourierSurface's rule)."""
    # Fitted surfaces have uniform breaks: guess from the first spacing, search if wrong.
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
    return lo


@_jit
def radius_terms_sincos(sin_u, cos_u, v, breaks, table):
    """:func:`radius_terms` for a caller that already has ``sin u`` and ``cos u``."""
    lo = section_interval(v, breaks)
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
def section_coefficients(v, breaks, table, out):
    """Fourier coefficients ``[a0, a1..an, b1..bn]`` of the section at ``v`` into out (2n+1,).

    With :func:`fourier_radius` this is :func:`radius_terms_sincos` split in two, for
    callers that evaluate several ``u`` on one section (the same float operations).
    """
    lo = section_interval(v, breaks)
    c = table[lo]
    x = v - breaks[lo]
    for i in range(out.shape[0]):
        out[i] = ((c[0, i] * x + c[1, i]) * x + c[2, i]) * x + c[3, i]


@_jit
def fourier_radius(sin_u, cos_u, coef):
    """R, R_u, R_uu at ``u`` from a section's coefficients (see :func:`section_coefficients`)."""
    n = (coef.shape[0] - 1) // 2
    r = coef[0]
    r_u = 0.0
    r_uu = 0.0
    two_c1 = 2.0 * cos_u
    s_prev, s = 0.0, sin_u
    co_prev, co = 1.0, 0.5 * two_c1
    for i in range(1, n + 1):
        a = coef[i]
        b = coef[n + i]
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
def _pose_rates(r, r_u, r_uu, qw, qx, qy, qz, w_x, w_y, w_z, v_x, rs):
    """``u_g`` rate and quaternion rate of a pose from the radius terms at its contact."""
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
        -0.5 * (a_x * qx + a_y * qy + a_z * qz),
        0.5 * (a_x * qw + a_y * qz - a_z * qy),
        0.5 * (a_y * qw + a_z * qx - a_x * qz),
        0.5 * (a_z * qw + a_x * qy - a_y * qx),
    )


@_jit
def pose_rhs(x0, x1, qw, qx, qy, qz, w_x, w_y, w_z, v_x, v_y, breaks, table, alpha, rs):
    """Pose derivative (see fields.pose_rhs) at one pose; returns 6 floats."""
    r, r_u, r_uu = radius_terms(x0, x1, breaks, table)
    u_dot, dq0, dq1, dq2, dq3 = _pose_rates(r, r_u, r_uu, qw, qx, qy, qz, w_x, w_y, w_z, v_x, rs)
    return u_dot, (rs * w_x - v_y) / alpha, dq0, dq1, dq2, dq3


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


# Columns of the contact terms carried by :func:`pose_rk4_tracked`.
TERM_R, TERM_R_U, TERM_R_UU, TERM_SIN_U, TERM_COS_U = range(5)
N_TERMS = 5

BLOCK = 64
"""Poses advanced together by the pose RK4: the stages of different rows are independent,
so stepping a block stage by stage keeps the CPU pipeline full where one row at a time
would wait on each stage's chain of dependent operations (about 2x faster here)."""

# Rows of the pose RK4's (N_WORK, BLOCK) work array: per pose of a block, the pose, its
# inputs, the radius terms and trig of the current stage, the Chebyshev recurrence, the
# trig of the substep's start angle, the current stage's rates (5: u_g and quaternion),
# their RK4 weighted sum and the offsets of the stage v_g in their spline intervals.
(_X0, _X1, _Q0, _Q1, _Q2, _Q3, _WX, _WY, _WZ, _VX, _VDOT, _R, _RU, _RUU, _SIN, _COS) = range(16)
_S, _C, _S_PREV, _C_PREV, _SIN0, _COS0 = range(16, 22)
_RATES, _SUM, _OFFSET = 22, 27, 32
N_WORK = 33

SMALL_ANGLE = 0.5
"""Largest ``|d|`` (rad) for which :func:`_sincos_small` uses its series."""
# Taylor coefficients of sin(d) / d and cos(d) in d^2, to d^16: for |d| <= 0.5 the first
# omitted term is below 1e-20, far under the rounding of the result.
_SIN_SERIES = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 8))
_COS_SERIES = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(1, 9))


@_jit
def _wrap_angle(u):
    """``u`` wrapped to [-pi, pi)."""
    if -math.pi <= u < math.pi:
        return u
    return u - 2.0 * math.pi * np.floor((u + math.pi) / (2.0 * math.pi))  # float floor


@_jit
def contact_terms(poses, surf, out):
    """Contact terms of poses (B, 6) into out (B, 5): ``R, R_u, R_uu, sin u_g, cos u_g``."""
    breaks, table, _ = unpack(surf)
    for b in range(poses.shape[0]):
        sin_u, cos_u = math.sin(poses[b, 0]), math.cos(poses[b, 0])
        r, r_u, r_uu = radius_terms_sincos(sin_u, cos_u, poses[b, 1], breaks, table)
        out[b, TERM_R], out[b, TERM_R_U], out[b, TERM_R_UU] = r, r_u, r_uu
        out[b, TERM_SIN_U], out[b, TERM_COS_U] = sin_u, cos_u


@_jit
def _sincos_small(d):
    """``(sin d, cos d)``: a polynomial for ``|d| <= SMALL_ANGLE``, libm beyond.

    The stage angles of a step are the step's start angle plus a small increment, so their
    sines and cosines follow by angle addition from the start's, which the caller keeps:
    a few multiply-adds instead of two libm calls per stage.
    """
    if abs(d) > SMALL_ANGLE:
        return math.sin(d), math.cos(d)
    d2 = d * d
    s = _SIN_SERIES[6]
    for k in range(5, -1, -1):
        s = s * d2 + _SIN_SERIES[k]
    c = _COS_SERIES[7]
    for k in range(6, -1, -1):
        c = c * d2 + _COS_SERIES[k]
    return d + d * d2 * s, 1.0 + d2 * c


@_jit
def _block_coefficients(n, v, breaks, table, out, interval, offset):
    """:func:`section_coefficients` at ``v[j]`` into ``out[:, j]`` for ``j < n``.

    ``interval`` (int) and ``offset`` are (BLOCK,) scratch. Harmonic-major, so each inner
    loop runs over the rows of the block (contiguous stores, vectorisable).
    """
    for j in range(n):
        interval[j] = section_interval(v[j], breaks)
        offset[j] = v[j] - breaks[interval[j]]
    for i in range(out.shape[0]):
        row = out[i]
        for j in range(n):
            c = table[interval[j]]
            x = offset[j]
            row[j] = ((c[0, i] * x + c[1, i]) * x + c[2, i]) * x + c[3, i]


@_jit
def _block_fourier(n, coef, work):
    """:func:`fourier_radius` for ``j < n``: trig rows ``_SIN/_COS`` -> rows ``_R.._RUU``."""
    harmonics = (coef.shape[0] - 1) // 2
    r, r_u, r_uu = work[_R], work[_RU], work[_RUU]
    s, co, s_prev, co_prev = work[_S], work[_C], work[_S_PREV], work[_C_PREV]
    for j in range(n):
        r[j] = coef[0, j]
        r_u[j] = 0.0
        r_uu[j] = 0.0
        s_prev[j] = 0.0
        s[j] = work[_SIN, j]
        co_prev[j] = 1.0
        co[j] = work[_COS, j]
    for i in range(1, harmonics + 1):
        a_row = coef[i]
        b_row = coef[harmonics + i]
        for j in range(n):
            a = a_row[j]
            b = b_row[j]
            term = a * s[j] + b * co[j]
            r[j] += term
            r_u[j] += i * (a * co[j] - b * s[j])
            r_uu[j] -= i * i * term
            two_c1 = 2.0 * work[_COS, j]
            s_next = two_c1 * s[j] - s_prev[j]
            co_next = two_c1 * co[j] - co_prev[j]
            s_prev[j] = s[j]
            s[j] = s_next
            co_prev[j] = co[j]
            co[j] = co_next


@_jit
def _block_stage(n, scale, weight, coef, work, rs):
    """One RK4 stage at ``pose + scale * rates`` (rates of the previous stage).

    Evaluates the radius there (skipped for ``scale == 0``: rows ``_R.._RUU`` already hold
    it), overwrites the rates and adds ``weight * rates`` to the weighted sum.
    """
    if scale != 0.0:
        for j in range(n):  # at u = u_0 + d, by angle addition from u_0's sin and cos
            sin_d, cos_d = _sincos_small(scale * work[_RATES, j])
            sin_0, cos_0 = work[_SIN0, j], work[_COS0, j]
            work[_SIN, j] = sin_0 * cos_d + cos_0 * sin_d
            work[_COS, j] = cos_0 * cos_d - sin_0 * sin_d
        _block_fourier(n, coef, work)
    for j in range(n):
        k = _pose_rates(
            work[_R, j], work[_RU, j], work[_RUU, j],
            work[_Q0, j] + scale * work[_RATES + 1, j],
            work[_Q1, j] + scale * work[_RATES + 2, j],
            work[_Q2, j] + scale * work[_RATES + 3, j],
            work[_Q3, j] + scale * work[_RATES + 4, j],
            work[_WX, j], work[_WY, j], work[_WZ, j], work[_VX, j], rs,
        )  # fmt: skip
        for c in range(5):
            work[_RATES + c, j] = k[c]
            if weight == 1.0 and scale == 0.0:
                work[_SUM + c, j] = k[c]
            else:
                work[_SUM + c, j] += weight * k[c]


@_jit
def _pose_rk4_block(
    poses, omega, slip, first, n, terms, breaks, table, params, substeps, wrap, work, coef,
    interval, out, failed,
):  # fmt: skip
    """RK4 of poses ``first .. first + n - 1`` (n <= BLOCK); see :func:`pose_rk4_tracked`.

    ``v_g`` moves at the constant rate ``(R_s w_x - v_y) / alpha`` over a step, so it is
    advanced exactly and the section coefficients are evaluated at two ``v`` per substep
    (mid-step, shared by stages 2 and 3, and end, used by stage 4 and the next substep).
    ``coef`` (3, 2n + 1, BLOCK) holds them; ``interval`` (BLOCK,) is integer scratch.
    """
    alpha, rs = params[0], params[1]
    h = params[2] / substeps
    g = 0.5 * h
    sixth = h / 6.0
    for j in range(n):
        b = first + j
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        for c in range(6):
            work[_X0 + c, j] = poses[b, c]
        work[_WX, j], work[_WY, j], work[_WZ, j] = omega[iw, 0], omega[iw, 1], omega[iw, 2]
        work[_VX, j] = slip[iv, 0]
        work[_VDOT, j] = (rs * omega[iw, 0] - slip[iv, 1]) / alpha
        work[_R, j], work[_RU, j], work[_RUU, j] = terms[b, 0], terms[b, 1], terms[b, 2]
        work[_SIN0, j], work[_COS0, j] = terms[b, TERM_SIN_U], terms[b, TERM_COS_U]
        for c in range(5):  # stage 1 reads ``pose + 0 * rates``: no garbage (NaN) there
            work[_RATES + c, j] = 0.0
    i_start, i_mid, i_end = 0, 1, 2
    v_stage = work[_SIN]  # scratch for the stage v_g values before trig overwrites it
    for step in range(substeps):
        for j in range(n):
            v_stage[j] = work[_X1, j] + g * work[_VDOT, j]
        _block_coefficients(n, v_stage, breaks, table, coef[i_mid], interval, work[_OFFSET])
        for j in range(n):
            v_stage[j] = work[_X1, j] + h * work[_VDOT, j]
        _block_coefficients(n, v_stage, breaks, table, coef[i_end], interval, work[_OFFSET])
        if step > 0:
            for j in range(n):
                work[_SIN0, j] = work[_SIN, j] = math.sin(work[_X0, j])
                work[_COS0, j] = work[_COS, j] = math.cos(work[_X0, j])
            _block_fourier(n, coef[i_start], work)
        _block_stage(n, 0.0, 1.0, coef[i_start], work, rs)
        _block_stage(n, g, 2.0, coef[i_mid], work, rs)
        _block_stage(n, g, 2.0, coef[i_mid], work, rs)
        _block_stage(n, h, 1.0, coef[i_end], work, rs)
        for j in range(n):
            work[_X0, j] += sixth * work[_SUM, j]
            work[_X1, j] += h * work[_VDOT, j]
            q0 = work[_Q0, j] + sixth * work[_SUM + 1, j]
            q1 = work[_Q1, j] + sixth * work[_SUM + 2, j]
            q2 = work[_Q2, j] + sixth * work[_SUM + 3, j]
            q3 = work[_Q3, j] + sixth * work[_SUM + 4, j]
            norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            work[_Q0, j] = q0 / norm
            work[_Q1, j] = q1 / norm
            work[_Q2, j] = q2 / norm
            work[_Q3, j] = q3 / norm
        i_start, i_end = i_end, i_start
    for j in range(n):
        u = work[_X0, j]
        if wrap:
            u = _wrap_angle(u)
            work[_X0, j] = u
        work[_SIN, j] = math.sin(u)
        work[_COS, j] = math.cos(u)
    _block_fourier(n, coef[i_start], work)
    n_failed = 0
    for j in range(n):
        b = first + j
        finite = True
        for c in range(6):
            finite = finite and math.isfinite(work[_X0 + c, j])
        failed[b] = not finite
        if not finite:
            n_failed += 1
            for c in range(6):
                out[b, c] = poses[b, c]
            continue
        for c in range(6):
            out[b, c] = work[_X0 + c, j]
        terms[b, TERM_R], terms[b, TERM_R_U] = work[_R, j], work[_RU, j]
        terms[b, TERM_R_UU] = work[_RUU, j]
        terms[b, TERM_SIN_U], terms[b, TERM_COS_U] = work[_SIN, j], work[_COS, j]
    return n_failed


@_jit
def _pose_rk4_blocks(poses, omega, slip, surf, substeps, wrap, terms, out, failed):
    breaks, table, params = unpack(surf)
    width = min(BLOCK, poses.shape[0])  # small scratch for one pose (the single env)
    work = np.empty((N_WORK, width))
    coef = np.empty((3, table.shape[2], width))
    interval = np.empty(width, dtype=np.int64)
    n_failed = 0
    for first in range(0, poses.shape[0], width):
        n = min(width, poses.shape[0] - first)
        n_failed += _pose_rk4_block(
            poses, omega, slip, first, n, terms, breaks, table, params, substeps, wrap,
            work, coef, interval, out, failed,
        )  # fmt: skip
    return n_failed


@_jit
def pose_rk4_tracked(poses, omega, slip, surf, substeps, terms, out, failed):
    """RK4 of poses (B, 6) for a caller that keeps their contact terms; unchecked.

    The inputs are the caller's contract (finite, shapes as :func:`pose_rk4`; ``out`` may
    be ``poses``: each block of rows is read before any of it is written). ``terms``
    (B, 5) holds the :func:`contact_terms` of ``poses`` on entry and of ``out`` on exit, so
    the radius at the start of a step is not evaluated again. ``out[:, 0]`` is ``u_g``
    wrapped to [-pi, pi). A row whose step is not finite (it met ``D = 0``) keeps its pose
    and terms and gets ``failed[b] = True``, the others False. Returns the number of
    failed rows.
    """
    return _pose_rk4_blocks(poses, omega, slip, surf, substeps, True, terms, out, failed)


@_jit
def pose_rk4(poses, omega, slip, surf, substeps, check_range, out):
    """RK4 for poses (B, 6); the quaternion is renormalised after every substep."""
    params = unpack(surf)[2]
    for b in range(poses.shape[0]):
        status = _check_inputs(poses, omega, slip, b, params, check_range)
        if status != OK:
            return status, b
    terms = np.empty((poses.shape[0], N_TERMS))
    contact_terms(poses, surf, terms)
    failed = np.empty(poses.shape[0], dtype=np.bool_)
    if _pose_rk4_blocks(poses, omega, slip, surf, substeps, False, terms, out, failed):
        for b in range(poses.shape[0]):
            if failed[b]:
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
    status, _ = pose_rk4(
        x.reshape((1, 6)), omega.reshape((1, 3)), slip.reshape((1, 2)), surf, substeps,
        check_range, out.reshape((1, 6)),
    )  # fmt: skip
    return status, 0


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
