"""Compiled (numba) per-row kernels of the atlas engine (the v2 ids): observation, distances,
reward and episode ends of contacts anywhere on the closed surface of an atlas.

After :class:`~rolling_env.kinematics.atlas_kernels.CompiledAtlasRoller` has stepped the
rows (:class:`~rolling_env.kinematics.atlas_kernels.AtlasState`: chart, ``(a, b)``, the
quaternion of ``A``, sphere body -> the chart's contact frame), :func:`observe_atlas` writes
per row, in one pass, the observation (layout :data:`FEATURE_NAMES`, then the desired-goal
encoding, then the goal-frame block of :func:`rolling_env.envs.kernels.write_goal_frame`),
the task distances, success, the singular / left-surface flags, the reward
(:func:`rolling_env.envs.kernels.reward`, the one definition) and the episode ends, into the
same ``kernels.X_*`` rows as the tube engine.

The object term is the atlas geodesic between any two contacts
(:mod:`rolling_env.geometry.atlas_geodesic`: all-pairs tables over a coarse mesh, looked up
at a contact in any chart; :class:`~rolling_env.geometry.atlas_geodesic.GeodesicTables`,
the kernels' ``geo`` argument). Each goal row carries the goal contact's chart and
coordinates, so the step's object error is
:func:`~rolling_env.geometry.atlas_geodesic.atlas_log_kernel` from the contact to the goal
contact, and its length ``d_obj`` is that kernel's distance, the same operations as
:func:`~rolling_env.geometry.atlas_geodesic.atlas_distance_kernel` (:func:`pair_distance`).

Chart-free quantities (continuous across chart switches): the contact point and normal in
the object frame, the sphere contact ``n_s``, the sphere's orientation ``R = F^T A`` in the
object frame (``F`` the contact frame rows), the principal curvatures, every distance and
the spin error (:func:`spin_error`). Chart-dependent: the contact frame ``(x_g, y_g)`` the
action uses (it turns about the normal by the switch angle at a chart switch; the goal-frame
2-vectors and shape operator turn with it), ``psi`` (the paper's spin angle, read against the
contact frame) and the chart's index and coordinates.

Goal encodings (achieved and desired, chart-free): ``(p - c) / size`` (3; ``c``, ``size``
the object's centre and radius, :class:`~rolling_env.envs.atlas_config.AtlasGeometry`),
then with the sphere term ``n_s`` (3), then with spin the first two columns of ``R`` (6).
:func:`encoded_terms` computes the distances of two encodings (``compute_reward``, HER):
the achieved and the desired contact are each located on the atlas from their points the
same way (every chart's inverse, the largest margin, allowing for the float32 rounding of
the encoding: :func:`locate_encoded`), and :func:`pair_distance` measures
the object term between them, so a relabelled goal anywhere on the surface gets the same
geodesic as a sampled one. An encoding whose point no chart holds (not an encoding of this
object) is reported as not located (the engine refuses it by name), never measured.

Relabelling (HER with the goal-frame observation): :func:`relabel_atlas` decodes a stored
observation's configuration (:func:`decode_configuration`: the chart, its coordinates and
``R``) and a desired goal's row (:func:`decode_goal_row`, located as :func:`encoded_terms`
locates it) and runs :func:`goal_frame_block`, the part of :func:`observe_atlas` that
writes the goal-frame block (one definition for the step and the relabelling).

Units: metres, radians.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from rolling_env.envs.kernels import (
    C_GOAL_FRAME,
    C_GOAL_REWARD,
    C_RS,
    C_SLOT_OBJECT,
    C_SLOT_SPHERE,
    C_SLOT_SPIN,
    C_STOP,
    C_TOL_SPHERE,
    C_TOL_SPIN,
    C_TOLERANCE,
    _f32,
    _squash,
    finish_row,
    reward,
    smallest_rotation,
    sphere_log,
    sphere_read_off,
    write_goal_frame,
)
from rolling_env.geometry.atlas_geodesic import (
    GeodesicTables,
    atlas_distance_kernel,
    atlas_log_kernel,
)
from rolling_env.kinematics.atlas_charts import chart_inverse, chart_jet
from rolling_env.kinematics.atlas_kernels import OUTSIDE_ATLAS, _locate, locate_within
from rolling_env.kinematics.compiled_surface import NON_FINITE, OK, OUT_OF_RANGE
from rolling_env.kinematics.exact_kernels import jet_geometry

FloatArray = NDArray[np.float64]

FEATURE_NAMES = (
    "p_x", "p_y", "p_z", "n_x", "n_y", "n_z", "ns_x", "ns_y", "ns_z",
    "r_00", "r_10", "r_20", "r_01", "r_11", "r_21", "cos_psi", "sin_psi", "k_1", "k_2",
    "chart", "chart_a", "chart_b",
)  # fmt: skip
"""The observation features of the atlas engine (the env docstring's table)."""
N_ATLAS_FEATURES = len(FEATURE_NAMES)
F_P, F_N, F_NS, F_R, F_PSI, F_K, F_CHART = 0, 3, 6, 9, 15, 17, 19

# Columns of the goal rows (B, N_GOAL_ATLAS): the goal contact's chart and coordinates
# (a, b) there, its point and normal (object frame), its sphere contact and the sphere's
# orientation R* (row-major, body -> object).
GA_CHART, GA_A, GA_B, GA_P, GA_N, GA_NS, GA_R = 0, 1, 2, 3, 6, 9, 12
N_GOAL_ATLAS = 21

# The atlas constants (the ``aconsts`` array): the object's centre and size (metres) and
# the number of charts.
A_CX, A_CY, A_CZ, A_SIZE, A_CHARTS = range(5)
N_ATLAS_CONSTS = 5
FAILED_STATUS = (OUTSIDE_ATLAS, OUT_OF_RANGE)
"""Step statuses that end an episode as ``left_surface`` (no chart holds the contact, or a
substep left its chart's domain); ``NON_FINITE`` is ``singular``."""


def _jit(function: Any) -> Any:
    # as envs.kernels: no fastmath, so that the step reward and compute_reward agree bit
    # for bit (both run encoded_terms on the same float64 values)
    return numba.njit(cache=True, nogil=True, error_model="numpy")(function)


def bound(dispatcher: Any, *args: Any) -> Any:
    """A zero-argument call of the compiled ``dispatcher`` on ``args`` that skips numba's
    per-call type dispatch (the compiled entry point of the arguments' types, compiled or
    loaded from the cache here): the hot-loop calls of an engine bind arrays that never
    change type, and the dispatch costs about as much as a single env's kernel run."""
    entry = dispatcher.compile(tuple(numba.typeof(arg) for arg in args))
    return functools.partial(entry, *args)


# ----------------------------------------------------------------------------- geometry
@_jit
def contact_geometry(atlas: Any, c: int, a: float, b: float) -> Any:
    """The contact point, the frame rows ``x_g, y_g, z_g`` and the shape operator ``k_xx,
    k_xy, k_yy`` (1/m, positive where convex) of chart ``c`` at ``(a, b)``."""
    kinds, starts, data, _ = atlas
    jet = chart_jet(kinds[c], data[starts[c] : starts[c + 1]], a, b)
    g = jet_geometry(jet[1], jet[2], jet[3], jet[4], jet[5])
    return jet[0], g[8], g[9], g[10], g[3], g[4], g[5]


@_jit
def principal_curvatures(k_xx: float, k_xy: float, k_yy: float) -> tuple[float, float]:
    """The eigenvalues ``k_1 <= k_2`` of the symmetric shape operator (1/m)."""
    mean = 0.5 * (k_xx + k_yy)
    half = math.sqrt(0.25 * (k_xx - k_yy) ** 2 + k_xy * k_xy)
    return mean - half, mean + half


@_jit
def _rotation(w: float, x: float, y: float, z: float) -> Any:
    """The rotation matrix of a unit quaternion as 9 floats (row-major)."""
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )  # fmt: skip


