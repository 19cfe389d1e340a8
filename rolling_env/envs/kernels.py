"""Compiled (numba) per-row kernels of the rolling-contact engine: actions, observation,
distances, reward, episode ends.

One definition of each quantity, shared by every env (single, goal, batched, SB3):

- :func:`prepare_actions`: check, clip and scale the actions; the action cost;
- :func:`observe`: after the kinematics' RK4 has advanced the poses (and their contact
  terms ``R, R_u, R_uu, sin u_g, cos u_g``), one pass per row writes the observation
  features, the goal part of the Box observation, the task distances, the success and
  singular flags, the reward and the episode ends (the row layout below);
- :func:`goal_distances` / :func:`goal_rewards`: the same distance and reward code on goal
  encodings, which is ``compute_reward`` (HER's relabelling); the goal-conditioned step
  reward is this code on the float32 observation, so both agree bit for bit;
- :func:`sphere_read_off`: sphere contact and spin angle of a unit quaternion;
- :func:`goal_frame_rows` (with :func:`decode_states`, :func:`decode_goal`): the goal-frame
  block of stored observation features towards another goal, the step's code (HER
  relabelling, ``RollingContactEngine.relabel_observations``).

Observation features of a configuration (12 values, all in [-1, 1]):

=====  ============================  =====================================================
index  feature                       meaning
=====  ============================  =====================================================
0, 1   ``cos u_g, sin u_g``          polar angle of the contact on the object's section
2      ``v_n``                       ``v_g`` mapped linearly from ``v_range`` to [-1, 1]
3-5    ``n_s``                       unit contact point on the sphere (sphere body frame)
6, 7   ``cos psi, sin psi``          spin angle between the contact frames
8      ``R_s / (R_s + R_g)``         size of the section relative to the sphere
9      ``R_g,u / sqrt(S1)``          slope of the section radius (sine of the normal tilt)
10     ``k / (1 + |k|)``             ``k = R_s k_nu``: section curvature in sphere units
11     ``R_s / (R_s + alpha)``       skeleton length scale relative to the sphere
=====  ============================  =====================================================

With ``model="exact"`` (the v1 ids) features 10 and 11 describe the real surface ``X`` at
the contact instead: ``k_1 / (1 + |k_1|)`` and ``k_2 / (1 + |k_2|)`` with
``k_i = R_s kappa_i``, the principal curvatures of ``X`` in sphere units (``kappa_1 <=
kappa_2``, positive where convex; ``exact.principal_curvatures``), which the exact stepper
carries in its contact terms (``TERM_MARGIN``, ``TERM_K_MAX``). Features 0-9 and the paper
model's (v0) features are the same for both.

With ``observation="goal_frame"`` (``consts[C_GOAL_FRAME]``) :func:`observe` also writes the
goal-frame block after the Box row (:func:`goal_frame_features`: the object and sphere errors
as log maps in the contact frame ``(x_g, y_g)`` the action uses, the goal-centred spin
error, the shape operator in that frame; docs/environments.md "Goal-frame observation").

The goal layout (which encodings a goal holds, at which offsets) is data: the ``C_SLOT_*``
constants (see :class:`rolling_env.envs.tasks.Task`). The numpy reference of the distances
is :meth:`rolling_env.envs.tasks.GoalSpace.distances` (tests compare against it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numpy as np
from numpy.typing import NDArray

from rolling_env.geometry.geodesic import geodesic_distance_kernel
from rolling_env.kinematics.compiled_surface import (
    TERM_GEOMETRY,
    TERM_K_MAX,
    TERM_MARGIN,
    radius_terms_sincos,
    unpack,
)
from rolling_env.kinematics.surface_bank import group_rows

FloatArray = NDArray[np.float64]
GeodesicArrays = tuple[NDArray[np.float32], FloatArray, FloatArray]
"""``(rho, metric, params)`` of a :class:`~rolling_env.geometry.geodesic.GeodesicTable`."""
F = TypeVar("F", bound=Callable[..., Any])

N_FEATURES = 12

# Layout of the ``consts`` array of the kernels (:func:`make_consts` fills it).
(
    C_RS,
    C_V_MIN,
    C_V_MAX,
    C_H_V,
    C_N_V,
    C_H_U,
    C_N_U,
    C_ALPHA,
    C_SLOT_OBJECT,
    C_SLOT_SPHERE,
    C_SLOT_SPIN,
    C_FEATURE_11,
    C_TOLERANCE,
    C_STOP,
    C_GOAL_REWARD,
    C_DENSE,
    C_SCALE,
    C_PENALTY,
    C_ACTION_COST,
    C_TERMINATE_ON_SUCCESS,
    C_MAX_STEPS,
    C_CLAMP_TERMS,
    C_W_SCALE,
    C_V_SCALE,
    C_SLIP,
    C_MODEL_MARGIN,
    C_TOL_SPHERE,
    C_TOL_SPIN,
    C_GEODESIC,
    C_PER_TERM,
    C_W_OBJECT,
    C_W_SPHERE,
    C_W_SPIN,
    C_BONUS,
    C_GOAL_FRAME,
    C_OBS_OBJECT,
    C_OBS_SPHERE,
    C_OBS_SPIN,
    C_PRECISION,
) = range(39)
N_CONSTS = 39
# C_TOLERANCE is the object term's threshold (m); C_TOL_SPHERE the sphere term's (m, on
# d_sph); C_TOL_SPIN the spin's as R_s e_psi (m). C_GEODESIC: the object term is the
# geodesic table's. C_PER_TERM: the dense reward is -(C_W_OBJECT d_obj + C_W_SPHERE d_sph
# + C_W_SPIN e_psi) instead of -distance / C_SCALE; C_BONUS is added on success.
# C_GOAL_FRAME: observe also writes the goal-frame block (:func:`goal_frame_features`) after
# the Box row, its errors in units of C_OBS_OBJECT (m), C_OBS_SPHERE (m, on the sphere's arc)
# and C_OBS_SPIN (rad). C_PRECISION: the precision bonus of :func:`reward` (reward units).

# Row layout written by :func:`observe` for goal dimension g: the Box observation (features
# 0-11, the desired-goal encoding, the two goal offsets). The per-row scalars go to a
# separate (N_EXTRAS, B) array, one contiguous row per quantity (what the envs read as
# arrays: rewards, episode ends, info fields), at these rows:
(
    X_SUCCESS,
    X_DISTANCE,
    X_D_OBJ,
    X_D_SPH,
    X_SPIN,
    X_SINGULAR,
    X_LEFT,
    X_COST,
    X_REWARD,
    X_TERMINATED,
    X_TRUNCATED,
) = range(11)
N_EXTRAS = 11

# Columns of the goal array (B, 10) of :func:`observe`: the goal chart state, its sphere
# contact point and the cosine and sine of its spin angle.
G_U, G_V, G_US, G_VS, G_PSI, G_NX, G_NY, G_NZ, G_COS, G_SIN = range(10)
N_GOAL = 10


def row_width(goal_dim: int) -> int:
    """Columns of an :func:`observe` observation row for goal dimension ``goal_dim``."""
    return N_FEATURES + goal_dim + 2


def _jit(function: F) -> F:
    # error_model="numpy": no zero-division checks in the hot loops (the inputs are guarded).
    # No fastmath: the goal distance must come out bit for bit the same in observe and in
    # goal_distances (compute_reward), so no call site may fuse operations differently.
    # cache=True: compiled once per machine into __pycache__ (docs/environments.md).
    jitted = numba.njit(cache=True, nogil=True, error_model="numpy")
    return jitted(function)  # type: ignore[return-value]  # a Dispatcher, called as F


@_jit
def _arc(arc: FloatArray, u: float, iv: int, fv: float, h_u: float, n_u: int) -> float:
    """Tabulated arc length at an angle ``u`` in [-pi, pi] (bilinear in the cell ``iv, fv``)."""
    # a select, not a branch: the sign of u is random across rows
    tu = (u + (2.0 * math.pi if u < 0.0 else 0.0)) / h_u
    iu = min(int(tu), n_u - 1)
    fu = tu - iu
    low = (1.0 - fu) * arc[iv, iu] + fu * arc[iv, iu + 1]
    high = (1.0 - fu) * arc[iv + 1, iu] + fu * arc[iv + 1, iu + 1]
    return (1.0 - fv) * low + fv * high


@_jit
def object_distance(
    u: float, v: float, gu: float, gv: float, arc: FloatArray, perimeter: FloatArray,
    geodesic: GeodesicArrays, consts: FloatArray,
) -> float:  # fmt: skip
    """Object term ``d_obj`` (metres) between chart points (u, v) and (gu, gv): the geodesic
    on X (``consts[C_GEODESIC]``; the table of :mod:`rolling_env.geometry.geodesic`, v
    clamped to the range) or the straight-skeleton chart metric (tasks.py)."""
    if consts[C_GEODESIC] > 0.0:
        return geodesic_distance_kernel(geodesic[0], geodesic[1], geodesic[2], u, v, gu, gv)
    v_min, v_max = consts[C_V_MIN], consts[C_V_MAX]
    h_v, n_v = consts[C_H_V], int(consts[C_N_V])
    h_u, n_u = consts[C_H_U], int(consts[C_N_U])
    v_mid = min(max(0.5 * (v + gv), v_min), v_max)
    tv = (v_mid - v_min) / h_v
    iv = min(int(tv), n_v - 1)
    fv = tv - iv
    d_arc = abs(_arc(arc, gu, iv, fv, h_u, n_u) - _arc(arc, u, iv, fv, h_u, n_u))
    per = (1.0 - fv) * perimeter[iv] + fv * perimeter[iv + 1]
    # the shorter way round, min(d_arc, per - d_arc) without a (mispredicted) branch
    d_arc = 0.5 * (per - abs(per - 2.0 * d_arc))
    d_along = consts[C_ALPHA] * (gv - v)
    return math.sqrt(d_arc * d_arc + d_along * d_along)  # metres: no hypot scaling


@_jit
def _distances(
    u: float, v: float, n_x: float, n_y: float, n_z: float, c: float, s: float,
    gu: float, gv: float, gx: float, gy: float, gz: float, gc: float, gs: float,
    arc: FloatArray, perimeter: FloatArray, geodesic: GeodesicArrays, consts: FloatArray,
) -> tuple[float, float, float, float, bool]:  # fmt: skip
    """Task distance terms and success between a configuration and a goal (tasks.py).

    Success: every used term within its threshold (``C_TOLERANCE`` on ``d_obj``,
    ``C_TOL_SPHERE`` on ``d_sph``, ``C_TOL_SPIN`` on ``R_s e_psi``, all metres).

    :return: ``(total, d_obj, d_sph, e_psi, success)``; terms the task ignores are 0.
    """
    rs = consts[C_RS]
    total = 0.0
    ok = True
    d_obj = 0.0
    d_sph = 0.0
    spin = 0.0
    if consts[C_SLOT_OBJECT] >= 0.0:
        d_obj = object_distance(u, v, gu, gv, arc, perimeter, geodesic, consts)
        total = d_obj
        ok = d_obj <= consts[C_TOLERANCE]
    if consts[C_SLOT_SPHERE] >= 0.0:
        cx = n_y * gz - n_z * gy
        cy = n_z * gx - n_x * gz
        cz = n_x * gy - n_y * gx
        cross = math.sqrt(cx * cx + cy * cy + cz * cz)
        d_sph = rs * math.atan2(cross, n_x * gx + n_y * gy + n_z * gz)
        total += d_sph
        ok = ok and d_sph <= consts[C_TOL_SPHERE]
    if consts[C_SLOT_SPIN] >= 0.0:
        spin = abs(math.atan2(s * gc - c * gs, c * gc + s * gs))
        total += rs * spin
        ok = ok and rs * spin <= consts[C_TOL_SPIN]
    return total, d_obj, d_sph, spin, ok


@_jit
def _code_distances(
    a0: float, a1: float, a2: float, n_x: float, n_y: float, n_z: float, c: float, s: float,
    d0: float, d1: float, d2: float, g_x: float, g_y: float, g_z: float, g_c: float,
    g_s: float, arc: FloatArray, perimeter: FloatArray, geodesic: GeodesicArrays,
    consts: FloatArray,
) -> tuple[float, float, float, float, bool]:  # fmt: skip
    """:func:`_distances` between two goal encodings given term by term (``cos u, sin u,
    v_n``, ``n_s``, ``cos psi, sin psi``; unused terms 0): the definition behind
    compute_reward."""
    u_a, v_a = decode_object(a0, a1, a2, consts)
    u_d, v_d = decode_object(d0, d1, d2, consts)
    return _distances(
        u_a, v_a, n_x, n_y, n_z, c, s, u_d, v_d, g_x, g_y, g_z, g_c, g_s,
        arc, perimeter, geodesic, consts,
    )  # fmt: skip


@_jit
def decode_object(c: float, s: float, v_n: float, consts: FloatArray) -> tuple[float, float]:
    """The object contact ``(u_g, v_g)`` (radians, chart units) of its encoding ``(cos u_g,
    sin u_g, v_n)`` (features 0-2, a goal's object term): the inverse of the encoding, as
    ``compute_reward`` reads it."""
    half = 0.5 * (consts[C_V_MAX] - consts[C_V_MIN])
    return math.atan2(s, c), consts[C_V_MIN] + (v_n + 1.0) * half


@_jit
def precision(d_obj: float, d_sph: float, e_psi: float, consts: FloatArray) -> float:
    """How deep inside the tolerances a configuration is: the mean over the task's terms of
    ``1 - d_i / t_i`` (``d = (d_obj, d_sph, R_s e_psi)`` against the success thresholds
    ``C_TOLERANCE, C_TOL_SPHERE, C_TOL_SPIN``, metres), clipped to [0, 1] per term: 1 at the
    goal, 0 on the tolerance boundary. Meaningful where the step is a success (every term
    within its threshold), which is where :func:`reward` adds it."""
    total = 0.0
    count = 0.0
    if consts[C_SLOT_OBJECT] >= 0.0:
        total += max(1.0 - d_obj / consts[C_TOLERANCE], 0.0)
        count += 1.0
    if consts[C_SLOT_SPHERE] >= 0.0:
        total += max(1.0 - d_sph / consts[C_TOL_SPHERE], 0.0)
        count += 1.0
    if consts[C_SLOT_SPIN] >= 0.0:
        total += max(1.0 - consts[C_RS] * e_psi / consts[C_TOL_SPIN], 0.0)
        count += 1.0
    return total / count if count > 0.0 else 0.0


@_jit
def reward(
    distance: float, d_obj: float, d_sph: float, e_psi: float, success: bool, cost: float,
    failed: bool, consts: FloatArray,
) -> float:  # fmt: skip
    """The reward (the one definition; docs/environments.md "Rewards").

    ``dense``, ``dense_scaling="total"`` (v0): ``-distance / d_max - cost``; the per-term
    scalings (``"per_term"``, ``"tolerance"``): ``-(w_o d_obj + w_p d_sph + w_q e_psi) -
    cost`` with the weights ``C_W_*`` of :func:`rolling_env.envs.config.dense_weights`
    (unused terms 0);
    ``sparse``: 0 on success, else -1. Then plus ``success_bonus`` on success, plus
    ``precision_bonus`` times :func:`precision` on success, minus ``off_surface_penalty`` if
    the episode failed (left the surface or singular).
    """
    if consts[C_DENSE] > 0.0:
        if consts[C_PER_TERM] > 0.0:
            scaled = consts[C_W_OBJECT] * d_obj + consts[C_W_SPHERE] * d_sph
            value = -(scaled + consts[C_W_SPIN] * e_psi) - cost
        else:
            value = -distance / consts[C_SCALE] - cost
    else:
        value = 0.0 if success else -1.0
    if success and consts[C_BONUS] > 0.0:
        value += consts[C_BONUS]
    if success and consts[C_PRECISION] > 0.0:
        value += consts[C_PRECISION] * precision(d_obj, d_sph, e_psi, consts)
    if failed:
        value -= consts[C_PENALTY]
    return value


@_jit
def _f32(x: float) -> float:
    """``x`` rounded to float32 (as the observation the agent gets), as a float64."""
    return float(np.float64(np.float32(x)))


@_jit
def _term(code: FloatArray, slot: float, k: int, f32: bool) -> float:
    """Component ``k`` of the term at ``slot`` of a goal encoding (0.0 if unused)."""
    if slot < 0.0:
        return 0.0
    x = code[int(slot) + k]
    return _f32(x) if f32 else x


@_jit
def _encoded_distances(
    a: FloatArray, d: FloatArray, f32: bool, arc: FloatArray, perimeter: FloatArray,
    geodesic: GeodesicArrays, consts: FloatArray,
) -> tuple[float, float, float, float, bool]:  # fmt: skip
    """Distances between goal encodings ``a``, ``d`` in the task's layout (the slots)."""
    o, p, q = consts[C_SLOT_OBJECT], consts[C_SLOT_SPHERE], consts[C_SLOT_SPIN]
    return _code_distances(
        _term(a, o, 0, f32), _term(a, o, 1, f32), _term(a, o, 2, f32),
        _term(a, p, 0, f32), _term(a, p, 1, f32), _term(a, p, 2, f32),
        _term(a, q, 0, f32), _term(a, q, 1, f32),
        _term(d, o, 0, f32), _term(d, o, 1, f32), _term(d, o, 2, f32),
        _term(d, p, 0, f32), _term(d, p, 1, f32), _term(d, p, 2, f32),
        _term(d, q, 0, f32), _term(d, q, 1, f32),
        arc, perimeter, geodesic, consts,
    )  # fmt: skip


@_jit
def _write_distances(
    out: FloatArray, b: int, distances: tuple[float, float, float, float, bool]
) -> None:
    """Row ``b`` of :func:`goal_distances`' output: total, d_obj, d_sph, spin, success."""
    total, d_obj, d_sph, e_psi, ok = distances
    out[b, 0] = total
    out[b, 1] = d_obj
    out[b, 2] = d_sph
    out[b, 3] = e_psi
    out[b, 4] = 1.0 if ok else 0.0


@_jit
def goal_distances(
    achieved: FloatArray, desired: FloatArray, arc: FloatArray, perimeter: FloatArray,
    geodesic: GeodesicArrays, consts: FloatArray, out: FloatArray,
) -> None:  # fmt: skip
    """Distances between goal encodings (N, goal_dim); writes out (N, 5).

    Columns: total, d_obj, d_sph, spin, success. Each row is computed by the same scalar
    code whatever N is, so a batch reproduces single calls bit for bit (SB3 checks that).
    """
    for b in range(achieved.shape[0]):
        _write_distances(
            out,
            b,
            _encoded_distances(achieved[b], desired[b], False, arc, perimeter, geodesic, consts),
        )


@_jit
def goal_rewards(
    achieved: FloatArray, desired: FloatArray, cost: FloatArray, failed: FloatArray,
    arc: FloatArray, perimeter: FloatArray, geodesic: GeodesicArrays, consts: FloatArray,
    out: FloatArray,
) -> None:  # fmt: skip
    """:func:`reward` of goal encodings (N, goal_dim) with per-row ``cost`` and ``failed``
    (N,) (failed where > 0); writes out (N,). This is ``compute_reward``."""
    for b in range(achieved.shape[0]):
        total, d_obj, d_sph, e_psi, ok = _encoded_distances(
            achieved[b], desired[b], False, arc, perimeter, geodesic, consts
        )
        out[b] = reward(total, d_obj, d_sph, e_psi, ok, cost[b], failed[b] > 0.0, consts)


@_jit
def prepare_actions(
    actions: FloatArray, consts: FloatArray, omega: FloatArray, slip: FloatArray,
    cost: FloatArray, raw: Any,
) -> int:  # fmt: skip
    """Clip ``raw`` actions (B, A) (any real dtype) to [-1, 1] into ``actions`` (B, A);
    scale them into omega (B, 3) rad/s and, with slip, slip (B, 2) m/s;
    ``cost[b] = action_cost * mean(a^2)``. ``raw`` may be ``actions`` itself.

    :return: -1, or the first row with a non-finite value (then nothing is written).
    """
    n, width = raw.shape
    finite = True
    for b in range(n):  # one branch-free pass (vectorises); rows are located only if needed
        for j in range(width):
            x = np.float64(raw[b, j])
            finite = finite and x - x == 0.0
    if not finite:
        for b in range(n):
            for j in range(width):
                if not math.isfinite(raw[b, j]):
                    return b
    action_cost, w_scale, v_scale = consts[C_ACTION_COST], consts[C_W_SCALE], consts[C_V_SCALE]
    for b in range(n):
        square = 0.0
        for j in range(width):
            x = min(max(np.float64(raw[b, j]), -1.0), 1.0)
            actions[b, j] = x
            square += x * x
        cost[b] = action_cost * (square / width)
    for b in range(n):
        omega[b, 0] = actions[b, 0] * w_scale
        omega[b, 1] = actions[b, 1] * w_scale
        omega[b, 2] = actions[b, 2] * w_scale
    if consts[C_SLIP] > 0.0:
        for b in range(n):
            slip[b, 0] = actions[b, 3] * v_scale
            slip[b, 1] = actions[b, 4] * v_scale
    return -1


@_jit
def prepare_action(
    actions: FloatArray, consts: FloatArray, omega: FloatArray, slip: FloatArray,
    cost: FloatArray, raw: Any,
) -> int:  # fmt: skip
    """:func:`prepare_actions` for one action ``raw`` (A,) into row 0 (the single envs)."""
    for j in range(raw.shape[0]):
        actions[0, j] = raw[j]
    return prepare_actions(actions, consts, omega, slip, cost, actions)


@_jit
def _wrap_pi(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi) (radians; unchanged if already there)."""
    if -math.pi <= angle < math.pi:
        return angle
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@_jit
def _squash(k: float) -> float:
    """``k / (1 + |k|)`` in [-1, 1] (feature 10's squashing), finite for any input: an
    infinite ``k`` gives its sign, NaN (a degenerate section) gives 0."""
    if math.isfinite(k):
        return k / (1.0 + abs(k))
    return 0.0 if math.isnan(k) else math.copysign(1.0, k)


@_jit
def sphere_read_off(
    w: float, x: float, y: float, z: float
) -> tuple[float, float, float, float, float, float, float]:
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


# ----------------------------------------------------------------------------- goal frame
# observation="goal_frame" (docs/environments.md, "Goal-frame observation"): the errors to
# the goal in the contact frame (x_g, y_g) the action uses, appended to the observation.
GOAL_FRAME_CLIP = 5.0
"""Each error vector of the goal-frame block is clipped in norm to this many of its units
(direction kept): 5 tolerances, beyond which only the direction is shown."""
GOAL_FRAME_STEP = 1e-4
"""Metres: the step of the central differences of the object distance (the direction of
the shortest path, :func:`object_log`); closer to the goal than ``4 GOAL_FRAME_STEP`` the
first-order log map (the metric direction) is used instead."""
N_CURVATURE = 3


def goal_frame_width(uses_sphere: bool, uses_spin: bool) -> int:
    """Columns of the goal-frame block of a task: the object error (2), the sphere error
    (2, if the task uses the sphere term), the spin error (1, if it uses spin) and the
    shape operator in the contact frame (3)."""
    return 2 + (2 if uses_sphere else 0) + (1 if uses_spin else 0) + N_CURVATURE


@_jit
def _clip_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    """``(x, y)`` scaled down to norm ``limit`` if longer (direction kept); 0 if not finite."""
    if not (math.isfinite(x) and math.isfinite(y)):
        return 0.0, 0.0
    norm = math.sqrt(x * x + y * y)
    if norm > limit:
        scale = limit / norm
        return x * scale, y * scale
    return x, y


@_jit
def object_log(
    u: float, v: float, gu: float, gv: float, m11: float, m12: float, m22: float,
    arc: FloatArray, perimeter: FloatArray, geodesic: GeodesicArrays, consts: FloatArray,
) -> tuple[float, float, float]:  # fmt: skip
    """The object error: the log map of the goal contact ``(gu, gv)`` at the contact ``(u,
    v)``, in the contact frame ``(x_g, y_g)`` (metres).

    Length: the object term ``d_obj`` (:func:`object_distance`: the geodesic on v1, the
    chart metric on v0). Direction: the start of the shortest path, i.e. minus the gradient
    of ``d_obj(., goal)`` at the contact, from central differences in the chart (steps of
    :data:`GOAL_FRAME_STEP` metres) mapped to the frame by ``J^-T`` (``J = [X_u, X_v] =
    [x_g, y_g] M``, ``M = [[m11, m12], [0, m22]]``). Within ``4 GOAL_FRAME_STEP`` of the goal
    (and wherever the differences are degenerate) the first-order log map ``M (wrap(gu -
    u), gv - v)`` gives the direction: there the distance is the local metric.

    :return: ``(e_x, e_y, d_obj)``.
    """
    d = object_distance(u, v, gu, gv, arc, perimeter, geodesic, consts)
    du = _wrap_pi(gu - u)
    dv = gv - v
    mx = m11 * du + m12 * dv
    my = m22 * dv
    if d > 4.0 * GOAL_FRAME_STEP:
        h_u = GOAL_FRAME_STEP / m11
        v_min, v_max = consts[C_V_MIN], consts[C_V_MAX]
        v_hi = min(v + GOAL_FRAME_STEP / m22, v_max)
        v_lo = max(v - GOAL_FRAME_STEP / m22, v_min)
        g_u = object_distance(u + h_u, v, gu, gv, arc, perimeter, geodesic, consts)
        g_u -= object_distance(u - h_u, v, gu, gv, arc, perimeter, geodesic, consts)
        g_u /= 2.0 * h_u
        g_v = 0.0
        if v_hi > v_lo:
            g_v = object_distance(u, v_hi, gu, gv, arc, perimeter, geodesic, consts)
            g_v -= object_distance(u, v_lo, gu, gv, arc, perimeter, geodesic, consts)
            g_v /= v_hi - v_lo
        # the gradient in the frame, G = J^-T g: m11 G_x = g_u, m12 G_x + m22 G_y = g_v
        gx = g_u / m11
        gy = (g_v - m12 * gx) / m22
        norm = math.sqrt(gx * gx + gy * gy)
        if norm > 1e-6 and math.isfinite(norm):
            return -gx * (d / norm), -gy * (d / norm), d
    norm = math.sqrt(mx * mx + my * my)
    if norm > 0.0 and math.isfinite(norm):
        return mx * (d / norm), my * (d / norm), d
    return 0.0, 0.0, d


@_jit
def _to_contact_plane(
    w: float, x: float, y: float, z: float, t_x: float, t_y: float, t_z: float
) -> tuple[float, float]:
    """The ``x_g, y_g`` components of ``A t``: a sphere-body vector ``t`` rotated into the
    object's contact frame by the pose's unit quaternion ``(w, x, y, z)`` (the first two
    rows of its rotation matrix, as in :func:`sphere_read_off`)."""
    e_x = (1.0 - 2.0 * (y * y + z * z)) * t_x + 2.0 * (x * y - w * z) * t_y
    e_x += 2.0 * (x * z + w * y) * t_z
    e_y = 2.0 * (x * y + w * z) * t_x + (1.0 - 2.0 * (x * x + z * z)) * t_y
    e_y += 2.0 * (y * z - w * x) * t_z
    return e_x, e_y


@_jit
def sphere_log(
    w: float, x: float, y: float, z: float, n_x: float, n_y: float, n_z: float, g_x: float,
    g_y: float, g_z: float, rs: float,
) -> tuple[float, float]:  # fmt: skip
    """The sphere error: the great-circle log map of the goal contact ``g`` at the contact
    ``n`` (unit points in the sphere's body frame), ``R_s theta`` long (metres, the task's
    ``d_sph``), rotated into the object's contact frame by the pose's rotation ``A``
    (sphere body -> ``(x_g, y_g, z_g)``, ``A n = -z_g``): the components along ``x_g,
    y_g``. Rolling moves both contact points by the same vector of that plane, so a roll
    changes this error and :func:`object_log`'s alike. At the antipode (``theta = pi``, no
    unique shortest path) the error is ``(pi R_s, 0)``."""
    c = n_x * g_x + n_y * g_y + n_z * g_z
    cx = n_y * g_z - n_z * g_y
    cy = n_z * g_x - n_x * g_z
    cz = n_x * g_y - n_y * g_x
    theta = math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), c)
    t_x, t_y, t_z = g_x - c * n_x, g_y - c * n_y, g_z - c * n_z  # tangent at n, |t| = sin
    norm = math.sqrt(t_x * t_x + t_y * t_y + t_z * t_z)
    if norm < 1e-12:
        return (rs * theta, 0.0) if c < 0.0 else (0.0, 0.0)
    scale = rs * theta / norm
    return _to_contact_plane(w, x, y, z, t_x * scale, t_y * scale, t_z * scale)


@_jit
def smallest_rotation(
    a_x: float, a_y: float, a_z: float, n_x: float, n_y: float, n_z: float, b_x: float,
    b_y: float, b_z: float,
) -> tuple[float, float, float]:  # fmt: skip
    """``b`` turned by the smallest rotation taking the unit vector ``a`` to the unit vector
    ``n`` (Rodrigues: ``R b = c b + k x b + k (k . b) / (1 + c)``, ``k = a x n``, ``c = a .
    n``); at the antipode (``1 + c <= 1e-9``: no unique smallest rotation) ``b`` itself.
    The transport of a tangent vector along the shortest great circle (:func:`spin_log`)."""
    c = a_x * n_x + a_y * n_y + a_z * n_z
    if 1.0 + c > 1e-9:
        k_x = a_y * n_z - a_z * n_y
        k_y = a_z * n_x - a_x * n_z
        k_z = a_x * n_y - a_y * n_x
        kb = (k_x * b_x + k_y * b_y + k_z * b_z) / (1.0 + c)
        t_x = c * b_x + (k_y * b_z - k_z * b_y) + k_x * kb
        t_y = c * b_y + (k_z * b_x - k_x * b_z) + k_y * kb
        t_z = c * b_z + (k_x * b_y - k_y * b_x) + k_z * kb
        return t_x, t_y, t_z
    return b_x, b_y, b_z


@_jit
def spin_log(
    w: float, x: float, y: float, z: float, n_x: float, n_y: float, n_z: float,
    goal: FloatArray,
) -> float:  # fmt: skip
    """The spin error in a goal-centred frame (radians, in [-pi, pi)): ``wrap(psi* -
    phi)``, ``phi`` the angle of ``A t`` in ``(x_g, -y_g)`` as ``psi`` is read
    (:func:`sphere_read_off`), where ``t`` is the goal's sphere frame vector ``x_s*``
    (``d n_s / d u_s`` at the goal contact ``n*``) carried to the contact ``n`` by the
    smallest rotation taking ``n*`` to ``n`` (:func:`smallest_rotation`). No chart at the
    current contact (no pole): the goal's chart is the task's definition of its spin. At
    ``n = n*`` this is ``wrap(psi* - psi)``, whose size is the task's ``spin_error``."""
    su, cu = math.sin(goal[G_US]), math.cos(goal[G_US])
    sv, cv = math.sin(goal[G_VS]), math.cos(goal[G_VS])
    t_x, t_y, t_z = smallest_rotation(
        goal[G_NX], goal[G_NY], goal[G_NZ], n_x, n_y, n_z, -su * cv, su * sv, cu
    )
    image_0, image_1 = _to_contact_plane(w, x, y, z, t_x, t_y, t_z)
    cos_phi, sin_phi = image_0, -image_1  # unnormalised: atan2 needs only the direction
    gc, gs = goal[G_COS], goal[G_SIN]
    return math.atan2(gs * cos_phi - gc * sin_phi, gc * cos_phi + gs * sin_phi)


@_jit
def goal_frame_features(
    o: FloatArray, start: int, u: float, v: float, pose: FloatArray, n_x: float, n_y: float,
    n_z: float, term: FloatArray, root: float, k: float, goal: FloatArray, arc: FloatArray,
    perimeter: FloatArray, geodesic: GeodesicArrays, consts: FloatArray,
) -> None:  # fmt: skip
    """Write the goal-frame block of one row into ``o[start:]`` (the layout of
    :func:`goal_frame_width`): the object error (:func:`object_log`) in ``C_OBS_OBJECT``
    units, the sphere error (:func:`sphere_log`) in ``C_OBS_SPHERE`` units, each clipped
    in norm to :data:`GOAL_FRAME_CLIP`; the spin error (:func:`spin_log`) in
    ``C_OBS_SPIN`` units clipped to +-:data:`GOAL_FRAME_CLIP`; then ``k_xx, k_xy, k_yy``,
    the shape operator in ``(x_g, y_g)`` in sphere units (``R_s k``), squashed as feature
    10 (``k / (1 + |k|)``). Contact frame and geometry: the exact model's carried terms
    (``m11, m12, m22, k_xx, k_xy, k_yy``); the paper model's local slice otherwise
    (``M = diag(sqrt(S1), alpha)``, shape ``(k_nu, 0, 0)``).

    :param term: the row's contact terms; ``root`` ``sqrt(S1)``; ``k`` ``R_s k_nu``.
    :param pose: the row's pose (6,); ``n_*`` its sphere contact point (body frame).
    :param goal: the row's goal (the ``G_*`` columns).
    """
    rs = consts[C_RS]
    m11, m12, m22 = root, 0.0, consts[C_ALPHA]
    c_xx, c_xy, c_yy = k, 0.0, 0.0
    if consts[C_MODEL_MARGIN] > 0.0:
        e11, e12, e22 = term[TERM_GEOMETRY], term[TERM_GEOMETRY + 1], term[TERM_GEOMETRY + 2]
        if e11 > 0.0 and e22 > 0.0 and math.isfinite(e12) and e11 + e22 < math.inf:
            m11, m12, m22 = e11, e12, e22
        c_xx = rs * term[TERM_GEOMETRY + 3]
        c_xy = rs * term[TERM_GEOMETRY + 4]
        c_yy = rs * term[TERM_GEOMETRY + 5]
    e_x, e_y, _ = object_log(
        u, v, goal[G_U], goal[G_V], m11, m12, m22, arc, perimeter, geodesic, consts
    )
    w, x, y, z = pose[2], pose[3], pose[4], pose[5]
    s_x = s_y = spin = 0.0
    if consts[C_SLOT_SPHERE] >= 0.0:
        s_x, s_y = sphere_log(w, x, y, z, n_x, n_y, n_z, goal[G_NX], goal[G_NY], goal[G_NZ], rs)
    if consts[C_SLOT_SPIN] >= 0.0:
        spin = spin_log(w, x, y, z, n_x, n_y, n_z, goal)
    write_goal_frame(o, start, e_x, e_y, s_x, s_y, spin, c_xx, c_xy, c_yy, consts)


@_jit
def write_goal_frame(
    o: FloatArray, start: int, e_x: float, e_y: float, s_x: float, s_y: float, spin: float,
    c_xx: float, c_xy: float, c_yy: float, consts: FloatArray,
) -> None:  # fmt: skip
    """Write a goal-frame block into ``o[start:]`` (the layout of :func:`goal_frame_width`)
    from its raw values, the one definition of its units and bounds: the object error
    ``(e_x, e_y)`` (metres, contact frame) in ``C_OBS_OBJECT`` units and the sphere error
    ``(s_x, s_y)`` (metres) in ``C_OBS_SPHERE`` units, each clipped in norm to
    :data:`GOAL_FRAME_CLIP`; the spin error ``spin`` (radians) in ``C_OBS_SPIN`` units clipped
    to +-:data:`GOAL_FRAME_CLIP`; the shape operator ``c_xx, c_xy, c_yy`` (sphere units,
    ``R_s k``) squashed as feature 10. Terms the task does not use (``C_SLOT_*`` < 0) are
    left out, as the layout says."""
    limit = GOAL_FRAME_CLIP
    scale = consts[C_OBS_OBJECT]
    o[start], o[start + 1] = _clip_norm(e_x / scale, e_y / scale, limit)
    j = start + 2
    if consts[C_SLOT_SPHERE] >= 0.0:
        scale = consts[C_OBS_SPHERE]
        o[j], o[j + 1] = _clip_norm(s_x / scale, s_y / scale, limit)
        j += 2
    if consts[C_SLOT_SPIN] >= 0.0:
        value = spin / consts[C_OBS_SPIN]
        o[j] = min(max(value, -limit), limit) if math.isfinite(value) else 0.0
        j += 1
    o[j] = _squash(c_xx)
    o[j + 1] = _squash(c_xy)
    o[j + 2] = _squash(c_yy)


# ----------------------------------------------------------------------------- relabelling
# HER replaces an observation's desired goal; the goal-frame block must then be recomputed
# towards the new goal (RollingContactEngine.relabel_observations). The stored features
# carry the whole configuration: (u_g, v_g) in features 0-2, n_s in 3-5, psi in 6-7 (the
# orientation A is fixed by n_s and psi: A n_s = -z_g, A x_s = (cos psi, -sin psi, 0)).
@_jit
def decode_states(features: FloatArray, consts: FloatArray, out: FloatArray) -> None:
    """Chart states ``[u_g, v_g, u_s, v_s, psi]`` (N, 5) of observation features (N, >= 8).

    ``u_g, v_g`` by :func:`decode_object` (``v_g`` clipped to the v range: the feature is
    clipped too); the sphere chart angles in the canonical chart the step reads them in
    (:func:`sphere_read_off`: ``u_s = atan2(n_z, |(n_x, n_y)|)`` in [-pi/2, pi/2], well
    conditioned near the poles, ``v_s = atan2(-n_y, n_x)``); ``psi = atan2(sin, cos)``.
    """
    v_min, v_max = consts[C_V_MIN], consts[C_V_MAX]
    for b in range(features.shape[0]):
        f = features[b]
        u, v = decode_object(f[0], f[1], f[2], consts)
        out[b, 0] = u
        out[b, 1] = min(max(v, v_min), v_max)
        out[b, 2] = math.atan2(f[5], math.sqrt(f[3] * f[3] + f[4] * f[4]))
        out[b, 3] = math.atan2(-f[4], f[3])
        out[b, 4] = math.atan2(f[7], f[6])


@_jit
def decode_goal(code: FloatArray, consts: FloatArray, goal: FloatArray) -> None:
    """The goal row (the ``G_*`` columns, written into ``goal``) of a goal encoding in the
    task's layout: the object term by :func:`decode_object`; the sphere point normalised,
    its chart angles as :func:`decode_states` reads them; the spin's cosine and sine. Terms
    the task ignores are 0 (the goal-frame block does not read them)."""
    for j in range(N_GOAL):
        goal[j] = 0.0
    o, p, q = consts[C_SLOT_OBJECT], consts[C_SLOT_SPHERE], consts[C_SLOT_SPIN]
    if o >= 0.0:
        i = int(o)
        goal[G_U], goal[G_V] = decode_object(code[i], code[i + 1], code[i + 2], consts)
    if p >= 0.0:
        i = int(p)
        g_x, g_y, g_z = code[i], code[i + 1], code[i + 2]
        norm = math.sqrt(g_x * g_x + g_y * g_y + g_z * g_z)
        if norm > 0.0:
            g_x, g_y, g_z = g_x / norm, g_y / norm, g_z / norm
        goal[G_NX], goal[G_NY], goal[G_NZ] = g_x, g_y, g_z
        goal[G_US] = math.atan2(g_z, math.sqrt(g_x * g_x + g_y * g_y))
        goal[G_VS] = math.atan2(-g_y, g_x)
    if q >= 0.0:
        i = int(q)
        goal[G_COS], goal[G_SIN] = code[i], code[i + 1]
        goal[G_PSI] = math.atan2(code[i + 1], code[i])


@_jit
def goal_frame_rows(
    poses: FloatArray, terms: FloatArray, goal_codes: FloatArray, arc: FloatArray,
    perimeter: FloatArray, geodesic: GeodesicArrays, consts: FloatArray, out: FloatArray,
) -> None:  # fmt: skip
    """The goal-frame blocks (N, :func:`goal_frame_width`) of poses (N, 6) with their
    contact terms (N, N_TERMS) towards goal encodings (N, g) (:func:`decode_goal`): the
    sphere read-off, section terms and :func:`goal_frame_features` of :func:`observe`, so
    a relabelled block is the step's towards that goal (up to the float32 rounding of the
    stored features and goal)."""
    rs = consts[C_RS]
    goal = np.empty(N_GOAL)
    for b in range(poses.shape[0]):
        w, x, y, z = poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5]
        _, _, n_x, n_y, n_z, _, _ = sphere_read_off(w, x, y, z)
        _, root, k = section_terms(terms[b, 0], terms[b, 1], terms[b, 2], rs)
        decode_goal(goal_codes[b], consts, goal)
        goal_frame_features(
            out[b], 0, poses[b, 0], poses[b, 1], poses[b], n_x, n_y, n_z, terms[b], root, k,
            goal, arc, perimeter, geodesic, consts,
        )  # fmt: skip


