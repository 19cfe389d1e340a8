"""Error-controlled pose steps of the exact model: Dormand-Prince 5(4), compiled (numba).

One control step of length ``dt`` (the packed surface's) of every row is integrated in
adaptive substeps that end exactly at ``dt``; each row chooses its own substeps, so a row
that needs many does not change the others' results. The stepper is the embedded pair of
Dormand and Prince (RK5(4)7M, "DOPRI5", the method of scipy's ``RK45`` and MATLAB's
``ode45``): 7 stages, the last at the new point (first-same-as-last: 6 surface evaluations
per accepted substep), the 5th-order solution propagated (local extrapolation), the
difference to the embedded 4th-order one the error estimate.

**Error norm (metres).** For the difference ``e`` of the two solutions of a substep,

    err = sqrt(|J (e_u, e_v)|^2 + (2 R_s |e_q|)^2),

``|J (e_u, e_v)| = |M (e_u, e_v)|`` the displacement of the contact point on ``X`` (the
chart's metric ``M = [[m11, m12], [0, m22]]`` at the substep's start,
:class:`~rolling_env.kinematics.exact.ContactGeometry`) and ``2 |e_q|`` (quaternion
components) the sphere's rotation error to first order, so ``2 R_s |e_q|`` is the arc it
moves the sphere's material contact point by.

**Tolerance (metres per substep).** A substep is accepted when ``err <= tol``; otherwise it
is retried with a smaller step (the standard controller ``h (tol / err)^(1/5)``, safety
0.9, factors clipped to [0.2, 5]). The criterion is per substep, not per unit time: the
right-hand side jumps where the contact crosses a knot of the skeleton spline (its third
derivative enters ``N_vv``), and a substep across a jump errs by ``O(h)``, which an
allowance proportional to ``h`` could never meet; per substep, shrinking ``h`` does. A
control step of ``n`` accepted substeps thus has an estimated local error of at most
``n tol`` (n = 1 on smooth stretches at the recommended tolerances, see
benchmarks/results/step_control.md). The first trial of a control step is ``dt / n`` with
``n`` the row's accepted substeps in its previous one.

**Outcomes** (per row, :data:`~rolling_env.kinematics.compiled_surface.OK`,
``NON_FINITE``, :data:`~rolling_env.kinematics.compiled_surface.STEP_LIMIT`): a row whose
trial step is not finite (it met ``D = 0``) or that needs more than ``max_substeps`` trials
(accepted and rejected) keeps its pose and terms and is flagged ``failed`` (as the fixed
RK4's singular rows), with its status saying which.

The right-hand side is the one of :mod:`~rolling_env.kinematics.exact_kernels`
(``surface_jet`` and ``_pose_rates``, inlined; a single call site in the stage loop). This
module is imported (and its kernels compiled) only when a caller asks for error control.
"""

from __future__ import annotations

import math

import numpy as np

from rolling_env.kinematics.compiled_surface import (
    NON_FINITE,
    OK,
    STEP_LIMIT,
    TERM_COS_U,
    TERM_SIN_U,
    all_finite,
    kernel,
    section_interval,
)
from rolling_env.kinematics.exact_kernels import (
    _inline,
    _pose_rates,
    carried_jet,
    finish_row,
    surface_jet,
    unpack,
)
from rolling_env.kinematics.paper_rk4 import _sincos_small

__all__ = [
    "CONTROL_SIZE",
    "C_ACCEPTED",
    "C_FAILED",
    "C_LIMITED",
    "C_MAX_SUBSTEPS",
    "C_MOST",
    "C_REJECTED",
    "C_TOL",
    "pose_dopri_rows",
    "pose_dopri_tracked",
]

# Dormand-Prince 5(4) (Dormand & Prince 1980, Table 2; Hairer, Norsett & Wanner I, II.5):
# stage i is at y + h sum_j A[i, j] k_j; row 6 of A is the 5th-order weights (FSAL);
# E = b5 - b4 gives the error estimate h sum_j E_j k_j.
A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
        [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
    ]
)
E = np.array(
    [
        71 / 57600,
        0.0,
        -71 / 16695,
        71 / 1920,
        -17253 / 339200,
        22 / 525,
        -1 / 40,
    ]
)
B5 = np.append(A[6], 0.0)
"""The propagated (5th-order) weights of the 7 stages."""
N_STAGES = 7
ORDER = 4
"""Order of the embedded (lower-order) solution: the controller's exponent is 1/(ORDER+1)."""
SAFETY, SHRINK_MIN, GROW_MAX = 0.9, 0.2, 5.0
PHASE_MAX = 1.0
"""Largest turn (rad) of the section's highest harmonic ``n |u_g' - u_g|`` within one
substep, and largest ``|v_g' - v_g|`` in (mean) intervals of the radius table: beyond them
the contact geometry changes too much along the substep for the embedded estimate
(measured 10-20x under the true error on the carrot at a turn of ~1.8 rad)."""
KNOT_OFFSET = 1e-10
"""v_g offset (rad) below a skeleton knot at which the piece below it is evaluated (the
pieces agree to second order there: an O(1e-10) change of the smooth part)."""

