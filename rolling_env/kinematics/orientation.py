"""Singularity-free sphere orientation: a unit quaternion instead of ``(u_s, v_s, psi)``.

The sphere chart of Eq. 6 has poles at ``cos u_s = 0`` where ``v_s`` and ``psi`` are undefined
and Eq. 12 divides by zero, although nothing physical happens there. A *pose*
``[u_g, v_g, q_w, q_x, q_y, q_z]`` (shape (..., 6)) replaces ``(u_s, v_s, psi)`` by the unit
quaternion ``q`` of the rotation ``A`` that maps sphere-body coordinates to object-contact-frame
coordinates ``(x_g, y_g, z_g)``. ``A`` is smooth everywhere, so poses can be integrated through
the poles; ``(u_s, v_s, psi)`` are read off it for observations:

- the sphere's contact point in body coordinates is ``-R_s A^T e_z`` (``z_s = -z_g``), which
  gives ``u_s`` and ``v_s`` through Eq. 6;
- ``A x_s(u_s, v_s) = (cos psi, -sin psi, 0)`` gives ``psi`` (``[x_s, y_s] = [x_g, y_g] R_psi``).

Read-off angles ``v_s`` and ``psi`` are wrapped to (-pi, pi]; at a pole (``|u_s| = pi/2``) they
are finite but arbitrary, as the chart itself is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.kinematics.validation import validate_poses, validate_states

FloatArray = NDArray[np.float64]


def sphere_frame(u_s: ArrayLike, v_s: ArrayLike) -> FloatArray:
    """Gauss frame of the sphere chart in body coordinates, shape (..., 3, 3).

    Rows are ``x_s = f_u/|f_u|``, ``y_s = f_v/|f_v|`` and ``z_s = x_s x y_s = f_s / R_s``.
    """
    u_s, v_s = np.broadcast_arrays(np.asarray(u_s, np.float64), np.asarray(v_s, np.float64))
    cu, su, cv, sv = np.cos(u_s), np.sin(u_s), np.cos(v_s), np.sin(v_s)
    frame = np.empty((*u_s.shape, 3, 3))
    frame[..., 0, :] = np.stack([-su * cv, su * sv, cu], axis=-1)
    frame[..., 1, :] = np.stack([-sv, -cv, np.zeros_like(cv)], axis=-1)
    frame[..., 2, :] = np.stack([cu * cv, -cu * sv, su], axis=-1)
    return frame


def chart_to_rotation(u_s: ArrayLike, v_s: ArrayLike, psi: ArrayLike) -> FloatArray:
    """Rotation ``A`` (body -> contact frame) for chart angles, shape (..., 3, 3)."""
    psi = np.asarray(psi, np.float64)
    body = sphere_frame(u_s, v_s)  # rows: x_s, y_s, z_s in body coordinates
    cp, sp = np.cos(psi), np.sin(psi)
    images = np.zeros((*np.broadcast_shapes(body.shape[:-2], psi.shape), 3, 3))
    images[..., 0, 0], images[..., 0, 1] = cp, -sp  # x_s in the contact frame
    images[..., 1, 0], images[..., 1, 1] = -sp, -cp  # y_s
    images[..., 2, 2] = -1.0  # z_s = -z_g
    # A maps body row vectors b_i to images c_i: A = sum_i c_i b_i^T = C^T B.
    return np.einsum("...ki,...kj->...ij", images, body)


def rotation_to_quaternion(rotation: ArrayLike) -> FloatArray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of rotation matrices (..., 3, 3)."""
    m = np.asarray(rotation, np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    d21, d02, d10 = (
        m[..., 2, 1] - m[..., 1, 2],
        m[..., 0, 2] - m[..., 2, 0],
        m[..., 1, 0] - m[..., 0, 1],
    )
    s01, s02, s12 = (
        m[..., 0, 1] + m[..., 1, 0],
        m[..., 0, 2] + m[..., 2, 0],
        m[..., 1, 2] + m[..., 2, 1],
    )
    # Shepperd's method: divide by the largest of 4w^2, 4x^2, 4y^2, 4z^2 for stability.
    squares = np.stack([1 + trace, 1 + 2 * m00 - trace, 1 + 2 * m11 - trace, 1 + 2 * m22 - trace])
    pick = np.argmax(squares, axis=0)
    s = 2.0 * np.sqrt(np.maximum(np.max(squares, axis=0), 1e-300))
    candidates = np.stack(
        [
            np.stack([0.25 * s, d21 / s, d02 / s, d10 / s], axis=-1),
            np.stack([d21 / s, 0.25 * s, s01 / s, s02 / s], axis=-1),
            np.stack([d02 / s, s01 / s, 0.25 * s, s12 / s], axis=-1),
            np.stack([d10 / s, s02 / s, s12 / s, 0.25 * s], axis=-1),
        ]
    )
    q = np.take_along_axis(candidates, pick[None, ..., None], axis=0)[0]
    q = q * np.where(q[..., :1] < 0.0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quaternion_to_rotation(q: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) of quaternions ``[w, x, y, z]`` (..., 4), normalised first."""
    unit = np.asarray(q, np.float64)
    unit = unit / np.linalg.norm(unit, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(unit, -1, 0)
    m = np.empty((*unit.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def rotation_to_chart(rotation: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Chart angles ``(u_s, v_s, psi)`` of rotations ``A`` (..., 3, 3); see the module doc."""
    a = np.asarray(rotation, np.float64)
    # Contact point on the sphere, body coordinates / R_s = -A^T e_z = -(third row of A).
    u_s = np.arcsin(np.clip(-a[..., 2, 2], -1.0, 1.0))
    v_s = np.arctan2(a[..., 2, 1], -a[..., 2, 0])
    x_s = sphere_frame(u_s, v_s)[..., 0, :]
    image = np.einsum("...ij,...j->...i", a, x_s)
    psi = np.arctan2(-image[..., 1], image[..., 0])
    return u_s, v_s, psi


def states_to_poses(states: ArrayLike) -> FloatArray:
    """Chart states (..., 5) -> poses (..., 6) ``[u_g, v_g, q_w, q_x, q_y, q_z]``."""
    states = validate_states(states)
    poses = np.empty((*states.shape[:-1], 6))
    poses[..., :2] = states[..., :2]
    rotation = chart_to_rotation(states[..., 2], states[..., 3], states[..., 4])
    poses[..., 2:] = rotation_to_quaternion(rotation)
    return poses


def poses_to_states(poses: ArrayLike) -> FloatArray:
    """Poses (..., 6) -> chart states (..., 5); ``v_s`` and ``psi`` wrapped to (-pi, pi]."""
    poses = validate_poses(poses)
    states = np.empty((*poses.shape[:-1], 5))
    states[..., :2] = poses[..., :2]
    u_s, v_s, psi = rotation_to_chart(quaternion_to_rotation(poses[..., 2:]))
    states[..., 2], states[..., 3], states[..., 4] = u_s, v_s, psi
    return states


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles to (-pi, pi]."""
    angle = np.asarray(angle, np.float64)
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)