@_jit
def object_orientation(x_g: Any, y_g: Any, z_g: Any, q: Any) -> Any:
    """``R = F^T A`` (9 floats, row-major): the sphere's orientation, body -> object frame,
    from the contact frame rows ``F`` and ``A`` (the quaternion ``q``, body -> contact
    frame). Chart-free: a switch changes ``F`` and ``A`` together."""
    m = _rotation(q[0], q[1], q[2], q[3])
    return (
        _entry(x_g, y_g, z_g, m, 0, 0), _entry(x_g, y_g, z_g, m, 0, 1),
        _entry(x_g, y_g, z_g, m, 0, 2), _entry(x_g, y_g, z_g, m, 1, 0),
        _entry(x_g, y_g, z_g, m, 1, 1), _entry(x_g, y_g, z_g, m, 1, 2),
        _entry(x_g, y_g, z_g, m, 2, 0), _entry(x_g, y_g, z_g, m, 2, 1),
        _entry(x_g, y_g, z_g, m, 2, 2),
    )  # fmt: skip


@_jit
def _entry(x_g: Any, y_g: Any, z_g: Any, m: Any, i: int, j: int) -> float:
    """``(F^T A)[i, j]`` for the frame rows ``x_g, y_g, z_g`` and row-major ``A = m``."""
    return x_g[i] * m[j] + y_g[i] * m[3 + j] + z_g[i] * m[6 + j]


@_jit
def _apply(r: Any, v_x: float, v_y: float, v_z: float) -> tuple[float, float, float]:
    """``r v`` for a row-major 3 x 3 ``r``."""
    return (
        r[0] * v_x + r[1] * v_y + r[2] * v_z,
        r[3] * v_x + r[4] * v_y + r[5] * v_z,
        r[6] * v_x + r[7] * v_y + r[8] * v_z,
    )