# The control array: inputs, then the call's counts (written by the kernels).
C_TOL, C_MAX_SUBSTEPS = 0, 1
C_ACCEPTED, C_REJECTED, C_FAILED, C_LIMITED, C_MOST = 2, 3, 4, 5, 6
CONTROL_SIZE = 7
"""``control`` (float64): ``[tol (m per substep), max_substeps (trials per control step)]``,
then outputs summed over the call's rows: accepted and rejected substeps, rows failed
(non-finite or step limit), rows that hit the step limit, and the most substeps one row
took."""


@_inline
def _dopri_row(
    y, su, cu, jet, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, params, tol,
    max_trials, k, previous,
):  # fmt: skip
    """One control step of one pose ``y`` (6-tuple) in error-controlled DOPRI5 substeps.

    The first trial substep is ``dt / previous`` (the row's accepted substeps in its last
    control step; 0 or 1: the whole step).

    ``su, cu`` are ``sin u_g, cos u_g`` of ``y`` and ``jet`` its :func:`surface_jet` (the
    carried terms: the first stage evaluates no surface). ``k`` is a (7, 7) scratch array
    (stage rates, then the stage's ``v_g``).

    :return: ``(status, y, su, cu, jet, accepted, rejected)`` with ``y``, ``su, cu`` and
        ``jet`` at the end of the control step when ``status == OK``.
    """
    rs = params[1]
    dt = params[2]
    r2 = 2.0 * rs
    harmonics = (table.shape[2] - 1) // 2
    piece = (breaks[breaks.shape[0] - 1] - breaks[0]) / (breaks.shape[0] - 1)
    geometry = (jet[3], jet[4], jet[5], jet[6], jet[7], jet[8], jet[9], jet[10])
    k1 = _pose_rates(geometry, y[2], y[3], y[4], y[5], w_x, w_y, w_z, v_x, v_y, rs)
    for c in range(6):
        k[0, c] = k1[c]
    k[0, 6] = y[1]
    t = 0.0
    h = dt / max(1, previous)
    accepted = 0
    rejected = 0
    start = jet
    while True:
        # the turn the first stage's rates predict within PHASE_MAX (saves the trials that
        # the check after the stages would reject)
        speed = max(abs(k[0, 0]) * harmonics, abs(k[0, 1]) / piece)
        if speed * h > PHASE_MAX:
            h = SAFETY * PHASE_MAX / speed
        remaining = dt - t
        last = h >= remaining * (1.0 - 1e-12)
        if last:
            h = remaining
        if accepted + rejected == max_trials:
            return STEP_LIMIT, y, su, cu, jet, accepted, rejected
        z = y
        for i in range(1, N_STAGES):  # one call site of the surface and of the rates
            d = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            for j in range(i):
                a = h * A[i, j]
                d = (
                    d[0] + a * k[j, 0], d[1] + a * k[j, 1], d[2] + a * k[j, 2],
                    d[3] + a * k[j, 3], d[4] + a * k[j, 4], d[5] + a * k[j, 5],
                )  # fmt: skip
            z = (y[0] + d[0], y[1] + d[1], y[2] + d[2], y[3] + d[3], y[4] + d[4], y[5] + d[5])
            sd, cd = _sincos_small(d[0])
            s_i, c_i = su * cd + cu * sd, cu * cd - su * sd
            jet = surface_jet(s_i, c_i, z[1], breaks, table, sk_breaks, sk_table)
            geometry = (jet[3], jet[4], jet[5], jet[6], jet[7], jet[8], jet[9], jet[10])
            rates = _pose_rates(geometry, z[2], z[3], z[4], z[5], w_x, w_y, w_z, v_x, v_y, rs)
            for c in range(6):
                k[i, c] = rates[c]
            k[i, 6] = z[1]
        e = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        for j in range(N_STAGES):
            a = h * E[j]
            e = (
                e[0] + a * k[j, 0], e[1] + a * k[j, 1], e[2] + a * k[j, 2],
                e[3] + a * k[j, 3], e[4] + a * k[j, 4], e[5] + a * k[j, 5],
            )  # fmt: skip
        smooth = _metres(start, e, r2)
        if not (math.isfinite(smooth) and all_finite(z)):
            return NON_FINITE, y, su, cu, jet, accepted, rejected
        phase = max(abs(z[0] - y[0]) * harmonics, abs(z[1] - y[1]) / piece)
        if phase > PHASE_MAX:  # beyond the estimate's validity: shorter, unconditionally
            rejected += 1
            jet = start
            h *= max(SHRINK_MIN, SAFETY * PHASE_MAX / phase)
            continue
        knots = 0.0
        for which in range(2):  # the skeleton's knots, then the radius table's breaks
            if smooth + knots > tol:  # rejected anyway: no need to weigh the knots
                break
            knots += _knot_error(
                sk_breaks if which == 0 else breaks, y, z, su, cu, h, k, start, w_x, w_y,
                w_z, v_x, v_y, breaks, table, sk_breaks, sk_table, rs, tol - smooth - knots,
            )  # fmt: skip
        err = smooth + knots
        # the knots' part is first order in h: the controller's exponent then is 1
        exponent = 1.0 if knots > smooth else 1.0 / (ORDER + 1)
        if not math.isfinite(err):
            return NON_FINITE, y, su, cu, jet, accepted, rejected
        if err <= tol:
            accepted += 1
            norm = math.sqrt(z[2] * z[2] + z[3] * z[3] + z[4] * z[4] + z[5] * z[5])
            y = (z[0], z[1], z[2] / norm, z[3] / norm, z[4] / norm, z[5] / norm)
            su, cu = math.sin(y[0]), math.cos(y[0])
            start = jet  # the last stage's surface is the new point's (FSAL)
            if last:
                return OK, y, su, cu, jet, accepted, rejected
            t += h
            # the first stage of the next substep: the last stage's geometry, the
            # renormalised quaternion (the rates are linear in q)
            k1 = _pose_rates(geometry, y[2], y[3], y[4], y[5], w_x, w_y, w_z, v_x, v_y, rs)
            for c in range(6):
                k[0, c] = k1[c]
            k[0, 6] = y[1]
            grow = GROW_MAX if err == 0.0 else SAFETY * (tol / err) ** exponent
            h *= min(GROW_MAX, max(1.0, grow))
        else:
            rejected += 1
            jet = start
            h *= max(SHRINK_MIN, SAFETY * (tol / err) ** exponent)