@_jit
def section_terms(r: float, r_u: float, r_uu: float, rs: float) -> tuple[float, float, float]:
    """``(R, sqrt(S1), R_s k_nu)`` of the section at a contact from its radius terms ``R,
    R_u, R_uu`` (metres; ``R`` floored at 0, ``S1 = R^2 + R_u^2`` at 1e-200 so that ``S1
    S1^(1/2)`` never underflows to 0 at a degenerate section, ``R = R_u = 0``)."""
    r = max(r, 0.0)
    s1 = max(r * r + r_u * r_u, 1e-200)
    root = math.sqrt(s1)
    return r, root, rs * (r * r - r * r_uu + 2.0 * r_u * r_u) / (s1 * root)


@_jit
def observe(
    poses: FloatArray, terms: FloatArray, goals: FloatArray, goal_codes: FloatArray,
    cost: FloatArray, failed: NDArray[np.bool_], elapsed: NDArray[np.int64], stepped: bool,
    breaks: FloatArray, table: FloatArray, arc: FloatArray, perimeter: FloatArray,
    geodesic: GeodesicArrays, consts: FloatArray, out: FloatArray, extras: FloatArray,
    angle_args: FloatArray,
) -> None:  # fmt: skip
    """Per-row observation, distances, reward and episode ends.

    :param poses: (B, 6) poses after the step, ``u_g`` in [-pi, pi).
    :param terms: (B, N_TERMS) their contact terms ``R, R_u, R_uu, sin u_g, cos u_g`` (and,
        if ``consts[C_MODEL_MARGIN]``, the exact model's ``R_s k_1, R_s k_2``); if
        ``consts[C_CLAMP_TERMS]`` is 0 they must already be those at the v-range-clamped
        ``v_g`` (a caller without coefficient tables does that itself).
    :param goals: (B, 10) goal rows (the ``G_*`` columns); ``goal_codes`` (B, g) their
        encodings in the task's layout.
    :param cost: (B,) action costs of the step; ``failed`` (B,) rows whose RK4 step was not
        finite (the kinematics kept their pose); ``elapsed`` (B,) steps of the episode,
        incremented here if ``stepped`` (False after a reset: no step was taken).
    :param breaks: (K + 1,) and ``table`` (K, 4, 2n + 1): the surface coefficient tables
        (any placeholder if the terms come clamped).
    :param arc: (n_v + 1, n_u + 1) tabulated section arc length; ``perimeter`` (n_v + 1,).
    :param geodesic: ``(rho, metric, params)`` of the surface's geodesic table (placeholders
        unless ``consts[C_GEODESIC]``; :attr:`RollingContactConfig.distance_tables`).
    :param consts: see the ``C_*`` indices.
    :param out: (B, :func:`row_width`) written: the Box observation (features 0-11, goal
        encoding, wrapped ``(u_g* - u_g) / pi``, ``(v_g* - v_g) / span``); with
        ``consts[C_GOAL_FRAME]``, (B, ``row_width + goal_frame_width``): then the
        goal-frame block (:func:`goal_frame_features`).
    :param extras: (N_EXTRAS, B) written: the ``X_*`` quantities of every row.
    :param angle_args: (6, B) written: the ``atan2`` arguments ``(y, x)`` of the chart
        angles ``u_s, v_s, psi`` in row pairs, so that
        ``(u_s, v_s, psi) = arctan2(angle_args[0::2], angle_args[1::2])``: numpy's SIMD
        ``arctan2`` over the batch is several times faster than a scalar call per row.
    """
    rs = consts[C_RS]
    v_min, v_max = consts[C_V_MIN], consts[C_V_MAX]
    half = 0.5 * (v_max - v_min)
    g = goal_codes.shape[1]
    clamp = consts[C_CLAMP_TERMS] > 0.0
    model_margin = consts[C_MODEL_MARGIN] > 0.0
    goal_reward = consts[C_GOAL_REWARD] > 0.0
    goal_frame = consts[C_GOAL_FRAME] > 0.0
    slot_o, slot_p, slot_q = consts[C_SLOT_OBJECT], consts[C_SLOT_SPHERE], consts[C_SLOT_SPIN]
    for b in range(poses.shape[0]):
        u, v = poses[b, 0], poses[b, 1]
        w, x, y, z = poses[b, 2], poses[b, 3], poses[b, 4], poses[b, 5]
        sin_u, cos_u = terms[b, 3], terms[b, 4]
        left = not (v_min <= v <= v_max)
        if clamp and left:  # off the surface (the episode ends): the nearest valid section
            v_c = min(max(v, v_min), v_max)
            r, r_u, r_uu = radius_terms_sincos(sin_u, cos_u, v_c, breaks, table)
        else:
            r, r_u, r_uu = terms[b, 0], terms[b, 1], terms[b, 2]
        r, root, k = section_terms(r, r_u, r_uu, rs)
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
        if model_margin:  # the exact model: both principal curvatures of X, carried
            o[10] = _squash(terms[b, TERM_MARGIN])
            o[11] = _squash(terms[b, TERM_K_MAX])
        else:
            o[10] = k / (1.0 + abs(k))
            o[11] = consts[C_FEATURE_11]
        gr = goals[b]
        for j in range(g):
            o[N_FEATURES + j] = goal_codes[b, j]
        du = _wrap_pi(gr[G_U] - u)
        o[N_FEATURES + g] = min(max(du / math.pi, -1.0), 1.0)
        o[N_FEATURES + g + 1] = min(max((gr[G_V] - v) / (v_max - v_min), -1.0), 1.0)
        if goal_frame:
            goal_frame_features(
                o, N_FEATURES + g + 2, u, v, poses[b], n_x, n_y, n_z, terms[b], root, k, gr,
                arc, perimeter, geodesic, consts,
            )  # fmt: skip
        total, d_obj, d_sph, spin, ok = _distances(
            u, v, n_x, n_y, n_z, cos_psi, sin_psi, gr[G_U], gr[G_V],
            gr[G_NX], gr[G_NY], gr[G_NZ], gr[G_COS], gr[G_SIN], arc, perimeter, geodesic,
            consts,
        )  # fmt: skip
        angle_args[0, b], angle_args[1, b] = su, cu
        angle_args[2, b], angle_args[3, b] = -n_y, n_x
        angle_args[4, b], angle_args[5, b] = sin_psi, cos_psi
        # the model's margin: the paper's 1 + R_s k_nu, or (exact model) the smallest
        # 1 + R_s k_i over both principal curvatures, carried by its stepper
        margin = terms[b, TERM_MARGIN] if model_margin else k
        singular = failed[b] or 1.0 + margin < consts[C_STOP]
        if stepped:
            elapsed[b] += 1
        if goal_reward:  # compute_reward of the float32 goals the agent observes
            use_o, use_p, use_q = slot_o >= 0.0, slot_p >= 0.0, slot_q >= 0.0
            code = goal_codes[b]
            g_total, g_obj, g_sph, g_psi, g_ok = _code_distances(
                _f32(o[0]) if use_o else 0.0, _f32(o[1]) if use_o else 0.0,
                _f32(o[2]) if use_o else 0.0,
                _f32(o[3]) if use_p else 0.0, _f32(o[4]) if use_p else 0.0,
                _f32(o[5]) if use_p else 0.0,
                _f32(o[6]) if use_q else 0.0, _f32(o[7]) if use_q else 0.0,
                _term(code, slot_o, 0, True), _term(code, slot_o, 1, True),
                _term(code, slot_o, 2, True),
                _term(code, slot_p, 0, True), _term(code, slot_p, 1, True),
                _term(code, slot_p, 2, True),
                _term(code, slot_q, 0, True), _term(code, slot_q, 1, True),
                arc, perimeter, geodesic, consts,
            )  # fmt: skip
            goal_terms = (g_total, g_obj, g_sph, g_psi, g_ok)
        else:
            goal_terms = (total, d_obj, d_sph, spin, ok)
        finish_row(
            extras, b, (total, d_obj, d_sph, spin, ok), goal_terms, singular, left, cost[b],
            elapsed[b], consts,
        )  # fmt: skip


