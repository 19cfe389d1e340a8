"""Compiled (numba) right-hand sides of the paper's model (corrected Eq. 11-12).

The numpy reference is :mod:`rolling_env.kinematics.fields` (``chart_rhs``, ``pose_rhs``);
the tests check both agree. Scalar kernels (:func:`chart_rhs`, :func:`pose_rates`) are
shared by the batched entry kernels here and the RK4 kernels of
:mod:`rolling_env.kinematics.paper_rk4`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from rolling_env.kinematics.compiled_surface import (
    NON_FINITE,
    OK,
    check_inputs,
    kernel,
    radius_terms,
    unpack,
)
from rolling_env.kinematics.fields import SINGULAR_EPS

FloatArray = NDArray[np.float64]


@kernel
def chart_rhs(
    x0: float,
    x1: float,
    x2: float,
    x4: float,
    w_x: float,
    w_y: float,
    w_z: float,
    v_x: float,
    v_y: float,
    breaks: FloatArray,
    table: FloatArray,
    alpha: float,
    rs: float,
) -> tuple[float, float, float, float, float]:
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


@kernel
def pose_rates(
    r: float,
    r_u: float,
    r_uu: float,
    qw: float,
    qx: float,
    qy: float,
    qz: float,
    w_x: float,
    w_y: float,
    w_z: float,
    v_x: float,
    rs: float,
) -> tuple[float, float, float, float, float]:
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


@kernel
def pose_rhs(
    x0: float,
    x1: float,
    qw: float,
    qx: float,
    qy: float,
    qz: float,
    w_x: float,
    w_y: float,
    w_z: float,
    v_x: float,
    v_y: float,
    breaks: FloatArray,
    table: FloatArray,
    alpha: float,
    rs: float,
) -> tuple[float, float, float, float, float, float]:
    """Pose derivative (see fields.pose_rhs) at one pose; returns 6 floats."""
    r, r_u, r_uu = radius_terms(x0, x1, breaks, table)
    u_dot, dq0, dq1, dq2, dq3 = pose_rates(r, r_u, r_uu, qw, qx, qy, qz, w_x, w_y, w_z, v_x, rs)
    return u_dot, (rs * w_x - v_y) / alpha, dq0, dq1, dq2, dq3


@kernel
def chart_rhs_batch(
    states: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    check_range: bool,
    out: FloatArray,
) -> tuple[int, int]:
    """x_dot for states (B, 5); omega (B or 1, 3); slip (B or 1, 2); writes out (B, 5)."""
    breaks, table, params = unpack(surf)
    alpha, rs = params[0], params[1]
    for b in range(states.shape[0]):
        status = check_inputs(states, omega, slip, b, params, check_range)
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


@kernel
def pose_rhs_batch(
    poses: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    surf: FloatArray,
    check_range: bool,
    out: FloatArray,
) -> tuple[int, int]:
    """Pose derivative for poses (B, 6); writes out (B, 6)."""
    breaks, table, params = unpack(surf)
    alpha, rs = params[0], params[1]
    for b in range(poses.shape[0]):
        status = check_inputs(poses, omega, slip, b, params, check_range)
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