@_inline
def _metres(start, d, r2):
    """The error norm (module doc) of a pose difference ``d`` (6-tuple), with the chart
    metric of ``start`` (a :func:`surface_jet`) and ``r2 = 2 R_s``."""
    along_u = start[3] * d[0] + start[4] * d[1]
    along_v = start[5] * d[1]
    rotation = r2 * math.sqrt(d[2] * d[2] + d[3] * d[3] + d[4] * d[4] + d[5] * d[5])
    return math.sqrt(along_u * along_u + along_v * along_v + rotation * rotation)


@_inline
def _knot_error(
    knots, y, z, su, cu, h, k, start, w_x, w_y, w_z, v_x, v_y, breaks, table, sk_breaks,
    sk_table, rs, budget,
):  # fmt: skip
    """Error (metres) of a substep from ``y`` to ``z`` from the ``knots`` (the breaks of
    one of the surface's splines in v) it crosses.

    The skeleton spline's third derivative jumps at its knots (and the radius table's
    second derivative at some of its breaks), so the right-hand side jumps by ``f+ - f-``
    there (evaluated on both sides, at the crossing interpolated linearly in the substep);
    a Runge-Kutta step that straddles the knot at fraction ``theta`` weights ``f+`` by the
    weights of its stages past it instead of ``1 - theta``, an error of
    ``h |f+ - f-| |sum_far b_i - (1 - theta)|`` that the embedded pair hardly sees (its
    weights differ by ~1e-3 on the first stage). Summed over the crossed knots (0 if none),
    stopping once the sum exceeds ``budget`` (the substep is rejected then anyway).
    """
    first, last = knots[0], knots[knots.shape[0] - 1]
    v0, v1 = y[1], z[1]
    i0 = section_interval(min(max(v0, first), last), knots)
    i1 = section_interval(min(max(v1, first), last), knots)
    if i0 == i1:
        return 0.0
    forward = i1 > i0
    total = 0.0
    for n in range(abs(i1 - i0)):
        vk = knots[i0 + 1 + n] if forward else knots[i0 - n]
        theta = (vk - v0) / (v1 - v0)
        sd, cd = _sincos_small(theta * (z[0] - y[0]))
        s_k, c_k = su * cd + cu * sd, cu * cd - su * sd
        q = (
            y[2] + theta * (z[2] - y[2]), y[3] + theta * (z[3] - y[3]),
            y[4] + theta * (z[4] - y[4]), y[5] + theta * (z[5] - y[5]),
        )  # fmt: skip
        below = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        jump = below
        for side in range(2):  # the pieces below and above the knot (one call site)
            v = vk - KNOT_OFFSET if side == 0 else vk
            jet = surface_jet(s_k, c_k, v, breaks, table, sk_breaks, sk_table)
            geometry = (jet[3], jet[4], jet[5], jet[6], jet[7], jet[8], jet[9], jet[10])
            rates = _pose_rates(geometry, q[0], q[1], q[2], q[3], w_x, w_y, w_z, v_x, v_y, rs)
            if side == 0:
                below = rates
            else:
                jump = (
                    rates[0] - below[0], rates[1] - below[1], rates[2] - below[2],
                    rates[3] - below[3], rates[4] - below[4], rates[5] - below[5],
                )  # fmt: skip
        far = 0.0
        for i in range(N_STAGES):
            if (k[i, 6] >= vk) == forward:
                far += B5[i]
        total += h * _metres(start, jump, 2.0 * rs) * abs(far - (1.0 - theta))
        if total > budget:
            break
    return total