@_jit
def finish_row(
    extras: FloatArray, b: int, distances: tuple[float, float, float, float, bool],
    goal_terms: tuple[float, float, float, float, bool], singular: bool, left: bool,
    cost: float, elapsed: int, consts: FloatArray,
) -> None:  # fmt: skip
    """Column ``b`` of the ``X_*`` rows from a row's terms (every engine's observation pass
    ends with it): the distances ``(total, d_obj, d_sph, e_psi, success)``, the flags, the
    action cost, the reward (:func:`reward` of ``distances``, or with ``C_GOAL_REWARD`` of
    ``goal_terms``, the terms of the float32 goal encodings) and the episode ends (failure;
    success with ``C_TERMINATE_ON_SUCCESS`` on the Box variant; truncation after
    ``C_MAX_STEPS`` steps, ``elapsed`` counted)."""
    fail = singular or left
    max_steps = consts[C_MAX_STEPS]
    if consts[C_GOAL_REWARD] > 0.0:
        g_total, g_obj, g_sph, g_psi, g_ok = goal_terms
        value = reward(g_total, g_obj, g_sph, g_psi, g_ok, cost, fail, consts)
        terminated = fail
    else:
        total, d_obj, d_sph, spin, ok = distances
        value = reward(total, d_obj, d_sph, spin, ok, cost, fail, consts)
        terminated = fail or (ok and consts[C_TERMINATE_ON_SUCCESS] > 0.0)
    truncated = (not terminated) and max_steps > 0.0 and elapsed >= max_steps
    total, d_obj, d_sph, spin, ok = distances
    extras[X_SUCCESS, b] = 1.0 if ok else 0.0
    extras[X_DISTANCE, b] = total
    extras[X_D_OBJ, b] = d_obj
    extras[X_D_SPH, b] = d_sph
    extras[X_SPIN, b] = spin
    extras[X_SINGULAR, b] = 1.0 if singular else 0.0
    extras[X_LEFT, b] = 1.0 if left else 0.0
    extras[X_COST, b] = cost
    extras[X_REWARD, b] = value
    extras[X_TERMINATED, b] = 1.0 if terminated else 0.0
    extras[X_TRUNCATED, b] = 1.0 if truncated else 0.0


