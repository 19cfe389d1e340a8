"""Compiled (numba) observation kernel of the batched env.

After the kinematics' RK4 kernel has advanced the poses (and their contact terms
``R, R_u, R_uu, sin u_g, cos u_g``), :func:`observe` computes, per row and in one pass,
what :meth:`BatchedRollingContact._refresh` computes with numpy: the sphere contact point
and chart angles read off the quaternion, the 12 observation features, the singularity
flag and the task distances (tabulated surface metric, great circle, wrapped spin). The
numpy path stays the reference (and handles surfaces without coefficient tables); the
tests check both agree.
"""

from __future__ import annotations

import math

import numpy as np

from rolling_env.kinematics._kernels import fourier_tables, radius_terms_sincos

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency of the kinematics
    numba = None

# Layout of the ``consts`` array passed to :func:`observe`.
(
    C_RS,
    C_V_MIN,
    C_V_MAX,
    C_H_V,
    C_N_V,
    C_H_U,
    C_N_U,
    C_ALPHA,
    C_SPHERE,
    C_SPIN,
    C_FEATURE_11,
    C_TOLERANCE,
    C_STOP,
    C_GOAL_REWARD,
) = range(14)
N_CONSTS = 14

# Row layout written by :func:`observe` for goal dimension g: the Box observation first
# (features 0-11, the desired-goal encoding, the two goal offsets), then, from column
# ``14 + g``, these extras:
X_SUCCESS, X_DISTANCE, X_D_OBJ, X_D_SPH, X_SPIN, X_SINGULAR, X_V = range(7)
# goal-conditioned envs only (``consts[C_GOAL_REWARD] > 0``): the goal distance and success
# of the float32 observation, as compute_reward gives them from it
X_GOAL_DISTANCE, X_GOAL_SUCCESS = 7, 8
N_EXTRAS = 9


def row_width(goal_dim: int) -> int:
    """Columns of an :func:`observe` row for goal dimension ``goal_dim``."""
    return 14 + goal_dim + N_EXTRAS


def _jit(function):
    if numba is None:  # pragma: no cover
        return function
    # error_model="numpy": no zero-division checks in the hot loops (the inputs are guarded).
    # No fastmath: the goal distance must come out bit for bit the same in observe and in
    # goal_distances (compute_reward), so no call site may fuse operations differently.
    return numba.njit(cache=True, nogil=True, error_model="numpy")(function)


@_jit
def _arc(arc, u, iv, fv, h_u, n_u):
    """Tabulated arc length at an angle ``u`` in [-pi, pi] (bilinear in the cell ``iv, fv``)."""
    # a select, not a branch: the sign of u is random across rows
    tu = (u + (2.0 * math.pi if u < 0.0 else 0.0)) / h_u
    iu = min(int(tu), n_u - 1)
    fu = tu - iu
    low = (1.0 - fu) * arc[iv, iu] + fu * arc[iv, iu + 1]
    high = (1.0 - fu) * arc[iv + 1, iu] + fu * arc[iv + 1, iu + 1]
    return (1.0 - fv) * low + fv * high


@_jit
def _distances(u, v, n_x, n_y, n_z, c, s, gu, gv, gx, gy, gz, gc, gs, arc, perimeter, consts):
    """Task distance terms and success between a configuration and a goal (tasks.py)."""
    v_min, v_max = consts[C_V_MIN], consts[C_V_MAX]
    h_v, n_v = consts[C_H_V], int(consts[C_N_V])
    h_u, n_u = consts[C_H_U], int(consts[C_N_U])
    rs = consts[C_RS]
    tol = consts[C_TOLERANCE]
    v_mid = min(max(0.5 * (v + gv), v_min), v_max)
    tv = (v_mid - v_min) / h_v
    iv = min(int(tv), n_v - 1)
    fv = tv - iv
    d_arc = abs(_arc(arc, gu, iv, fv, h_u, n_u) - _arc(arc, u, iv, fv, h_u, n_u))
    per = (1.0 - fv) * perimeter[iv] + fv * perimeter[iv + 1]
    # the shorter way round, min(d_arc, per - d_arc) without a (mispredicted) branch
    d_arc = 0.5 * (per - abs(per - 2.0 * d_arc))
    d_along = consts[C_ALPHA] * (gv - v)
    d_obj = math.sqrt(d_arc * d_arc + d_along * d_along)  # metres: hypot's scaling not needed
    total = d_obj
    ok = d_obj <= tol
    d_sph = 0.0
    spin = 0.0
    if consts[C_SPHERE] > 0.0:
        cx = n_y * gz - n_z * gy
        cy = n_z * gx - n_x * gz
        cz = n_x * gy - n_y * gx
        cross = math.sqrt(cx * cx + cy * cy + cz * cz)
        d_sph = rs * math.atan2(cross, n_x * gx + n_y * gy + n_z * gz)
        total += d_sph
        ok = ok and d_sph <= tol
    if consts[C_SPIN] > 0.0:
        spin = abs(math.atan2(s * gc - c * gs, c * gc + s * gs))
        total += rs * spin
        ok = ok and rs * spin <= tol
    return total, d_obj, d_sph, spin, ok