@_jit
def spin_error(r_a: Any, n_a: Any, ns_a: Any, r_d: Any, n_d: Any, ns_d: Any) -> float:
    """The spin error of configuration ``a`` against the goal ``d`` (radians, (-pi, pi]),
    chart-free: a unit tangent ``e`` at the goal's sphere contact ``ns_d`` is carried on
    the sphere to ``ns_a`` (:func:`~rolling_env.envs.kernels.smallest_rotation`) and turned
    into the object frame by ``r_a``; its goal image ``r_d e`` is carried over the object
    from the goal normal ``n_d`` to ``n_a`` by the smallest rotation of the normals. The
    error is the angle from the second to the first about ``n_a``. Both carried vectors turn
    alike when ``e`` turns about ``ns_d``, so the error does not depend on ``e`` (here: the
    unit part of ``e_x``, or ``e_y`` where ``ns_d`` is near ``e_x``, orthogonal to ``ns_d``).
    At the goal contacts it is the sphere's turn about the normal against the goal's, i.e.
    v1's ``psi - psi*`` measured in the goal's chart, wherever the charts' frames point.

    :param r_a: (9,) ``R`` of ``a`` (body -> object frame); ``n_a`` (3,) its unit normal,
        ``ns_a`` (3,) its unit sphere contact; likewise ``r_d, n_d, ns_d`` of the goal.
    """
    h_x, h_y = (1.0, 0.0) if abs(ns_d[0]) < 0.9 else (0.0, 1.0)
    dot = h_x * ns_d[0] + h_y * ns_d[1]
    e_x, e_y, e_z = h_x - dot * ns_d[0], h_y - dot * ns_d[1], -dot * ns_d[2]
    norm = math.sqrt(e_x * e_x + e_y * e_y + e_z * e_z)
    e_x, e_y, e_z = e_x / norm, e_y / norm, e_z / norm
    t = smallest_rotation(ns_d[0], ns_d[1], ns_d[2], ns_a[0], ns_a[1], ns_a[2], e_x, e_y, e_z)
    s_x, s_y, s_z = _apply(r_a, t[0], t[1], t[2])
    g = _apply(r_d, e_x, e_y, e_z)
    w_x, w_y, w_z = smallest_rotation(
        n_d[0], n_d[1], n_d[2], n_a[0], n_a[1], n_a[2], g[0], g[1], g[2]
    )
    c_x = w_y * s_z - w_z * s_y
    c_y = w_z * s_x - w_x * s_z
    c_z = w_x * s_y - w_y * s_x
    sine = n_a[0] * c_x + n_a[1] * c_y + n_a[2] * c_z
    cosine = w_x * s_x + w_y * s_y + w_z * s_z
    return math.atan2(sine, cosine)


# ----------------------------------------------------------------------------- distances
@_jit
def pair_distance(
    c: int, a: float, b: float, p: FloatArray, n: FloatArray,
    c_d: int, a_d: float, b_d: float, p_d: FloatArray, n_d: FloatArray, geo: GeodesicTables,
) -> float:  # fmt: skip
    """The object term ``d_obj`` (metres) from the contact ``(c, a, b)`` at point ``p``
    (normal ``n``) to the goal contact ``(c_d, a_d, b_d)`` at ``p_d`` (normal ``n_d``), each
    in a chart holding it: the atlas geodesic between them
    (:func:`~rolling_env.geometry.atlas_geodesic.atlas_distance_kernel`; symmetric, zero at
    the same contact). :func:`observe_atlas` takes the same value from the log map."""
    return atlas_distance_kernel(c, a, b, p, n, c_d, a_d, b_d, p_d, n_d, geo)


@_jit
def _sphere_angle(n: Any, g: Any) -> float:
    """Great-circle angle (radians) between two sphere contacts (any lengths)."""
    cx = n[1] * g[2] - n[2] * g[1]
    cy = n[2] * g[0] - n[0] * g[2]
    cz = n[0] * g[1] - n[1] * g[0]
    return math.atan2(
        math.sqrt(cx * cx + cy * cy + cz * cz), n[0] * g[0] + n[1] * g[1] + n[2] * g[2]
    )


@_jit
def terms(
    d_obj: float, ns_a: Any, r_a: Any, n_a: Any, ns_d: Any, r_d: Any, n_d: Any,
    consts: FloatArray,
) -> tuple[float, float, float, float, bool]:  # fmt: skip
    """Task distance terms and success (as :func:`rolling_env.envs.kernels._distances`):
    ``(total, d_obj, d_sph, e_psi, success)`` from the object term ``d_obj`` (metres),
    the sphere contacts (great-circle arc ``R_s theta``) and the spin (:func:`spin_error`,
    its size; ``R_s e_psi`` counted); terms the task ignores are 0."""
    rs = consts[C_RS]
    total = 0.0
    ok = True
    d_sph = 0.0
    spin = 0.0
    if consts[C_SLOT_OBJECT] >= 0.0:
        total = d_obj
        ok = d_obj <= consts[C_TOLERANCE]
    else:
        d_obj = 0.0
    if consts[C_SLOT_SPHERE] >= 0.0:
        d_sph = rs * _sphere_angle(ns_a, ns_d)
        total += d_sph
        ok = ok and d_sph <= consts[C_TOL_SPHERE]
    if consts[C_SLOT_SPIN] >= 0.0:
        spin = abs(spin_error(r_a, n_a, ns_a, r_d, n_d, ns_d))
        total += rs * spin
        ok = ok and rs * spin <= consts[C_TOL_SPIN]
    return total, d_obj, d_sph, spin, ok


@_jit
def _unit(x: float, y: float, z: float) -> tuple[float, float, float]:
    norm = math.sqrt(x * x + y * y + z * z)
    if not norm > 0.0:
        return 0.0, 0.0, 1.0
    return x / norm, y / norm, z / norm