# ----------------------------------------------------------------------------- surface banks
# A multi-object engine holds K surfaces and each row rolls on one of them (``index`` (B,)
# int64). The per-surface arguments of the kernels above are stacked along a first axis of
# length K: ``radius_bank`` (K, P) the packed radius tables (``compiled_surface.unpack``
# reads each row's own lengths; zero padding is never read), ``arc_bank`` (K, n_v + 1,
# n_u + 1), ``perimeter_bank`` (K, n_v + 1), the geodesic tables ``rho_bank``,
# ``metric_bank``, ``params_bank`` and ``consts_bank`` (K, N_CONSTS). Each row gets exactly
# the numbers of the one-surface kernel on its surface: the bank kernels call it.


@_jit
def observe_bank(
    poses: FloatArray, terms: FloatArray, goals: FloatArray, goal_codes: FloatArray,
    cost: FloatArray, failed: NDArray[np.bool_], elapsed: NDArray[np.int64], stepped: bool,
    index: NDArray[np.int64], radius_bank: FloatArray, arc_bank: FloatArray,
    perimeter_bank: FloatArray, rho_bank: NDArray[np.float32], metric_bank: FloatArray,
    params_bank: FloatArray, consts_bank: FloatArray, out: FloatArray, extras: FloatArray,
    angle_args: FloatArray,
) -> None:  # fmt: skip
    """:func:`observe` of rows on different surfaces (row ``b`` on surface ``index[b]``).

    The rows are grouped by surface (``surface_bank.group_rows``), each group gathered
    into contiguous scratch, passed to :func:`observe` with its surface's tables and
    constants, and scattered back into ``out``, ``extras``, ``angle_args`` and ``elapsed``.
    """
    order, starts = group_rows(index, consts_bank.shape[0])
    for k in range(consts_bank.shape[0]):
        if starts[k + 1] == starts[k]:
            continue
        rows = order[starts[k] : starts[k + 1]]
        g_poses, g_terms, g_goals, g_codes, g_cost, g_failed, g_elapsed = _gather(
            rows, poses, terms, goals, goal_codes, cost, failed, elapsed
        )
        g_out, g_extras, g_angles = _observe_group(
            k, g_poses, g_terms, g_goals, g_codes, g_cost, g_failed, g_elapsed, stepped,
            radius_bank, arc_bank, perimeter_bank, rho_bank, metric_bank, params_bank,
            consts_bank, out.shape[1],
        )  # fmt: skip
        _scatter_observation(
            rows, g_out, g_extras, g_angles, g_elapsed, out, extras, angle_args, elapsed
        )


