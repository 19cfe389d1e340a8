"""Vector fields of the rolling-contact kinematics (paper Eq. 11-12, corrected), in numpy.

Conventions (see docs/kinematics.md for the picture):

- object chart ``f_g(u, v) = [R(u, v) cos u, R(u, v) sin u, alpha v]`` (paper Eq. 6, local
  slices: the kinematics uses ``R, R_u, R_uu`` at the contact and ignores ``R_v``);
- object contact frame ``x_g = f_u/|f_u|``, ``y_g = f_v/|f_v|``, ``z_g = x_g x y_g``
  (outward); sphere chart ``f_s(u_s, v_s) = R_s [cos u_s cos v_s, -cos u_s sin v_s, sin u_s]``
  with its Gauss frame (``z_s`` outward, ``z_s = -z_g`` at the contact);
- ``psi`` is Montana's contact angle: ``[x_s, y_s] = [x_g, y_g] R_psi`` with the reflection
  ``R_psi = [[cos psi, -sin psi], [-sin psi, -cos psi]]``;
- ``omega = (w_x, w_y, w_z)`` is the angular velocity of the object relative to the sphere in
  ``(x_g, y_g, z_g)`` (rad/s): the sphere spins at ``-(w_x x_g + w_y y_g + w_z z_g)`` relative
  to the object; ``slip = (v_x, v_y)`` is the velocity of the object's contact point relative
  to the sphere's (m/s), ``v_z = 0``.

With ``S1 = R^2 + R_u^2``, ``S2 = R^2 - R R_uu + 2 R_u^2`` and ``D = R_s S2 + S1^(3/2)``::

    g1 = [0, R_s/alpha, -sin psi, -cos psi / cos u_s, tan u_s cos psi]
    g2 = [-R_s S1, 0, -S1^(3/2) cos psi, S1^(3/2) sin psi / cos u_s,
          -S1^(3/2) sin psi tan u_s] / D
    g3 = [0, 0, 0, 0, 1]
    h_x = [-S1, 0, S2 cos psi, -S2 sin psi / cos u_s, S2 sin psi tan u_s] / D   (slip v_x)
    h_y = [0, -1/alpha, 0, 0, 0]                                              (slip v_y)

    x_dot = g1 w_x + g2 w_y + g3 w_z + h_x v_x + h_y v_y
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.surfaces import HasRadiusDerivatives, SurfaceLike

FloatArray = NDArray[np.float64]

SINGULAR_EPS = 1e-12
"""In the right-hand sides (numpy here, compiled in :mod:`.paper_rhs`), ``|D| <= SINGULAR_EPS
S1^(3/2)`` or ``|cos u_s| <= SINGULAR_EPS`` yields NaN, which the callers turn into a
SingularityError (one definition for both paths)."""


def radius_terms(
    surface: SurfaceLike, u: ArrayLike, v: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``R, R_u, R_uu`` of ``surface`` at ``(u, v)`` (metres), broadcast together.

    One ``radius_derivatives(u, v)`` call for surfaces with that capability
    (:class:`~rolling_env.surfaces.HasRadiusDerivatives`), otherwise three calls of
    ``surface.radius(u, v, du)``.
    """
    if isinstance(surface, HasRadiusDerivatives):
        r, r_u, r_uu = surface.radius_derivatives(u, v)
    else:
        r, r_u, r_uu = (surface.radius(u, v, du=k) for k in range(3))
    r, r_u, r_uu = np.broadcast_arrays(r, r_u, r_uu)
    return (
        np.asarray(r, dtype=np.float64),
        np.asarray(r_u, dtype=np.float64),
        np.asarray(r_uu, dtype=np.float64),
    )