@_jit
def _decode_rotation(code: FloatArray, k: int) -> Any:
    """The rotation (row-major) of the 6 values ``code[k:k+6]`` (its first two columns;
    Gram-Schmidt, then their cross product)."""
    c0 = _unit(code[k], code[k + 1], code[k + 2])
    d = c0[0] * code[k + 3] + c0[1] * code[k + 4] + c0[2] * code[k + 5]
    c1 = _unit(code[k + 3] - d * c0[0], code[k + 4] - d * c0[1], code[k + 5] - d * c0[2])
    c2 = (
        c0[1] * c1[2] - c0[2] * c1[1], c0[2] * c1[0] - c0[0] * c1[2],
        c0[0] * c1[1] - c0[1] * c1[0],
    )  # fmt: skip
    return (c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
ENCODING_SLACK = 2.0**-23
"""How far (in units of the object's ``size``) beyond the atlas's own tolerance a goal
encoding's point may lie off the surface and still be located: float32 rounds each
coordinate of ``(p - c) / size`` (at most 1 in size) by up to ``2^-25``, so the point moves
by up to ``sqrt(3) 2^-25 size`` (1.8 nm on the 3.6 cm ellipsoid, more than the atlas's
1 nm); twice ``2^-24`` is allowed."""


@_jit
def locate_encoded(atlas: Any, point: Any, aconsts: FloatArray) -> Any:
    """``(chart, a, b, margin)`` of a goal encoding's point (metres, object frame):
    :func:`~rolling_env.kinematics.atlas_kernels._locate` over every chart with the atlas's
    tolerance plus :data:`ENCODING_SLACK` ``size`` (``margin = -inf``: no chart holds it)."""
    tolerance = atlas[3][2] + ENCODING_SLACK * aconsts[A_SIZE]
    return locate_within(atlas, -1, 0.0, 0.0, point, tolerance)


@_jit
def encoded_terms(
    achieved: FloatArray, desired: FloatArray, atlas: Any, geo: GeodesicTables,
    consts: FloatArray, aconsts: FloatArray, scratch: FloatArray,
) -> tuple[tuple[float, float, float, float, bool], bool]:  # fmt: skip
    """:func:`terms` of two goal encodings (module docstring): the definition behind
    ``compute_reward`` and the goal variant's step reward, and whether both encodings'
    points lie on the surface (``False``: no chart holds one of them; the terms are then
    those of ``d_obj = 0`` and must not be used).

    :param scratch: (4, 3) float64 work space (the located points and normals).
    """
    cx, cy, cz, size = aconsts[A_CX], aconsts[A_CY], aconsts[A_CZ], aconsts[A_SIZE]
    use_p, use_q = consts[C_SLOT_SPHERE] >= 0.0, consts[C_SLOT_SPIN] >= 0.0
    located = True
    d_obj = 0.0
    n_a = (0.0, 0.0, 1.0)
    n_d = (0.0, 0.0, 1.0)
    if consts[C_SLOT_OBJECT] >= 0.0 or use_q:
        p_a = (cx + size * achieved[0], cy + size * achieved[1], cz + size * achieved[2])
        p_d = (cx + size * desired[0], cy + size * desired[1], cz + size * desired[2])
        # both contacts located alike: the chart of largest margin and the surface point
        # X(a, b) there (an encoding is float32, a few nanometres off the surface:
        # locate_encoded allows for it)
        c, ta, tb, margin = locate_encoded(atlas, p_a, aconsts)
        cd, da, db, margin_d = locate_encoded(atlas, p_d, aconsts)
        located = margin > -math.inf and margin_d > -math.inf
        if located:
            x, _, _, z_a, _, _, _ = contact_geometry(atlas, c, ta, tb)
            x_d, _, _, z_d, _, _, _ = contact_geometry(atlas, cd, da, db)
            n_a, n_d = z_a, z_d
            for j in range(3):
                scratch[0, j], scratch[1, j] = x[j], z_a[j]
                scratch[2, j], scratch[3, j] = x_d[j], z_d[j]
            d_obj = pair_distance(
                c, ta, tb, scratch[0], scratch[1], cd, da, db, scratch[2], scratch[3], geo
            )
    k = 3
    ns_a = (0.0, 0.0, 1.0)
    ns_d = (0.0, 0.0, 1.0)
    if use_p:
        ns_a = _unit(achieved[3], achieved[4], achieved[5])
        ns_d = _unit(desired[3], desired[4], desired[5])
        k = 6
    r_a = _IDENTITY
    r_d = _IDENTITY
    if use_q:
        r_a = _decode_rotation(achieved, k)
        r_d = _decode_rotation(desired, k)
        if not use_p:  # the sphere contacts follow from R and the normals: R n_s = -n
            ns_a = (-(r_a[0] * n_a[0] + r_a[3] * n_a[1] + r_a[6] * n_a[2]),
                    -(r_a[1] * n_a[0] + r_a[4] * n_a[1] + r_a[7] * n_a[2]),
                    -(r_a[2] * n_a[0] + r_a[5] * n_a[1] + r_a[8] * n_a[2]))  # fmt: skip
            ns_d = (-(r_d[0] * n_d[0] + r_d[3] * n_d[1] + r_d[6] * n_d[2]),
                    -(r_d[1] * n_d[0] + r_d[4] * n_d[1] + r_d[7] * n_d[2]),
                    -(r_d[2] * n_d[0] + r_d[5] * n_d[1] + r_d[8] * n_d[2]))  # fmt: skip
    return terms(d_obj, ns_a, r_a, n_a, ns_d, r_d, n_d, consts), located


@_jit
def encoded_rewards(
    achieved: FloatArray, desired: FloatArray, cost: FloatArray, failed: FloatArray,
    atlas: Any, geo: GeodesicTables, consts: FloatArray, aconsts: FloatArray,
    out: FloatArray, located: NDArray[np.bool_],
) -> None:  # fmt: skip
    """:func:`~rolling_env.envs.kernels.reward` of goal encodings (N, g) with per-row
    ``cost`` and ``failed`` (N,) (failed where > 0) into ``out`` (N,): ``compute_reward``;
    ``located`` (N,) whether both encodings of a row lie on the surface (``out`` is 0
    where not: the caller refuses such rows)."""
    scratch = np.empty((4, 3))
    for i in range(achieved.shape[0]):
        (total, d_obj, d_sph, e_psi, ok), found = encoded_terms(
            achieved[i], desired[i], atlas, geo, consts, aconsts, scratch
        )
        located[i] = found
        out[i] = 0.0
        if found:
            out[i] = reward(total, d_obj, d_sph, e_psi, ok, cost[i], failed[i] > 0.0, consts)


@_jit
def encoded_distances(
    achieved: FloatArray, desired: FloatArray, atlas: Any, geo: GeodesicTables,
    consts: FloatArray, aconsts: FloatArray, out: FloatArray,
) -> None:  # fmt: skip
    """:func:`encoded_terms` of goal encodings (N, g) into ``out`` (N, 6): total, d_obj,
    d_sph, spin, success, located (1 where both encodings lie on the surface, else 0 and
    the other columns 0)."""
    scratch = np.empty((4, 3))
    for i in range(achieved.shape[0]):
        (total, d_obj, d_sph, e_psi, ok), found = encoded_terms(
            achieved[i], desired[i], atlas, geo, consts, aconsts, scratch
        )
        out[i, :] = 0.0
        if found:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = total, d_obj, d_sph, e_psi
            out[i, 4] = 1.0 if ok else 0.0
            out[i, 5] = 1.0


# ----------------------------------------------------------------------------- goal frame
@_jit
def goal_frame_work() -> Any:
    """Work arrays of :func:`goal_frame_block`: the contact point (3,), frame rows (3, 3),
    shape operator (3,), the goal contact's point (3,) and normal (3,)."""
    return np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3)