GatheredRows = tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_],
    NDArray[np.int64],
]  # fmt: skip


@_jit
def _gather(
    rows: NDArray[np.int64], poses: FloatArray, terms: FloatArray, goals: FloatArray,
    goal_codes: FloatArray, cost: FloatArray, failed: NDArray[np.bool_],
    elapsed: NDArray[np.int64],
) -> GatheredRows:  # fmt: skip
    """Contiguous copies of rows ``rows`` (m,) of the per-row inputs of :func:`observe`."""
    m = rows.shape[0]
    n_terms, g = terms.shape[1], goal_codes.shape[1]
    g_poses = np.empty((m, 6))
    g_terms = np.empty((m, n_terms))
    g_goals = np.empty((m, N_GOAL))
    g_codes = np.empty((m, g))
    g_cost = np.empty(m)
    g_failed = np.empty(m, dtype=np.bool_)
    g_elapsed = np.empty(m, dtype=np.int64)
    for i in range(m):  # column loops: a row-slice assignment costs a view per row
        b = rows[i]
        for j in range(6):
            g_poses[i, j] = poses[b, j]
        for j in range(n_terms):
            g_terms[i, j] = terms[b, j]
        for j in range(N_GOAL):
            g_goals[i, j] = goals[b, j]
        for j in range(g):
            g_codes[i, j] = goal_codes[b, j]
        g_cost[i] = cost[b]
        g_failed[i] = failed[b]
        g_elapsed[i] = elapsed[b]
    return g_poses, g_terms, g_goals, g_codes, g_cost, g_failed, g_elapsed