@_jit
def _code_distances(
    a0, a1, a2, n_x, n_y, n_z, c, s, d0, d1, d2, g_x, g_y, g_z, g_c, g_s, arc, perimeter,
    consts,
):  # fmt: skip
    """:func:`_distances` between two goal encodings (``cos u, sin u, v_n``, ``n_s``,
    ``cos psi, sin psi``; unused parts 0): the definition behind compute_reward."""
    half = 0.5 * (consts[C_V_MAX] - consts[C_V_MIN])
    v_min = consts[C_V_MIN]
    return _distances(
        math.atan2(a1, a0), v_min + (a2 + 1.0) * half, n_x, n_y, n_z, c, s,
        math.atan2(d1, d0), v_min + (d2 + 1.0) * half, g_x, g_y, g_z, g_c, g_s,
        arc, perimeter, consts,
    )  # fmt: skip


@_jit
def _f32(x):
    """``x`` rounded to float32 (as the observation the agent gets), as a float64."""
    return np.float64(np.float32(x))


@_jit
def goal_distances(achieved, desired, arc, perimeter, consts, out):
    """Distances between goal encodings (N, goal_dim); writes out (N, 5).

    Columns: total, d_obj, d_sph, spin, success. Each row is computed by the same scalar
    code whatever N is, so a batch reproduces single calls bit for bit (SB3 checks that).
    """
    sphere = consts[C_SPHERE] > 0.0
    spin = consts[C_SPIN] > 0.0
    for b in range(achieved.shape[0]):
        a = achieved[b]
        d = desired[b]
        n_x = n_y = n_z = g_x = g_y = g_z = 0.0
        c = s = g_c = g_s = 0.0
        if sphere:
            n_x, n_y, n_z = a[3], a[4], a[5]
            g_x, g_y, g_z = d[3], d[4], d[5]
        if spin:
            c, s, g_c, g_s = a[6], a[7], d[6], d[7]
        total, d_obj, d_sph, e_psi, ok = _code_distances(
            a[0], a[1], a[2], n_x, n_y, n_z, c, s,
            d[0], d[1], d[2], g_x, g_y, g_z, g_c, g_s, arc, perimeter, consts,
        )  # fmt: skip
        out[b, 0] = total
        out[b, 1] = d_obj
        out[b, 2] = d_sph
        out[b, 3] = e_psi
        out[b, 4] = 1.0 if ok else 0.0