def shape_terms(
    r: ArrayLike, r_u: ArrayLike, r_uu: ArrayLike, sphere_radius: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``S1 = R^2 + R_u^2``, ``S2 = R^2 - R R_uu + 2 R_u^2`` and ``D = R_s S2 + S1^(3/2)``.

    ``S2 / S1^(3/2)`` is the normal curvature ``k_nu`` of the section (1/m, > 0 where convex);
    ``D / S1^(3/2) = 1 + R_s k_nu`` vanishes where a concave section's curvature radius equals
    ``R_s``: the singularity of Eq. 11-12.
    """
    r, r_u, r_uu = (np.asarray(x, dtype=np.float64) for x in (r, r_u, r_uu))
    s1 = r * r + r_u * r_u
    s2 = r * r - r * r_uu + 2.0 * r_u * r_u
    return s1, s2, sphere_radius * s2 + s1 * np.sqrt(s1)


def contact_frame(u: ArrayLike, r: ArrayLike, r_u: ArrayLike) -> FloatArray:
    """Object contact frame of the paper's chart (corrected Eq. 7), shape (..., 3, 3).

    ``frame[..., 0, :] = x_g``, ``frame[..., 1, :] = y_g = e_z``, ``frame[..., 2, :] = z_g``
    with ``z_g = [R_u sin u + R cos u, R sin u - R_u cos u, 0] / sqrt(S1)`` (the printed second
    component ``R_u cos u - R sin u`` is not orthogonal to ``x_g``).
    """
    u, r, r_u = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (u, r, r_u)))
    cos_u, sin_u = np.cos(u), np.sin(u)
    inv = 1.0 / np.sqrt(r * r + r_u * r_u)
    frame = np.zeros((*u.shape, 3, 3))
    frame[..., 0, 0] = (r_u * cos_u - r * sin_u) * inv
    frame[..., 0, 1] = (r_u * sin_u + r * cos_u) * inv
    frame[..., 1, 2] = 1.0
    frame[..., 2, 0] = (r_u * sin_u + r * cos_u) * inv
    frame[..., 2, 1] = (r * sin_u - r_u * cos_u) * inv
    return frame


def vector_fields(
    states: FloatArray, surface: SurfaceLike, sphere_radius: float, *, printed: bool = False
) -> FloatArray:
    """Input vector fields ``[g1, g2, g3]`` (corrected Eq. 12) as columns, shape (..., 5, 3).

    :param states: chart states (..., 5) ``[u_g, v_g, u_s, v_s, psi]`` (radians), finite.
    :param surface: any object with ``radius(u, v, du)`` and ``alpha``.
    :param sphere_radius: ``R_s`` (metres).
    :param printed: reproduce the paper's printed ``g2`` (wrong fifth component
        ``S1^(3/2) sin psi / (D cos u_s)``); only for demonstrating the erratum.
    """
    states = np.asarray(states, dtype=np.float64)
    u_g, v_g, u_s, _, psi = np.moveaxis(states, -1, 0)
    s1, _, d = shape_terms(*radius_terms(surface, u_g, v_g), sphere_radius)
    s32 = s1 * np.sqrt(s1)
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    cos_us, tan_us = np.cos(u_s), np.tan(u_s)
    fields = np.zeros((*states.shape[:-1], 5, 3))
    fields[..., 1, 0] = sphere_radius / float(surface.alpha)
    fields[..., 2, 0] = -sin_psi
    fields[..., 3, 0] = -cos_psi / cos_us
    fields[..., 4, 0] = tan_us * cos_psi
    fields[..., 0, 1] = -sphere_radius * s1 / d
    fields[..., 2, 1] = -s32 * cos_psi / d
    fields[..., 3, 1] = s32 * sin_psi / (d * cos_us)
    if printed:
        fields[..., 4, 1] = s32 * sin_psi / (d * cos_us)
    else:
        fields[..., 4, 1] = -s32 * sin_psi * tan_us / d
    fields[..., 4, 2] = 1.0
    return fields


def slip_fields(states: FloatArray, surface: SurfaceLike, sphere_radius: float) -> FloatArray:
    """Slip vector fields ``[h_x, h_y]`` (corrected Eq. 11) as columns, shape (..., 5, 2).

    ``x_dot`` gains ``h_x v_x + h_y v_y``. The printed Eq. 11 lacks the factor ``1/cos u_s`` in
    the ``v_s`` row; it is restored here (Eq. 12's ``g1`` has it).
    """
    states = np.asarray(states, dtype=np.float64)
    u_g, v_g, u_s, _, psi = np.moveaxis(states, -1, 0)
    s1, s2, d = shape_terms(*radius_terms(surface, u_g, v_g), sphere_radius)
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    fields = np.zeros((*states.shape[:-1], 5, 2))
    fields[..., 0, 0] = -s1 / d
    fields[..., 2, 0] = s2 * cos_psi / d
    fields[..., 3, 0] = -s2 * sin_psi / (d * np.cos(u_s))
    fields[..., 4, 0] = s2 * sin_psi * np.tan(u_s) / d
    fields[..., 1, 1] = -1.0 / float(surface.alpha)
    return fields


def chart_rhs(
    states: FloatArray,
    omega: FloatArray,
    slip: FloatArray | None,
    r: FloatArray,
    r_u: FloatArray,
    r_uu: FloatArray,
    alpha: float,
    sphere_radius: float,
    out: FloatArray | None = None,
) -> FloatArray:
    """``x_dot`` from precomputed ``R, R_u, R_uu`` at the contact (numpy, broadcasting).

    Shapes: ``states`` (..., 5), ``omega`` (..., 3), ``slip`` (..., 2) or None, radius terms
    (...). Writes into ``out`` (..., 5) if given.
    """
    u_s, psi = states[..., 2], states[..., 4]
    w_x, w_y, w_z = omega[..., 0], omega[..., 1], omega[..., 2]
    s1 = r * r + r_u * r_u
    s2 = r * r - r * r_uu + 2.0 * r_u * r_u
    s32 = s1 * np.sqrt(s1)
    d = sphere_radius * s2 + s32
    d = np.where(np.abs(d) <= SINGULAR_EPS * s32, np.nan, d)  # flag D = 0, do not return 1e16
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    cos_us, sin_us = np.cos(u_s), np.sin(u_s)
    cos_us = np.where(np.abs(cos_us) <= SINGULAR_EPS, np.nan, cos_us)
    if slip is None:
        u_g_dot = -sphere_radius * s1 * w_y / d
        v_g_dot = sphere_radius * w_x / alpha
        normal_rate = -s32 * w_y / d
    else:
        v_x, v_y = slip[..., 0], slip[..., 1]
        u_g_dot = -s1 * (sphere_radius * w_y + v_x) / d
        v_g_dot = (sphere_radius * w_x - v_y) / alpha
        normal_rate = (s2 * v_x - s32 * w_y) / d
    v_s_dot = -(sin_psi * normal_rate + cos_psi * w_x) / cos_us
    if out is None:
        out = np.empty(np.broadcast_shapes(states.shape, (*np.shape(r), 5)))
    out[..., 0] = u_g_dot
    out[..., 1] = v_g_dot
    out[..., 2] = cos_psi * normal_rate - sin_psi * w_x
    out[..., 3] = v_s_dot
    out[..., 4] = w_z - sin_us * v_s_dot
    return out


def pose_rhs(
    poses: FloatArray,
    omega: FloatArray,
    slip: FloatArray | None,
    r: FloatArray,
    r_u: FloatArray,
    r_uu: FloatArray,
    alpha: float,
    sphere_radius: float,
    out: FloatArray | None = None,
) -> FloatArray:
    """Pose derivative ``[u_g_dot, v_g_dot, q_dot]`` (numpy, broadcasting), shape (..., 6).

    ``q`` is the unit quaternion ``[w, x, y, z]`` of the rotation ``A`` taking sphere-body
    coordinates to object-contact-frame coordinates. ``A_dot = [w_A]_x A`` with
    ``w_A = -(w_x, w_y + (S2/S1) u_g_dot, w_z)``: the sphere's angular velocity minus that of
    the moving contact frame, which turns about ``y_g`` at ``k_nu |f_u| u_g_dot``.
    """
    w_x, w_y, w_z = omega[..., 0], omega[..., 1], omega[..., 2]
    s1 = r * r + r_u * r_u
    s2 = r * r - r * r_uu + 2.0 * r_u * r_u
    s32 = s1 * np.sqrt(s1)
    d = sphere_radius * s2 + s32
    d = np.where(np.abs(d) <= SINGULAR_EPS * s32, np.nan, d)
    if slip is None:
        u_g_dot = -sphere_radius * s1 * w_y / d
        v_g_dot = sphere_radius * w_x / alpha
    else:
        u_g_dot = -s1 * (sphere_radius * w_y + slip[..., 0]) / d
        v_g_dot = (sphere_radius * w_x - slip[..., 1]) / alpha
    a_x = -w_x
    a_y = -w_y - (s2 / s1) * u_g_dot
    a_z = -w_z
    q_w, q_x, q_y, q_z = poses[..., 2], poses[..., 3], poses[..., 4], poses[..., 5]
    if out is None:
        out = np.empty(np.broadcast_shapes(poses.shape, (*np.shape(r), 6)))
    out[..., 0] = u_g_dot
    out[..., 1] = v_g_dot
    out[..., 2] = -0.5 * (a_x * q_x + a_y * q_y + a_z * q_z)
    out[..., 3] = 0.5 * (a_x * q_w + a_y * q_z - a_z * q_y)
    out[..., 4] = 0.5 * (a_y * q_w + a_z * q_x - a_x * q_z)
    out[..., 5] = 0.5 * (a_z * q_w + a_x * q_y - a_y * q_x)
    return out