@_inline
def _count(control, status, accepted, rejected):
    """Add one row's outcome to the counts of ``control``."""
    control[C_ACCEPTED] += accepted
    control[C_REJECTED] += rejected
    if status != OK:
        control[C_FAILED] += 1.0
    if status == STEP_LIMIT:
        control[C_LIMITED] += 1.0
    control[C_MOST] = max(control[C_MOST], accepted + rejected)


@kernel
def pose_dopri_rows(poses, omega, slip, surf, control, terms, out, failed, status, substeps):
    """Error-controlled control step of poses (B, 6) carrying their contact terms
    (B, N_TERMS): the contract of ``exact_kernels.pose_rk4_tracked`` with ``control``
    (:data:`CONTROL_SIZE`,) in place of ``substeps``, and per row ``status[b]`` (int8: OK,
    NON_FINITE or STEP_LIMIT) and ``substeps[b]`` (accepted substeps; int64). On entry
    ``substeps[b]`` is the row's count of its previous control step (0 after a reset): the
    first trial substep is ``dt / substeps[b]``, so a row that needed n substeps does not
    retry the whole step first.

    ``out`` may be ``poses``; ``out[:, 0]`` is ``u_g`` wrapped to [-pi, pi). A row that
    does not reach ``dt`` keeps its pose and terms and gets ``failed[b] = True``. The counts
    of ``control`` are reset, then summed over the rows. Returns the number of failed rows.
    """
    breaks, table, sk_breaks, sk_table, params = unpack(surf)
    tol = control[C_TOL]
    max_trials = int(control[C_MAX_SUBSTEPS])
    for c in range(C_ACCEPTED, CONTROL_SIZE):
        control[c] = 0.0
    k = np.empty((N_STAGES, 7))  # stage rates, then the stage's v_g
    n_failed = 0
    for b in range(poses.shape[0]):
        iw = b if omega.shape[0] > 1 else 0
        iv = b if slip.shape[0] > 1 else 0
        t = terms[b]
        code, y, su, cu, jet, accepted, rejected = _dopri_row(
            (poses[b, 0], poses[b, 1], poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5]),
            t[TERM_SIN_U], t[TERM_COS_U], carried_jet(t), omega[iw, 0], omega[iw, 1], omega[iw, 2],
            slip[iv, 0], slip[iv, 1], breaks, table, sk_breaks, sk_table, params, tol,
            max_trials, k, substeps[b],
        )  # fmt: skip
        if code == OK and not all_finite(jet):
            code = NON_FINITE
        _count(control, code, accepted, rejected)
        status[b] = code
        substeps[b] = accepted
        failed[b] = code != OK
        n_failed += finish_row(poses, out, terms, b, code == OK, y, su, cu, jet, params[1])
    return n_failed


@kernel
def pose_dopri_tracked(poses, omega, slip, surf, control, terms, out, failed):
    """:func:`pose_dopri_rows` without the per-row outputs: exactly the argument list of
    ``exact_kernels.pose_rk4_tracked`` (``control`` for ``substeps``), for callers built
    around that contract (the multi-object engine's fused step); ``control`` still gets
    the counts."""
    m = poses.shape[0]
    return pose_dopri_rows(
        poses, omega, slip, surf, control, terms, out, failed, np.zeros(m, np.int8),
        np.zeros(m, np.int64),
    )  # fmt: skip


def control_array(tolerance: float, max_substeps: int) -> np.ndarray:
    """A fresh ``control`` array for ``tolerance`` (metres per substep, > 0) and
    ``max_substeps`` (trials per control step, >= 1); unchecked."""
    control = np.zeros(CONTROL_SIZE)
    control[C_TOL] = tolerance
    control[C_MAX_SUBSTEPS] = max_substeps
    return control