@_jit
def goal_row_terms(gr: FloatArray) -> Any:
    """The goal contact's normal ``n_d`` (3), sphere contact ``ns_d`` (3) and orientation
    ``r_d`` (9, row-major) of a goal row (the ``GA_*`` columns), as tuples."""
    n_d = (gr[GA_N], gr[GA_N + 1], gr[GA_N + 2])
    ns_d = (gr[GA_NS], gr[GA_NS + 1], gr[GA_NS + 2])
    r_d = (
        gr[GA_R], gr[GA_R + 1], gr[GA_R + 2], gr[GA_R + 3], gr[GA_R + 4], gr[GA_R + 5],
        gr[GA_R + 6], gr[GA_R + 7], gr[GA_R + 8],
    )  # fmt: skip
    return n_d, ns_d, r_d


@_jit
def goal_frame_block(
    o: FloatArray, start: int, c: int, a: float, b: float, q: Any, geometry: Any, ns: Any,
    rot: Any, gr: FloatArray, geo: GeodesicTables, consts: FloatArray, work: Any,
) -> float:  # fmt: skip
    """The goal-frame block of one configuration towards one goal row, written into
    ``o[start:]`` if ``consts[C_GOAL_FRAME]`` (:func:`~rolling_env.envs.kernels.write_goal_frame`:
    the object error, the atlas log map of the goal contact; the sphere error,
    :func:`~rolling_env.envs.kernels.sphere_log`; the spin error, :func:`spin_error`; the
    shape operator), and the object term ``d_obj`` (metres, the log map's length, the value
    of :func:`pair_distance`). The one definition behind the step (:func:`observe_atlas`)
    and the relabelling (:func:`relabel_atlas`).

    :param c: the contact's chart, ``a, b`` its coordinates there; ``q`` (4-tuple) the
        quaternion of ``A`` (sphere body -> that chart's contact frame).
    :param geometry: :func:`contact_geometry` at ``(c, a, b)``; ``ns`` the sphere contact
        (:func:`~rolling_env.envs.kernels.sphere_read_off` of ``q``); ``rot`` ``R``
        (:func:`object_orientation`).
    :param gr: the goal row (``GA_*`` columns); ``work``: :func:`goal_frame_work`.
    """
    rs = consts[C_RS]
    x, x_g, y_g, z_g, k_xx, k_xy, k_yy = geometry
    point, frame, shape, goal_point, goal_normal = work
    for j in range(3):
        point[j] = x[j]
        frame[0, j], frame[1, j], frame[2, j] = x_g[j], y_g[j], z_g[j]
        goal_point[j], goal_normal[j] = gr[GA_P + j], gr[GA_N + j]
    shape[0], shape[1], shape[2] = k_xx, k_xy, k_yy
    n_d, ns_d, r_d = goal_row_terms(gr)
    # the log map to the goal contact; its length is pair_distance's value (the same
    # lookup and blend, frame[2] the normal), so d_obj is not measured twice
    e_x, e_y, d_obj = atlas_log_kernel(
        c, a, b, point, frame, shape, int(gr[GA_CHART]), gr[GA_A], gr[GA_B], goal_point,
        goal_normal, geo,
    )  # fmt: skip
    if consts[C_GOAL_FRAME] > 0.0:
        s_x = s_y = spin = 0.0
        if consts[C_SLOT_SPHERE] >= 0.0:
            s_x, s_y = sphere_log(
                q[0], q[1], q[2], q[3], ns[0], ns[1], ns[2], ns_d[0], ns_d[1], ns_d[2], rs
            )
        if consts[C_SLOT_SPIN] >= 0.0:
            spin = spin_error(rot, z_g, ns, r_d, n_d, ns_d)
        write_goal_frame(
            o, start, e_x, e_y, s_x, s_y, spin, rs * k_xx, rs * k_xy, rs * k_yy, consts
        )
    return d_obj


