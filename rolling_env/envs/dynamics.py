"""The env's view of the kinematics: fixed-step RK4 of quaternion poses, robust per row.

The envs integrate *poses* ``[u_g, v_g, q_w, q_x, q_y, q_z]`` of
:mod:`rolling_env.kinematics` (singularity-free at the sphere-chart poles) with
:func:`rolling_env.kinematics.rk4_step_pose` and its compiled kernel for FourierSurface
instances. Added here, and nothing else: the single env calls that same compiled kernel on
preallocated buffers without re-checking its (already checked) inputs, which saves most of
the per-step cost (it is used only after a probe step agrees bit for bit with the public
function); and for batches, a row whose step is not finite (it crossed ``D = 0``) keeps its
pose and is flagged instead of aborting the whole batch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import SingularityError
from rolling_env.kinematics import rk4_step_pose

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _compiled_pose_step(stepper: PoseStepper) -> Any:
    """The compiled single-pose RK4 behind ``rk4_step_pose``, called without its argument
    checks (the env checks its inputs itself); None if unavailable.

    Returns ``step(pose, omega, slip, out) -> failed``. It is used only if one step on a
    probe pose gives bit for bit the result of the public :func:`rk4_step_pose`, so a
    change of the kinematics' internals falls back to the public path instead of breaking.
    """
    try:
        from rolling_env.kinematics import _kernels
        from rolling_env.kinematics.integrators import _surface_data

        data = _surface_data(stepper.surface)
        if data.table is None:
            return None
        params = data.kernel_params(stepper.sphere_radius, stepper.dt)
        kernel, substeps, ok = _kernels.pose_rk4_one, stepper.substeps, _kernels.OK

        def step(pose: FloatArray, omega: FloatArray, slip: FloatArray, out: FloatArray) -> bool:
            status, _ = kernel(pose, omega, slip, params, substeps, False, out)
            return status != ok

        v = 0.5 * sum(stepper.surface.v_range)
        probe = np.array([0.3, v, 0.9, 0.1, -0.3, 0.2])
        probe[2:] /= np.linalg.norm(probe[2:])
        omega, slip = np.array([0.4, -0.7, 0.2]), np.array([0.01, -0.02])
        mine, public = np.empty(6), np.empty(6)
        failed = step(probe, omega, slip, mine)
        rk4_step_pose(
            probe, omega, stepper.surface, stepper.sphere_radius, stepper.dt, substeps, slip,
            public, check_range=False,
        )  # fmt: skip
        if failed or not np.array_equal(mine, public):
            return None  # pragma: no cover
    except Exception:  # pragma: no cover - internals moved: use the public function
        return None
    return step


def _compiled_pose_batch(stepper: PoseStepper) -> Any:
    """The compiled batch RK4 behind ``rk4_step_pose`` without its argument checks.

    Returns ``step(poses, omega, slip, out) -> row``: -1 if every row is finite, else the
    index of the first non-finite row (rows after it are not computed). Probed against the
    public function like :func:`_compiled_pose_step`; None if unavailable.
    """
    try:
        from rolling_env.kinematics import _kernels
        from rolling_env.kinematics.integrators import _surface_data

        data = _surface_data(stepper.surface)
        if data.table is None:
            return None
        params = data.kernel_params(stepper.sphere_radius, stepper.dt)
        kernel, substeps, ok = _kernels.pose_rk4, stepper.substeps, _kernels.OK
        zero_slip = np.zeros((1, 2))

        def step(
            poses: FloatArray, omega: FloatArray, slip: FloatArray | None, out: FloatArray
        ) -> int:
            v = zero_slip if slip is None else slip
            status, row = kernel(poses, omega, v, params, substeps, False, out)
            return -1 if status == ok else int(row)

        v = 0.5 * sum(stepper.surface.v_range)
        probe = np.array([[0.3, v, 0.9, 0.1, -0.3, 0.2], [-1.0, v, 0.2, 0.7, 0.1, -0.4]])
        probe[:, 2:] /= np.linalg.norm(probe[:, 2:], axis=1, keepdims=True)
        omega = np.array([[0.4, -0.7, 0.2], [-0.3, 0.1, 0.5]])
        slip = np.array([[0.01, -0.02], [0.0, 0.01]])
        mine, public = np.empty((2, 6)), np.empty((2, 6))
        failed = step(probe, omega, slip, mine)
        rk4_step_pose(
            probe, omega, stepper.surface, stepper.sphere_radius, stepper.dt, substeps, slip,
            public, check_range=False,
        )  # fmt: skip
        if failed >= 0 or not np.array_equal(mine, public):
            return None  # pragma: no cover
    except Exception:  # pragma: no cover - internals moved: use the public function
        return None
    return step


class PoseStepper:
    """Advance poses by one control step of ``dt`` with ``substeps`` RK4 steps.

    :param surface: the object surface.
    :param sphere_radius: R_s (metres).
    :param dt: control step (seconds).
    :param substeps: RK4 steps per control step.
    """

    def __init__(self, surface: Any, sphere_radius: float, dt: float, substeps: int) -> None:
        self.surface = surface
        self.sphere_radius = float(sphere_radius)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self._omega = np.zeros(3)
        self._slip = np.zeros(2)
        self._kernel_one = _compiled_pose_step(self)
        self._kernel_batch = _compiled_pose_batch(self)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_kernel_one"] = None  # closures over compiled code: rebuilt on unpickling
        state["_kernel_batch"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernel_one = _compiled_pose_step(self)
        self._kernel_batch = _compiled_pose_batch(self)

    # ------------------------------------------------------------------ single pose
    def step_one(
        self,
        pose: FloatArray,
        out: FloatArray,
        w_x: float,
        w_y: float,
        w_z: float,
        v_x: float = 0.0,
        v_y: float = 0.0,
    ) -> bool:
        """One control step of one pose (6,) into ``out`` (6,); False if not finite."""
        omega = self._omega
        omega[0], omega[1], omega[2] = w_x, w_y, w_z
        slip = self._slip
        slip[0], slip[1] = v_x, v_y
        if self._kernel_one is not None:
            return not self._kernel_one(pose, omega, slip, out)
        try:
            rk4_step_pose(
                pose,
                omega,
                self.surface,
                self.sphere_radius,
                self.dt,
                self.substeps,
                slip,
                out,
                check_range=False,
            )
        except SingularityError:
            return False
        return True

    def radius_terms_one(self, u: float, v: float) -> tuple[float, float, float]:
        """R, R_u, R_uu at one contact (plain floats; the reference path)."""
        r, r_u, r_uu = self.surface.radius_derivatives(u, v)
        return float(r), float(r_u), float(r_uu)

    # ------------------------------------------------------------------ batch
    def step_batch(
        self, poses: FloatArray, omega: FloatArray, slip: FloatArray | None, out: FloatArray
    ) -> BoolArray:
        """One control step of poses (B, 6) into ``out`` (B, 6, not aliasing ``poses``).

        :param omega: (B, 3) rad/s; :param slip: (B, 2) m/s or None.
        :return: (B,) mask of rows whose step was not finite; ``out`` holds their input pose.
        """
        failed = np.zeros(poses.shape[0], dtype=bool)
        if self._kernel_batch is not None:
            start = 0
            while start < poses.shape[0]:  # a failing row stops the kernel: resume after it
                rest_slip = None if slip is None else slip[start:]
                bad = self._kernel_batch(poses[start:], omega[start:], rest_slip, out[start:])
                if bad < 0:
                    break
                failed[start + bad] = True
                out[start + bad] = poses[start + bad]
                start += bad + 1
            return failed
        args = (self.surface, self.sphere_radius, self.dt, self.substeps)
        try:
            rk4_step_pose(poses, omega, *args, slip, out, check_range=False)
            return failed
        except SingularityError:
            pass
        # Rare (a row crossed D = 0): redo row by row to find and isolate the failures.
        for i in range(poses.shape[0]):
            try:
                rk4_step_pose(
                    poses[i],
                    omega[i],
                    *args,
                    None if slip is None else slip[i],
                    out[i],
                    check_range=False,
                )
            except SingularityError:
                failed[i] = True
                out[i] = poses[i]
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

    Same read-off as :func:`rolling_env.kinematics.poses_to_states` (tested against it):
    ``n_s = -A^T e_z`` gives ``u_s, v_s`` (Eq. 6) and ``A x_s = (cos psi, -sin psi, 0)``.
    """
    a20 = 2.0 * (x * z - w * y)
    a21 = 2.0 * (y * z + w * x)
    a22 = 1.0 - 2.0 * (x * x + y * y)
    su = -a22
    su = 1.0 if su > 1.0 else (-1.0 if su < -1.0 else su)
    cu = math.sqrt(a20 * a20 + a21 * a21)
    if cu > 1e-300:
        cv, sv = -a20 / cu, a21 / cu
    else:  # at a pole v_s is arbitrary, as in the chart
        cv, sv = 1.0, 0.0
    bx, by, bz = -su * cv, su * sv, cu  # x_s in body coordinates
    image_0 = (1.0 - 2.0 * (y * y + z * z)) * bx + 2.0 * (x * y - w * z) * by
    image_0 += 2.0 * (x * z + w * y) * bz
    image_1 = 2.0 * (x * y + w * z) * bx + (1.0 - 2.0 * (x * x + z * z)) * by
    image_1 += 2.0 * (y * z - w * x) * bz
    norm = math.sqrt(image_0 * image_0 + image_1 * image_1)
    cos_psi, sin_psi = image_0 / norm, -image_1 / norm
    return (
        math.atan2(su, cu),
        math.atan2(a21, -a20),
        math.atan2(sin_psi, cos_psi),
        cos_psi,
        sin_psi,
        -a20,
        -a21,
        -a22,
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
