"""Compiled (numba) fixed-step RK4 of the paper's model: chart states and quaternion poses.

- :func:`chart_rk4` / :func:`pose_rk4` (+ one-state forms): checked entry kernels of
  :func:`rolling_env.kinematics.rk4_step` / :func:`~rolling_env.kinematics.rk4_step_pose`;
- :func:`pose_rk4_tracked`: the unchecked, blocked pose RK4 of the envs' hot loop, which
  carries each pose's contact terms (:data:`~.compiled_surface.N_TERMS`) between steps and
  isolates rows whose step is not finite.

Inputs are held constant over a step (zero-order hold).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from rolling_env.kinematics.compiled_surface import (
    N_TERMS,
    NON_FINITE,
    OK,
    TERM_COS_U,
    TERM_R,
    TERM_R_U,
    TERM_R_UU,
    TERM_SIN_U,
    all_finite,
    check_inputs,
    check_one,
    contact_terms,
    kernel,
    section_interval,
    unpack,
)
from rolling_env.kinematics.paper_rhs import chart_rhs, pose_rates

FloatArray = NDArray[np.float64]


@kernel
def _chart_rk4_row(
    x0: float,
    x1: float,
    x2: float,
    x3: float,
    x4: float,
    w_x: float,
    w_y: float,
    w_z: float,
    v_x: float,
    v_y: float,
    breaks: FloatArray,
    table: FloatArray,
    params: FloatArray,
    substeps: int,
) -> tuple[float, float, float, float, float]:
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


@kernel
def chart_rk4(
    states: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    substeps: int,
    check_range: bool,
    out: FloatArray,
) -> tuple[int, int]:
    """``substeps`` classical RK4 steps of size ``params[2] / substeps`` for states (B, 5).

    Inputs are held constant over the step (zero-order hold). ``out`` may alias ``states``.
    """
    breaks, table, params = unpack(surf)
    for b in range(states.shape[0]):
        status = check_inputs(states, omega, slip, b, params, check_range)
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
        if not all_finite(y):
            return NON_FINITE, b
    return OK, -1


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


@kernel
def _wrap_angle(u: float) -> float:
    """``u`` wrapped to [-pi, pi)."""
    if -math.pi <= u < math.pi:
        return u
    return u - 2.0 * math.pi * np.floor((u + math.pi) / (2.0 * math.pi))  # float floor


@kernel
def _sincos_small(d: float) -> tuple[float, float]:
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


@kernel
def _block_coefficients(
    n: int,
    v: FloatArray,
    breaks: FloatArray,
    table: FloatArray,
    out: FloatArray,
    interval: NDArray[np.int64],
    offset: FloatArray,
) -> None:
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


@kernel
def _block_fourier(n: int, coef: FloatArray, work: FloatArray) -> None:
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


@kernel
def _block_stage(
    n: int, scale: float, weight: float, coef: FloatArray, work: FloatArray, rs: float
) -> None:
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
        k = pose_rates(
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


@kernel
def _pose_rk4_block(
    poses: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    first: int,
    n: int,
    terms: FloatArray,
    breaks: FloatArray,
    table: FloatArray,
    params: FloatArray,
    substeps: int,
    wrap: bool,
    work: FloatArray,
    coef: FloatArray,
    interval: NDArray[np.int64],
    out: FloatArray,
    failed: NDArray[np.bool_],
) -> int:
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


@kernel
def _pose_rk4_blocks(
    poses: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    substeps: int,
    wrap: bool,
    terms: FloatArray,
    out: FloatArray,
    failed: NDArray[np.bool_],
) -> int:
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


@kernel
def pose_rk4_tracked(
    poses: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    substeps: int,
    terms: FloatArray,
    out: FloatArray,
    failed: NDArray[np.bool_],
) -> int:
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


@kernel
def pose_rk4(
    poses: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    substeps: int,
    check_range: bool,
    out: FloatArray,
) -> tuple[int, int]:
    """RK4 for poses (B, 6); the quaternion is renormalised after every substep."""
    params = unpack(surf)[2]
    for b in range(poses.shape[0]):
        status = check_inputs(poses, omega, slip, b, params, check_range)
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


@kernel
def chart_rk4_one(
    x: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    substeps: int,
    check_range: bool,
    out: FloatArray,
) -> tuple[int, int]:
    """:func:`chart_rk4` for one state: x (5,), omega (3,), slip (2,), out (5,)."""
    breaks, table, params = unpack(surf)
    status = check_one(x, omega, slip, params, check_range)
    if status != OK:
        return status, 0
    y = _chart_rk4_row(
        x[0], x[1], x[2], x[3], x[4], omega[0], omega[1], omega[2], slip[0], slip[1],
        breaks, table, params, substeps,
    )  # fmt: skip
    out[0], out[1], out[2], out[3], out[4] = y
    return (OK if all_finite(y) else NON_FINITE), 0


@kernel
def pose_rk4_one(
    x: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    substeps: int,
    check_range: bool,
    out: FloatArray,
) -> tuple[int, int]:
    """:func:`pose_rk4` for one pose: x (6,), omega (3,), slip (2,), out (6,)."""
    status, _ = pose_rk4(
        x.reshape((1, 6)), omega.reshape((1, 3)), slip.reshape((1, 2)), surf, substeps,
        check_range, out.reshape((1, 6)),
    )  # fmt: skip
    return status, 0