# ----------------------------------------------------------------------------- observe
@_jit
def observe_atlas(
    chart: NDArray[np.int64], a: FloatArray, b: FloatArray, quat: FloatArray,
    status: NDArray[np.int8], goals: FloatArray, goal_codes: FloatArray, cost: FloatArray,
    elapsed: NDArray[np.int64], stepped: bool, atlas: Any, geo: GeodesicTables,
    chart_scales: FloatArray,
    consts: FloatArray, aconsts: FloatArray, out: FloatArray, extras: FloatArray,
) -> None:  # fmt: skip
    """Per-row observation, distances, reward and episode ends (module docstring).

    :param chart: (B,) chart index of each row's :class:`AtlasState` after the step.
    :param a: (B,) first chart coordinate.
    :param b: (B,) second chart coordinate.
    :param quat: (B, 4) quaternion of ``A``.
    :param status: (B,) the step's statuses (``OK`` after a reset).
    :param goals: (B, :data:`N_GOAL_ATLAS`) goal rows (the goal contact's chart,
        coordinates, point, normal; sphere contact, orientation); ``goal_codes`` (B, g)
        their encodings.
    :param cost: (B,) action costs; ``elapsed`` (B,) steps, incremented if ``stepped``.
    :param atlas: the :class:`~rolling_env.kinematics.atlas_kernels.PackedAtlas`;
        ``geo`` the atlas geodesic tables (``AtlasGeodesics.tables()``).
    :param chart_scales: (C, 4) ``a0, a_half, b0, b_half``: chart coordinate features
        ``(a - a0) / a_half``, ``(b - b0) / b_half`` (clipped to [-1, 1]).
    :param consts: the ``kernels.C_*`` constants; ``aconsts`` the ``A_*`` ones.
    :param out: (B, 22 + g [+ goal-frame width]) written; ``extras`` (N_EXTRAS, B).
    """
    rs = consts[C_RS]
    g = goal_codes.shape[1]
    cx, cy, cz, size = aconsts[A_CX], aconsts[A_CY], aconsts[A_CZ], aconsts[A_SIZE]
    last_chart = max(aconsts[A_CHARTS] - 1.0, 1.0)
    goal_reward = consts[C_GOAL_REWARD] > 0.0
    use_p, use_q = consts[C_SLOT_SPHERE] >= 0.0, consts[C_SLOT_SPIN] >= 0.0
    work = goal_frame_work()
    scratch = np.empty((4, 3))
    achieved = np.empty(g)
    desired = np.empty(g)
    for r in range(chart.shape[0]):
        c = chart[r]
        q = (quat[r, 0], quat[r, 1], quat[r, 2], quat[r, 3])
        geometry = contact_geometry(atlas, c, a[r], b[r])
        x, x_g, y_g, z_g, k_xx, k_xy, k_yy = geometry
        k_1, k_2 = principal_curvatures(k_xx, k_xy, k_yy)
        _, _, n_x, n_y, n_z, cos_psi, sin_psi = sphere_read_off(q[0], q[1], q[2], q[3])
        rot = object_orientation(x_g, y_g, z_g, q)
        o = out[r]
        o[F_P] = min(max((x[0] - cx) / size, -1.0), 1.0)
        o[F_P + 1] = min(max((x[1] - cy) / size, -1.0), 1.0)
        o[F_P + 2] = min(max((x[2] - cz) / size, -1.0), 1.0)
        for j in range(3):
            o[F_N + j] = z_g[j]
            o[F_R + j] = rot[3 * j]  # column 0
            o[F_R + 3 + j] = rot[3 * j + 1]  # column 1
        o[F_NS] = min(max(n_x, -1.0), 1.0)
        o[F_NS + 1] = min(max(n_y, -1.0), 1.0)
        o[F_NS + 2] = min(max(n_z, -1.0), 1.0)
        o[F_PSI], o[F_PSI + 1] = cos_psi, sin_psi
        o[F_K], o[F_K + 1] = _squash(rs * k_1), _squash(rs * k_2)
        o[F_CHART] = 2.0 * c / last_chart - 1.0
        o[F_CHART + 1] = min(max((a[r] - chart_scales[c, 0]) / chart_scales[c, 1], -1.0), 1.0)
        o[F_CHART + 2] = min(max((b[r] - chart_scales[c, 2]) / chart_scales[c, 3], -1.0), 1.0)
        gr = goals[r]
        for j in range(g):
            o[N_ATLAS_FEATURES + j] = goal_codes[r, j]
        ns = (n_x, n_y, n_z)
        d_obj = goal_frame_block(
            o, N_ATLAS_FEATURES + g, c, a[r], b[r], q, geometry, ns, rot, gr, geo, consts, work
        )
        n_d, ns_d, r_d = goal_row_terms(gr)
        total, d_obj, d_sph, e_psi, ok = terms(d_obj, ns, rot, z_g, ns_d, r_d, n_d, consts)
        code = status[r]
        singular = code == NON_FINITE or 1.0 + rs * k_1 < consts[C_STOP]
        left = code != OK and code != NON_FINITE  # OUTSIDE_ATLAS, OUT_OF_RANGE, BAD_INPUT
        if stepped:
            elapsed[r] += 1
        if goal_reward:  # compute_reward of the float32 goals the agent observes
            for j in range(3):
                achieved[j] = _f32(o[F_P + j])
            k = 3
            if use_p:
                for j in range(3):
                    achieved[k + j] = _f32(o[F_NS + j])
                k += 3
            if use_q:
                for j in range(6):
                    achieved[k + j] = _f32(o[F_R + j])
            for j in range(g):
                desired[j] = _f32(goal_codes[r, j])
            goal_terms, found = encoded_terms(
                achieved, desired, atlas, geo, consts, aconsts, scratch
            )
            if not found:  # never for the env's own encodings (on the surface to float32
                # rounding, a few nm); a guard so that no unmeasured term is rewarded
                goal_terms = (total, d_obj, d_sph, e_psi, ok)
        else:
            goal_terms = (total, d_obj, d_sph, e_psi, ok)
        finish_row(
            extras, r, (total, d_obj, d_sph, e_psi, ok), goal_terms, singular, left, cost[r],
            elapsed[r], consts,
        )  # fmt: skip