@_jit
def _observe_group(
    k: int, poses: FloatArray, terms: FloatArray, goals: FloatArray, goal_codes: FloatArray,
    cost: FloatArray, failed: NDArray[np.bool_], elapsed: NDArray[np.int64], stepped: bool,
    radius_bank: FloatArray, arc_bank: FloatArray, perimeter_bank: FloatArray,
    rho_bank: NDArray[np.float32], metric_bank: FloatArray, params_bank: FloatArray,
    consts_bank: FloatArray, width: int,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """:func:`observe` of gathered rows (m of them) on surface ``k`` of the bank; returns
    their ``(out (m, width), extras (N_EXTRAS, m), angle_args (6, m))``."""
    m = poses.shape[0]
    out = np.empty((m, width))
    extras = np.empty((N_EXTRAS, m))
    angle_args = np.empty((6, m))
    breaks, table, _ = unpack(radius_bank[k])
    geodesic = (rho_bank[k], metric_bank[k], params_bank[k])
    observe(
        poses, terms, goals, goal_codes, cost, failed, elapsed, stepped, breaks, table,
        arc_bank[k], perimeter_bank[k], geodesic, consts_bank[k], out, extras, angle_args,
    )  # fmt: skip
    return out, extras, angle_args


@_jit
def _scatter_observation(
    rows: NDArray[np.int64], g_out: FloatArray, g_extras: FloatArray, g_angles: FloatArray,
    g_elapsed: NDArray[np.int64], out: FloatArray, extras: FloatArray,
    angle_args: FloatArray, elapsed: NDArray[np.int64],
) -> None:  # fmt: skip
    """Write :func:`_observe_group`'s results of gathered rows back to rows ``rows``."""
    for i in range(rows.shape[0]):
        b = rows[i]
        for j in range(out.shape[1]):
            out[b, j] = g_out[i, j]
        elapsed[b] = g_elapsed[i]
        for j in range(N_EXTRAS):
            extras[j, b] = g_extras[j, i]
        for j in range(6):
            angle_args[j, b] = g_angles[j, i]


@_jit
def goal_distances_bank(
    achieved: FloatArray, desired: FloatArray, index: NDArray[np.int64], arc_bank: FloatArray,
    perimeter_bank: FloatArray, rho_bank: NDArray[np.float32], metric_bank: FloatArray,
    params_bank: FloatArray, consts_bank: FloatArray, out: FloatArray,
) -> None:  # fmt: skip
    """:func:`goal_distances` with row ``b`` on surface ``index[b]``; writes out (N, 5)."""
    for b in range(achieved.shape[0]):
        k = index[b]
        geodesic = (rho_bank[k], metric_bank[k], params_bank[k])
        distances = _encoded_distances(
            achieved[b], desired[b], False, arc_bank[k], perimeter_bank[k], geodesic,
            consts_bank[k],
        )  # fmt: skip
        _write_distances(out, b, distances)


@_jit
def goal_rewards_bank(
    achieved: FloatArray, desired: FloatArray, cost: FloatArray, failed: FloatArray,
    index: NDArray[np.int64], arc_bank: FloatArray, perimeter_bank: FloatArray,
    rho_bank: NDArray[np.float32], metric_bank: FloatArray, params_bank: FloatArray,
    consts_bank: FloatArray, out: FloatArray,
) -> None:  # fmt: skip
    """:func:`goal_rewards` with row ``b`` on surface ``index[b]`` (``compute_reward`` of a
    multi-object env); writes out (N,)."""
    for b in range(achieved.shape[0]):
        k = index[b]
        consts = consts_bank[k]
        geodesic = (rho_bank[k], metric_bank[k], params_bank[k])
        total, d_obj, d_sph, e_psi, ok = _encoded_distances(
            achieved[b], desired[b], False, arc_bank[k], perimeter_bank[k], geodesic, consts
        )
        out[b] = reward(total, d_obj, d_sph, e_psi, ok, cost[b], failed[b] > 0.0, consts)


@_jit
def _stream(table: FloatArray) -> float:
    """Read ``table`` (1-D) in order, one value per 64-byte cache line, and return their sum
    (so that the reads are kept). Reading a surface's model table sequentially before its
    group's RK4 lets the hardware prefetcher bring it into cache at streaming bandwidth; the
    RK4's own reads are scattered and would each wait for memory (the K = 64 bank's model
    tables, 6.8 MB with the exact model, do not stay in the 2 MB L2 between groups; measured
    about 1.2 ms less per step at B = 4096, benchmarks/results/multi_object.md). Changes no
    result: it only reads."""
    total = 0.0
    for q in range(0, table.shape[0], 8):
        total += table[q]
    return total


_BANK_ADVANCES: dict[Any, Callable[..., float]] = {}


def bank_advance(tracked: Any) -> Callable[..., float]:
    """A multi-object engine's whole step in one compiled call: for each surface's group of
    rows, gather them once, run the model's tracked RK4 (``tracked``, the contract of
    ``paper_rk4.pose_rk4_tracked``) and then :func:`observe` on the gathered rows while the
    surface's tables are still in cache, and scatter the results back.

    ``advance(poses, omega, slip, model_bank, index, substeps, terms, goals, goal_codes,
    cost, failed, elapsed, radius_bank, arc_bank, perimeter_bank, rho_bank, metric_bank,
    params_bank, consts_bank, out, extras, angle_args)``: the arguments of
    ``surface_bank.bank_tracked_step`` and :func:`observe_bank` (``out`` of the RK4 is
    ``poses``). Row ``b`` gets exactly the numbers of the one-surface RK4 and observation on
    surface ``index[b]``. Compiled once per process and model (a closure over ``tracked``).
    Returns the sum of :func:`_stream`'s reads (meaningless; it keeps the reads).
    """
    advance = _BANK_ADVANCES.get(tracked)
    if advance is not None:
        return advance

    @numba.njit(nogil=True, error_model="numpy")
    def advance_bank(
        poses: FloatArray, omega: FloatArray, slip: FloatArray, model_bank: FloatArray,
        index: NDArray[np.int64], substeps: int, terms: FloatArray, goals: FloatArray,
        goal_codes: FloatArray, cost: FloatArray, failed: NDArray[np.bool_],
        elapsed: NDArray[np.int64], radius_bank: FloatArray, arc_bank: FloatArray,
        perimeter_bank: FloatArray, rho_bank: NDArray[np.float32], metric_bank: FloatArray,
        params_bank: FloatArray, consts_bank: FloatArray, out: FloatArray,
        extras: FloatArray, angle_args: FloatArray,
    ) -> float:  # fmt: skip
        order, starts = group_rows(index, consts_bank.shape[0])
        shared_slip = slip.shape[0] == 1
        streamed = 0.0
        for k in range(consts_bank.shape[0]):
            if starts[k + 1] == starts[k]:
                continue
            rows = order[starts[k] : starts[k + 1]]
            m = rows.shape[0]
            g_poses, g_terms, g_goals, g_codes, g_cost, g_failed, g_elapsed = _gather(
                rows, poses, terms, goals, goal_codes, cost, failed, elapsed
            )
            g_omega = np.empty((m, 3))
            g_slip = np.empty((1 if shared_slip else m, 2))
            for i in range(m):
                b = rows[i]
                for j in range(3):
                    g_omega[i, j] = omega[b, j]
                if not shared_slip:
                    g_slip[i, 0], g_slip[i, 1] = slip[b, 0], slip[b, 1]
            if shared_slip:
                g_slip[0, 0], g_slip[0, 1] = slip[0, 0], slip[0, 1]
            streamed += _stream(model_bank[k])  # the group's model table into cache first
            tracked(g_poses, g_omega, g_slip, model_bank[k], substeps, g_terms, g_poses, g_failed)
            g_out, g_extras, g_angles = _observe_group(
                k, g_poses, g_terms, g_goals, g_codes, g_cost, g_failed, g_elapsed, True,
                radius_bank, arc_bank, perimeter_bank, rho_bank, metric_bank, params_bank,
                consts_bank, out.shape[1],
            )  # fmt: skip
            _scatter_observation(
                rows, g_out, g_extras, g_angles, g_elapsed, out, extras, angle_args, elapsed
            )
            for i in range(m):  # the RK4's results: poses, contact terms, failure flags
                b = rows[i]
                for j in range(6):
                    poses[b, j] = g_poses[i, j]
                for j in range(terms.shape[1]):
                    terms[b, j] = g_terms[i, j]
                failed[b] = g_failed[i]
        return streamed

    _BANK_ADVANCES[tracked] = advance_bank
    return advance_bank