@_jit
def sphere_read_off(w, x, y, z):
    """Sphere contact and spin of a unit quaternion, as :func:`kinematics.poses_to_states`.

    ``n_s = -A^T e_z`` gives ``u_s, v_s`` (Eq. 6) and ``A x_s = (cos psi, -sin psi, 0)``.

    :return: ``(sin u_s, cos u_s, n_x, n_y, n_z, cos psi, sin psi)``; the angles are
        ``u_s = atan2(sin u_s, cos u_s)``, ``v_s = atan2(-n_y, n_x)``,
        ``psi = atan2(sin psi, cos psi)``.
    """
    a20 = 2.0 * (x * z - w * y)
    a21 = 2.0 * (y * z + w * x)
    a22 = 1.0 - 2.0 * (x * x + y * y)
    su = min(1.0, max(-1.0, -a22))
    cu = math.sqrt(a20 * a20 + a21 * a21)
    if cu > 1e-300:
        cv, sv = -a20 / cu, a21 / cu
    else:  # at a pole v_s is arbitrary, as in the chart
        cv, sv = 1.0, 0.0
    bx, by, bz = -su * cv, su * sv, cu
    image_0 = (1.0 - 2.0 * (y * y + z * z)) * bx + 2.0 * (x * y - w * z) * by
    image_0 += 2.0 * (x * z + w * y) * bz
    image_1 = 2.0 * (x * y + w * z) * bx + (1.0 - 2.0 * (x * x + z * z)) * by
    image_1 += 2.0 * (y * z - w * x) * bz
    norm = math.sqrt(image_0 * image_0 + image_1 * image_1)
    cos_psi, sin_psi = image_0 / norm, -image_1 / norm
    return su, cu, -a20, -a21, -a22, cos_psi, sin_psi


@_jit
def observe(
    poses, terms, goal_states, goal_points, goal_spin, goal_codes, breaks, table, arc, perimeter,
    consts, out, angle_args,
):  # fmt: skip
    """Per-row observation and distances.

    :param poses: (B, 6) poses after the step, ``u_g`` in [-pi, pi).
    :param terms: (B, 5) their contact terms ``R, R_u, R_uu, sin u_g, cos u_g``.
    :param goal_states: (B, 5) goal chart states; ``goal_points`` (B, 3) their n_s;
        ``goal_spin`` (B, 2) their ``cos psi, sin psi``; ``goal_codes`` (B, g) their
        encodings.
    :param breaks: (K + 1,) and ``table`` (K, 4, 2n + 1): the surface coefficients.
    :param arc: (n_v + 1, n_u + 1) tabulated section arc length; ``perimeter`` (n_v + 1,).
    :param consts: see the ``C_*`` indices.
    :param out: (B, :func:`row_width`) written: the Box observation (features 0-11, goal
        encoding, wrapped ``(u_g* - u_g) / pi``, ``(v_g* - v_g) / span``), then the ``X_*``
        extras (success, distances, singular flag = 1.0 where ``1 + R_s k_nu`` is below the
        stop margin, unclipped v_g).
    :param angle_args: (6, B) written: the ``atan2`` arguments ``(y, x)`` of the chart
        angles ``u_s, v_s, psi`` in row pairs, so that
        ``(u_s, v_s, psi) = arctan2(angle_args[0::2], angle_args[1::2])``: numpy's SIMD
        ``arctan2`` over the batch is several times faster than a scalar call per row.
    """
    rs = consts[C_RS]
    v_min, v_max = consts[C_V_MIN], consts[C_V_MAX]
    half = 0.5 * (v_max - v_min)
    g = goal_codes.shape[1]
    e = 14 + g
    for b in range(poses.shape[0]):
        u, v = poses[b, 0], poses[b, 1]
        w, x, y, z = poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5]
        sin_u, cos_u = terms[b, 3], terms[b, 4]
        if v_min <= v <= v_max:
            r, r_u, r_uu = terms[b, 0], terms[b, 1], terms[b, 2]
        else:  # off the surface (the episode ends): the geometry at the nearest valid v
            v_c = min(max(v, v_min), v_max)
            r, r_u, r_uu = radius_terms_sincos(sin_u, cos_u, v_c, breaks, table)
        r = max(r, 0.0)
        s1 = max(r * r + r_u * r_u, 1e-300)
        root = math.sqrt(s1)
        k = rs * (r * r - r * r_uu + 2.0 * r_u * r_u) / (s1 * root)
        su, cu, n_x, n_y, n_z, cos_psi, sin_psi = sphere_read_off(w, x, y, z)
        o = out[b]
        o[0] = cos_u
        o[1] = sin_u
        o[2] = min(max((v - v_min) / half - 1.0, -1.0), 1.0)
        o[3] = min(max(n_x, -1.0), 1.0)
        o[4] = min(max(n_y, -1.0), 1.0)
        o[5] = min(max(n_z, -1.0), 1.0)
        o[6] = cos_psi
        o[7] = sin_psi
        o[8] = rs / (rs + r)
        o[9] = min(max(r_u / root, -1.0), 1.0)
        o[10] = k / (1.0 + abs(k))
        o[11] = consts[C_FEATURE_11]
        gu, gv = goal_states[b, 0], goal_states[b, 1]
        for j in range(g):
            o[12 + j] = goal_codes[b, j]
        du = gu - u
        if not -math.pi <= du < math.pi:
            du = (du + math.pi) % (2.0 * math.pi) - math.pi
        o[12 + g] = min(max(du / math.pi, -1.0), 1.0)
        o[13 + g] = min(max((gv - v) / (v_max - v_min), -1.0), 1.0)
        total, d_obj, d_sph, spin, ok = _distances(
            u, v, n_x, n_y, n_z, cos_psi, sin_psi, gu, gv,
            goal_points[b, 0], goal_points[b, 1], goal_points[b, 2],
            goal_spin[b, 0], goal_spin[b, 1], arc, perimeter, consts,
        )  # fmt: skip
        angle_args[0, b], angle_args[1, b] = su, cu
        angle_args[2, b], angle_args[3, b] = -n_y, n_x
        angle_args[4, b], angle_args[5, b] = sin_psi, cos_psi
        o[e + X_SUCCESS] = 1.0 if ok else 0.0
        o[e + X_DISTANCE] = total
        o[e + X_D_OBJ] = d_obj
        o[e + X_D_SPH] = d_sph
        o[e + X_SPIN] = spin
        o[e + X_SINGULAR] = 1.0 if 1.0 + k < consts[C_STOP] else 0.0
        o[e + X_V] = v
        if consts[C_GOAL_REWARD] > 0.0:  # from the float32 encodings the agent observes
            sphere = consts[C_SPHERE] > 0.0
            spin_task = consts[C_SPIN] > 0.0
            total, _, _, _, ok = _code_distances(
                _f32(o[0]), _f32(o[1]), _f32(o[2]),
                _f32(o[3]) if sphere else 0.0, _f32(o[4]) if sphere else 0.0,
                _f32(o[5]) if sphere else 0.0,
                _f32(o[6]) if spin_task else 0.0, _f32(o[7]) if spin_task else 0.0,
                _f32(o[12]), _f32(o[13]), _f32(o[14]),
                _f32(o[15]) if sphere else 0.0, _f32(o[16]) if sphere else 0.0,
                _f32(o[17]) if sphere else 0.0,
                _f32(o[18]) if spin_task else 0.0, _f32(o[19]) if spin_task else 0.0,
                arc, perimeter, consts,
            )  # fmt: skip
            o[e + X_GOAL_DISTANCE] = total
            o[e + X_GOAL_SUCCESS] = 1.0 if ok else 0.0