# ----------------------------------------------------------------------------- relabelling
@_jit
def _quaternion(m: Any) -> tuple[float, float, float, float]:
    """The unit quaternion ``(w, x, y, z)`` of a rotation matrix (9 floats, row-major;
    Shepperd's method: the largest of ``4 w^2, 4 x^2, 4 y^2, 4 z^2`` is the pivot)."""
    trace = m[0] + m[4] + m[8]
    if trace >= m[0] and trace >= m[4] and trace >= m[8]:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        w, x, y, z = 0.25 * s, (m[7] - m[5]) / s, (m[2] - m[6]) / s, (m[3] - m[1]) / s
    elif m[0] >= m[4] and m[0] >= m[8]:
        s = 2.0 * math.sqrt(max(1.0 + m[0] - m[4] - m[8], 0.0))
        w, x, y, z = (m[7] - m[5]) / s, 0.25 * s, (m[1] + m[3]) / s, (m[2] + m[6]) / s
    elif m[4] >= m[8]:
        s = 2.0 * math.sqrt(max(1.0 + m[4] - m[0] - m[8], 0.0))
        w, x, y, z = (m[2] - m[6]) / s, (m[1] + m[3]) / s, 0.25 * s, (m[5] + m[7]) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + m[8] - m[0] - m[4], 0.0))
        w, x, y, z = (m[3] - m[1]) / s, (m[2] + m[6]) / s, (m[5] + m[7]) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    return w / norm, x / norm, y / norm, z / norm


@_jit
def decode_configuration(
    f: FloatArray, atlas: Any, chart_scales: FloatArray, aconsts: FloatArray
) -> tuple[int, float, float, tuple[float, float, float, float]]:
    """The configuration ``(chart, a, b, q)`` of stored observation features ``f``
    (:data:`FEATURE_NAMES`, float32 values as float64): the chart index from feature 19
    (``2 c / (C - 1) - 1``: exact in float32 for any practical ``C``); ``(a, b)`` from
    features 20-21 used directly (``a0 + a_half f``; float32 keeps ``2^-24`` of ``a_half``:
    about 2e-7 rad on a tube chart, 3 nm on a 2 cm object), or, where a feature is clipped
    at +-1 (a coordinate outside its scale's range), by that chart's inverse of the stored
    point (features 0-2, ``c + size f``: to ``2^-24 size`` per coordinate, projected on the
    surface); ``q`` the quaternion of ``A = F R`` with ``F`` the chart's frame rows at
    ``(a, b)`` and ``R`` the stored first two columns (features 9-14) completed by
    Gram-Schmidt and their cross product (to about 1e-7 rad)."""
    kinds, starts, data, _ = atlas
    charts = int(aconsts[A_CHARTS])
    last_chart = max(aconsts[A_CHARTS] - 1.0, 1.0)
    c = min(max(int(0.5 * (f[F_CHART] + 1.0) * last_chart + 0.5), 0), charts - 1)
    fa, fb = f[F_CHART + 1], f[F_CHART + 2]
    if abs(fa) < 1.0 and abs(fb) < 1.0:
        a = chart_scales[c, 0] + chart_scales[c, 1] * fa
        b = chart_scales[c, 2] + chart_scales[c, 3] * fb
    else:
        cx, cy, cz, size = aconsts[A_CX], aconsts[A_CY], aconsts[A_CZ], aconsts[A_SIZE]
        p = (cx + size * f[F_P], cy + size * f[F_P + 1], cz + size * f[F_P + 2])
        a, b = chart_inverse(kinds[c], data[starts[c] : starts[c + 1]], p)
    _, x_g, y_g, z_g, _, _, _ = contact_geometry(atlas, c, a, b)
    r = _decode_rotation(f, F_R)
    m = (
        x_g[0] * r[0] + x_g[1] * r[3] + x_g[2] * r[6],
        x_g[0] * r[1] + x_g[1] * r[4] + x_g[2] * r[7],
        x_g[0] * r[2] + x_g[1] * r[5] + x_g[2] * r[8],
        y_g[0] * r[0] + y_g[1] * r[3] + y_g[2] * r[6],
        y_g[0] * r[1] + y_g[1] * r[4] + y_g[2] * r[7],
        y_g[0] * r[2] + y_g[1] * r[5] + y_g[2] * r[8],
        z_g[0] * r[0] + z_g[1] * r[3] + z_g[2] * r[6],
        z_g[0] * r[1] + z_g[1] * r[4] + z_g[2] * r[7],
        z_g[0] * r[2] + z_g[1] * r[5] + z_g[2] * r[8],
    )  # A = F R
    return c, a, b, _quaternion(m)


