"""The env's view of the kinematics: fixed-step RK4 of quaternion poses, robust per row.

The envs integrate *poses* ``[u_g, v_g, q_w, q_x, q_y, q_z]`` of
:mod:`rolling_env.kinematics` (singularity-free at the sphere-chart poles) with
:meth:`rolling_env.kinematics.PoseRK4.step_tracked`, the unchecked form of
:func:`~rolling_env.kinematics.rk4_step_pose` (the envs validate actions and states
themselves, so per-step re-checking would be wasted) that carries each pose's contact
terms ``[R, R_u, R_uu, sin u_g, cos u_g]`` from one step to the next: the observation
reads them instead of evaluating the surface again. A row whose step is not finite (it
crossed ``D = 0``) keeps its pose and is flagged instead of aborting the whole batch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.envs._kernels import sphere_read_off
from rolling_env.kinematics import PoseRK4

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
N_TERMS = 5
"""Columns of the contact terms: ``R, R_u, R_uu`` (m), ``sin u_g, cos u_g``."""


class PoseStepper:
    """Advance poses by one control step of ``dt`` with ``substeps`` RK4 steps.

    :param surface: the object surface.
    :param sphere_radius: R_s (metres).
    :param dt: control step (seconds).
    :param substeps: RK4 steps per control step.
    :param backend: ``"auto"`` (compiled kernels where available) or ``"numpy"``.
    """

    def __init__(
        self,
        surface: Any,
        sphere_radius: float,
        dt: float,
        substeps: int,
        backend: str = "auto",
    ) -> None:
        self.surface = surface
        self.sphere_radius = float(sphere_radius)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self._omega = np.zeros((1, 3))
        self._slip = np.zeros((1, 2))
        self._failed_one = np.zeros(1, dtype=bool)
        self._zero_slip = np.zeros((1, 2))
        self._rk4 = PoseRK4(surface, self.sphere_radius, self.dt, self.substeps, backend)

    def contact_terms(self, poses: FloatArray, out: FloatArray) -> None:
        """Contact terms (B, 5) of poses (B, 6) into ``out`` (after a reset)."""
        self._rk4.contact_terms(poses, out)

    # ------------------------------------------------------------------ single pose
    def step_one(
        self,
        pose: FloatArray,
        terms: FloatArray,
        out: FloatArray,
        w_x: float,
        w_y: float,
        w_z: float,
        v_x: float = 0.0,
        v_y: float = 0.0,
    ) -> bool:
        """One control step of one pose (1, 6) and its terms (1, 5) into ``out`` (may be
        ``pose``).

        :return: False if the step was not finite (``out`` and ``terms`` then keep the
            input pose's values).
        """
        omega = self._omega
        omega[0, 0], omega[0, 1], omega[0, 2] = w_x, w_y, w_z
        slip = self._slip
        slip[0, 0], slip[0, 1] = v_x, v_y
        return self._rk4.step_tracked(pose, omega, slip, terms, out, self._failed_one) == 0

    def radius_terms_one(self, u: float, v: float) -> tuple[float, float, float]:
        """R, R_u, R_uu at one contact (plain floats; the reference path)."""
        r, r_u, r_uu = self.surface.radius_derivatives(u, v)
        return float(r), float(r_u), float(r_uu)

    # ------------------------------------------------------------------ batch
    def step_batch(
        self,
        poses: FloatArray,
        omega: FloatArray,
        slip: FloatArray | None,
        terms: FloatArray,
        out: FloatArray,
    ) -> BoolArray:
        """One control step of poses (B, 6) into ``out`` (B, 6; may be ``poses``).

        :param omega: (B, 3) rad/s; :param slip: (B, 2) m/s or None.
        :param terms: (B, 5) contact terms of ``poses``, updated to those of ``out``.
        :return: (B,) mask of rows whose step was not finite; ``out`` holds their input pose.
        """
        failed = np.empty(poses.shape[0], dtype=bool)
        slip = self._zero_slip if slip is None else slip
        self._rk4.step_tracked(poses, omega, slip, terms, out, failed)
        return failed


# ---------------------------------------------------------------------- read-off
def sphere_points_from_quaternions(q: FloatArray) -> FloatArray:
    """Unit contact points on the sphere (body frame), ``-A^T e_z``, from q (..., 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3))
    out[..., 0] = -2.0 * (x * z - w * y)
    out[..., 1] = -2.0 * (y * z + w * x)
    out[..., 2] = -(1.0 - 2.0 * (x * x + y * y))
    return out


def chart_from_quaternion_one(
    w: float, x: float, y: float, z: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """``(u_s, v_s, psi, cos psi, sin psi, n_x, n_y, n_z)`` of one unit quaternion.

    The observation kernel's read-off (:func:`._kernels.sphere_read_off`, tested against
    :func:`rolling_env.kinematics.poses_to_states`) with the angles taken.
    """
    su, cu, n_x, n_y, n_z, cos_psi, sin_psi = sphere_read_off(w, x, y, z)
    return (
        math.atan2(su, cu),
        math.atan2(-n_y, n_x),
        math.atan2(sin_psi, cos_psi),
        cos_psi,
        sin_psi,
        n_x,
        n_y,
        n_z,
    )


def chart_from_quaternions(q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Batched :func:`chart_from_quaternion_one`: ``(u_s, v_s, psi)`` of q (B, 4)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    a20 = 2.0 * (x * z - w * y)
    a21 = 2.0 * (y * z + w * x)
    a22 = 1.0 - 2.0 * (x * x + y * y)
    su = np.clip(-a22, -1.0, 1.0)
    cu = np.sqrt(a20 * a20 + a21 * a21)
    regular = cu > 1e-300
    safe = np.where(regular, cu, 1.0)
    cv = np.where(regular, -a20 / safe, 1.0)
    sv = np.where(regular, a21 / safe, 0.0)
    u_s = np.arctan2(su, cu)
    v_s = np.arctan2(a21, -a20)
    bx, by, bz = -su * cv, su * sv, cu
    image_0 = (1.0 - 2.0 * (y * y + z * z)) * bx + 2.0 * (x * y - w * z) * by
    image_0 += 2.0 * (x * z + w * y) * bz
    image_1 = 2.0 * (x * y + w * z) * bx + (1.0 - 2.0 * (x * x + z * z)) * by
    image_1 += 2.0 * (y * z - w * x) * bz
    return u_s, v_s, np.arctan2(-image_1, image_0)