def make_consts(config: object, goal_reward: bool = False) -> np.ndarray:
    """The ``consts`` array of :func:`observe` / :func:`goal_distances` for a config.

    :param goal_reward: :func:`observe` also writes the ``X_GOAL_*`` extras.
    """
    from rolling_env.envs.core import SINGULARITY_STOP

    metric = config.metric
    consts = np.zeros(N_CONSTS)
    consts[C_RS] = config.sphere_radius
    consts[C_V_MIN], consts[C_V_MAX] = metric.v_min, metric.v_max
    consts[C_H_V], consts[C_N_V] = metric.h_v, metric.n_v
    consts[C_H_U], consts[C_N_U] = metric.h_u, metric.n_u
    consts[C_ALPHA] = metric.alpha
    consts[C_SPHERE] = float(config.task.uses_sphere)
    consts[C_SPIN] = float(config.task.uses_spin)
    consts[C_FEATURE_11] = config.feature_constant
    consts[C_TOLERANCE] = config.goal_tolerance
    consts[C_STOP] = SINGULARITY_STOP
    consts[C_GOAL_REWARD] = float(goal_reward)
    return consts


def surface_tables(surface: object) -> tuple[np.ndarray, np.ndarray] | None:
    """``(breaks, table)`` for the stock FourierSurface evaluation, or None.

    The kinematics' :func:`~rolling_env.kinematics._kernels.fourier_tables`; None also
    without numba (the envs then take the numpy path).
    """
    return None if numba is None else fourier_tables(surface)