@_jit
def decode_goal_row(
    code: FloatArray, atlas: Any, consts: FloatArray, aconsts: FloatArray, gr: FloatArray
) -> bool:
    """The goal row (``GA_*`` columns, into ``gr``) of a desired-goal encoding, decoded as
    :func:`encoded_terms` decodes it: the point located on the atlas (every chart's inverse,
    the largest margin: :func:`locate_encoded`) and the
    surface point and normal there; ``n_s`` normalised (with the sphere term; else ``-R^T
    n`` with spin); ``R`` by Gram-Schmidt of its first two columns (with spin; else the
    identity). ``False`` (``gr`` not written): no chart holds the point."""
    cx, cy, cz, size = aconsts[A_CX], aconsts[A_CY], aconsts[A_CZ], aconsts[A_SIZE]
    use_p, use_q = consts[C_SLOT_SPHERE] >= 0.0, consts[C_SLOT_SPIN] >= 0.0
    p_d = (cx + size * code[0], cy + size * code[1], cz + size * code[2])
    cd, da, db, margin = locate_encoded(atlas, p_d, aconsts)
    if not margin > -math.inf:
        return False
    x_d, _, _, n_d, _, _, _ = contact_geometry(atlas, cd, da, db)
    k = 3
    ns_d = (0.0, 0.0, 1.0)
    if use_p:
        ns_d = _unit(code[3], code[4], code[5])
        k = 6
    r_d = _IDENTITY
    if use_q:
        r_d = _decode_rotation(code, k)
        if not use_p:  # R n_s = -n
            ns_d = (-(r_d[0] * n_d[0] + r_d[3] * n_d[1] + r_d[6] * n_d[2]),
                    -(r_d[1] * n_d[0] + r_d[4] * n_d[1] + r_d[7] * n_d[2]),
                    -(r_d[2] * n_d[0] + r_d[5] * n_d[1] + r_d[8] * n_d[2]))  # fmt: skip
    gr[GA_CHART], gr[GA_A], gr[GA_B] = cd, da, db
    for j in range(3):
        gr[GA_P + j], gr[GA_N + j], gr[GA_NS + j] = x_d[j], n_d[j], ns_d[j]
    for j in range(9):
        gr[GA_R + j] = r_d[j]
    return True


@_jit
def relabel_atlas(
    features: FloatArray, codes: FloatArray, atlas: Any, geo: GeodesicTables,
    chart_scales: FloatArray, consts: FloatArray, aconsts: FloatArray, out: FloatArray,
    located: NDArray[np.bool_],
) -> None:  # fmt: skip
    """The goal-frame blocks (N, w) of stored observation features (N, 22) towards goal
    encodings (N, g), into ``out``: each row's configuration by :func:`decode_configuration`,
    its goal row by :func:`decode_goal_row`, then the step's :func:`goal_frame_block`
    (``consts[C_GOAL_FRAME]`` must be set). ``located`` (N,): whether the goal's point lies
    on the surface (``out`` is 0 where not: the caller refuses such rows)."""
    work = goal_frame_work()
    gr = np.zeros(N_GOAL_ATLAS)
    for r in range(features.shape[0]):
        out[r, :] = 0.0
        located[r] = decode_goal_row(codes[r], atlas, consts, aconsts, gr)
        if not located[r]:
            continue
        c, a, b, q = decode_configuration(features[r], atlas, chart_scales, aconsts)
        geometry = contact_geometry(atlas, c, a, b)
        _, _, n_x, n_y, n_z, _, _ = sphere_read_off(q[0], q[1], q[2], q[3])
        rot = object_orientation(geometry[1], geometry[2], geometry[3], q)
        goal_frame_block(
            out[r], 0, c, a, b, q, geometry, (n_x, n_y, n_z), rot, gr, geo, consts, work
        )


# ----------------------------------------------------------------------------- sampling
@_jit
def project_points(
    atlas: Any, points: FloatArray, hint: NDArray[np.int64], chart: NDArray[np.int64],
    a: FloatArray, b: FloatArray, margin: FloatArray,
) -> None:  # fmt: skip
    """Points near the surface (N, 3) projected on it by chart ``hint[i]``'s inverse, then
    located: the chart of largest margin over every chart that reproduces the projected
    point to the atlas's tolerance, its coordinates there and that margin (``-inf``: no
    chart holds it)."""
    kinds, starts, data, _ = atlas
    for i in range(points.shape[0]):
        h = hint[i]
        table = data[starts[h] : starts[h + 1]]
        p = (points[i, 0], points[i, 1], points[i, 2])
        ha, hb = chart_inverse(kinds[h], table, p)
        if not (math.isfinite(ha) and math.isfinite(hb)):
            chart[i], a[i], b[i], margin[i] = -1, math.nan, math.nan, -math.inf
            continue
        x = chart_jet(kinds[h], table, ha, hb)[0]
        chart[i], a[i], b[i], margin[i] = _locate(atlas, -1, 0.0, 0.0, x)


@_jit
def contact_frames(
    atlas: Any, chart: NDArray[np.int64], a: FloatArray, b: FloatArray, rs: float,
    points: FloatArray, frames: FloatArray, margins: FloatArray,
) -> None:  # fmt: skip
    """Per contact its point (N, 3), frame rows (N, 3, 3) and curvature margin
    ``min_i (1 + R_s k_i)`` (N,) (the singularity test of :func:`observe_atlas`)."""
    for i in range(chart.shape[0]):
        x, x_g, y_g, z_g, k_xx, k_xy, k_yy = contact_geometry(atlas, chart[i], a[i], b[i])
        for j in range(3):
            points[i, j] = x[j]
            frames[i, 0, j], frames[i, 1, j], frames[i, 2, j] = x_g[j], y_g[j], z_g[j]
        margins[i] = 1.0 + rs * principal_curvatures(k_xx, k_xy, k_yy)[0]
