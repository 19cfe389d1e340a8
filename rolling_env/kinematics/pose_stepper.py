"""Pose RK4 bound to one configuration, without per-call checks: the envs' stepper.

:class:`PoseRK4` validates ``(surface, R_s, dt, substeps, model, backend)`` once and then
steps preallocated float64 arrays of poses ``[u_g, v_g, q_w, q_x, q_y, q_z]``, through the
model's compiled kernels when the backend resolves to them and through
:func:`~rolling_env.kinematics.rk4_step_pose` (numpy) otherwise. With ``step_tolerance``
its tracked step is error-controlled instead (adaptive substeps,
:mod:`~rolling_env.kinematics.exact_adaptive`; the exact model's compiled path).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.kinematics.compiled_surface import (
    OK,
    TERM_COS_U,
    TERM_MARGIN,
    TERM_R,
    TERM_R_U,
    TERM_R_UU,
    TERM_SIN_U,
    surface_data,
    use_compiled,
)
from rolling_env.kinematics.fields import radius_terms
from rolling_env.kinematics.fixed_step import rk4_step_pose
from rolling_env.kinematics.models import CompiledModel, RollingModel, get_model
from rolling_env.kinematics.validation import validate_sphere_radius, validate_timestep
from rolling_env.surfaces import SurfaceLike

FloatArray = NDArray[np.float64]
MAX_SUBSTEPS = 1000
"""Default largest number of trial substeps (accepted and rejected) of one error-controlled
control step; a row that needs more gets the status ``STEP_LIMIT``."""


class PoseRK4:
    """RK4 pose stepping bound to one ``(surface, R_s, dt, substeps)``, for hot loops.

    :func:`rk4_step_pose` checks and converts its arguments on every call; an environment
    that has already validated them pays that cost on every step. This class validates the
    configuration once and then steps preallocated float64 arrays with no per-call checks
    (shapes and finiteness are the caller's contract), through the compiled kernel when the
    surface has one and through :func:`rk4_step_pose` otherwise. ``v_g`` is not checked
    against ``v_range``.

    :param surface: the object surface.
    :param sphere_radius: R_s (metres, > 0).
    :param dt: step length (s, > 0).
    :param substeps: RK4 steps of ``dt / substeps`` (>= 1).
    :param backend: ``"auto"`` (compiled where the surface has coefficient tables),
        ``"compiled"`` (required) or ``"numpy"`` (the reference path).
    :param model: the rolling model (a name of
        :data:`~rolling_env.kinematics.models.MODELS` or a RollingModel).
    :param step_tolerance: None (``substeps`` fixed RK4 steps) or the error tolerance of
        the tracked step in metres per substep (> 0): adaptive Dormand-Prince substeps
        ending at ``dt`` (:mod:`~rolling_env.kinematics.exact_adaptive`; needs a model with
        error-controlled kernels, the exact one, on the compiled path).
    :param max_substeps: with ``step_tolerance``: the most trial substeps per control step.
    """

    def __init__(
        self,
        surface: SurfaceLike,
        sphere_radius: float,
        dt: float,
        substeps: int = 1,
        backend: str = "auto",
        model: str | RollingModel = "paper",
        *,
        step_tolerance: float | None = None,
        max_substeps: int = MAX_SUBSTEPS,
    ) -> None:
        self.surface = surface
        self.model = get_model(model)
        self.backend = backend
        self.sphere_radius = validate_sphere_radius(sphere_radius)
        self.dt, self.substeps = validate_timestep(dt, substeps)
        data = surface_data(surface)
        self.compiled: bool = (
            use_compiled(data.has_tables, backend)
            and self.model.compiled is not None
            and self.model.compiled.supports(surface, data)
        )
        if backend == "compiled" and not self.compiled:
            raise KinematicsError(f"model {self.model.name!r} has no compiled kernels")
        self.step_tolerance = step_tolerance
        self.control: FloatArray | None = None
        """With ``step_tolerance``: the error-controlled kernels' control array (tolerance,
        max_substeps, then the last call's counts, ``exact_adaptive.C_*``)."""
        if step_tolerance is not None:
            self.step_tolerance = _check_tolerance(step_tolerance, max_substeps, self)
            self.control = np.zeros(0)  # filled by _bind
            self._max_substeps = int(max_substeps)
        self._bind()

    def _bind(self) -> None:
        """The packed surface and kernels of the compiled path (rebuilt after unpickling)."""
        self._kernels: CompiledModel | None = self.model.compiled if self.compiled else None
        self._params: FloatArray | None = (
            self._kernels.pack(
                self.surface, surface_data(self.surface), self.sphere_radius, self.dt
            )
            if self._kernels is not None
            else None
        )
        self._adaptive: Any = None
        if self.step_tolerance is not None:
            assert self._kernels is not None and self._kernels.error_controlled is not None
            self._adaptive = self._kernels.error_controlled()
            if self.control is None or self.control.size == 0:
                self.control = self._adaptive.control_array(self.step_tolerance, self._max_substeps)

    @property
    def packed_surface(self) -> FloatArray:
        """The model's packed surface of the compiled path (what its kernels take)."""
        if self._params is None:
            raise KinematicsError("this stepper uses the numpy backend: no packed surface")
        return self._params

    def __getstate__(self) -> dict[str, Any]:
        skip = ("_params", "_kernels", "_adaptive")
        return {k: v for k, v in self.__dict__.items() if k not in skip}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def step_one(
        self, pose: FloatArray, omega: FloatArray, slip: FloatArray, out: FloatArray
    ) -> bool:
        """Advance one pose (6,) with omega (3,) and slip (2,) into ``out`` (6,).

        :return: True if the result is finite, False if the step met a singularity
            (``out`` then holds unspecified values).
        """
        if self._kernels is not None:
            status, _ = self._kernels.pose_rk4_one(
                pose, omega, slip, self._params, self.substeps, False, out
            )
            return bool(status == OK)
        try:
            rk4_step_pose(
                pose, omega, self.surface, self.sphere_radius, self.dt, self.substeps, slip,
                out, check_range=False, backend="numpy", model=self.model,
            )  # fmt: skip
        except SingularityError:
            return False
        return True

    def step_batch(
        self, poses: FloatArray, omega: FloatArray, slip: FloatArray, out: FloatArray
    ) -> int:
        """Advance poses (B, 6) with omega (B, 3) and slip (B, 2) or (1, 2) into ``out``.

        :return: -1 if every row is finite, else the index of the first row whose step met a
            singularity (rows from it on are unspecified).
        """
        if self._kernels is not None:
            status, row = self._kernels.pose_rk4(
                poses, omega, slip, self._params, self.substeps, False, out
            )
            return -1 if status == OK else int(row)
        for i in range(poses.shape[0]):
            if not self.step_one(poses[i], omega[i], slip[i if slip.shape[0] > 1 else 0], out[i]):
                return i
        return -1

    def contact_terms(self, poses: FloatArray, out: FloatArray) -> None:
        """Contact terms of poses (B, 6) into ``out`` (B, N_TERMS), for :meth:`step_tracked`.

        Columns ``[R, R_u, R_uu, sin u_g, cos u_g]`` at each pose's contact (m, m, m, -, -),
        then the model's own columns if it has them (``compiled_surface.N_TERMS``).
        """
        if self._kernels is not None:
            self._kernels.contact_terms(poses, self._params, out)
            return
        r, r_u, r_uu = radius_terms(self.surface, poses[:, 0], poses[:, 1])
        out[:, TERM_R], out[:, TERM_R_U], out[:, TERM_R_UU] = r, r_u, r_uu
        out[:, TERM_SIN_U], out[:, TERM_COS_U] = np.sin(poses[:, 0]), np.cos(poses[:, 0])
        if self.model.numpy_terms is not None:
            out[:, TERM_MARGIN:] = self.model.numpy_terms(
                self.surface, poses[:, 0], poses[:, 1], self.sphere_radius
            )
        elif self.model.numpy_margin is not None:
            out[:, TERM_MARGIN] = self.model.numpy_margin(
                self.surface, poses[:, 0], poses[:, 1], self.sphere_radius
            )

    @property
    def exact_margin(self) -> bool:
        """Whether :meth:`contact_terms` fills ``TERM_MARGIN`` (the model's own margin)."""
        return self.model.numpy_margin is not None

    def tracked_step(
        self,
        poses: FloatArray,
        omega: FloatArray,
        slip: FloatArray,
        terms: FloatArray,
        out: FloatArray,
        failed: NDArray[np.bool_],
        status: NDArray[np.int8] | None = None,
        substeps: NDArray[np.int64] | None = None,
    ) -> Callable[[], Any]:
        """:meth:`step_tracked` bound to fixed arrays, as a callable without arguments.

        For a hot loop that steps the same preallocated arrays every time (the env engine):
        the compiled kernel with its arguments bound, without a method call per step.
        ``status`` and ``substeps`` (B,): see :meth:`step_tracked` (error control only).
        """
        if self._adaptive is not None:
            status, substeps = self._row_outputs(poses, status, substeps)
            return functools.partial(
                self._adaptive.pose_dopri_rows, poses, omega, slip, self._params,
                self.control, terms, out, failed, status, substeps,
            )  # fmt: skip
        if self._kernels is not None:
            return functools.partial(
                self._kernels.pose_rk4_tracked, poses, omega, slip, self._params,
                self.substeps, terms, out, failed,
            )  # fmt: skip
        return functools.partial(self.step_tracked, poses, omega, slip, terms, out, failed)

    def step_tracked(
        self,
        poses: FloatArray,
        omega: FloatArray,
        slip: FloatArray,
        terms: FloatArray,
        out: FloatArray,
        failed: NDArray[np.bool_],
        status: NDArray[np.int8] | None = None,
        substeps: NDArray[np.int64] | None = None,
    ) -> int:
        """:meth:`step_batch` for a caller that carries the contact terms of its poses.

        ``terms`` (B, 5) must hold :meth:`contact_terms` of ``poses`` and is updated to
        those of ``out`` (so the radius at the start of a step is not evaluated again).
        ``out`` (B, 6; may be ``poses`` itself) receives the poses with ``u_g`` wrapped to
        [-pi, pi). A row whose step met a singularity keeps its pose and terms and gets
        ``failed[i] = True`` (the others False); the other rows are stepped normally.

        With ``step_tolerance`` the step is error-controlled: ``status`` (int8, B) receives
        each row's outcome (``compiled_surface.OK``, ``NON_FINITE``: it met ``D = 0``,
        ``STEP_LIMIT``: the tolerance needed more than ``max_substeps`` trials; both of the
        latter are failed rows) and ``substeps`` (int64, B) its accepted substeps (read on
        entry as those of the row's previous step: its first trial substep is ``dt /
        substeps``; zeros for a fresh row); the call's counts are in :attr:`control`.

        :return: the number of failed rows.
        """
        if self._adaptive is not None:
            status, substeps = self._row_outputs(poses, status, substeps)
            return int(
                self._adaptive.pose_dopri_rows(
                    poses,
                    omega,
                    slip,
                    self._params,
                    self.control,
                    terms,
                    out,
                    failed,
                    status,
                    substeps,
                )
            )
        if self._kernels is not None:
            return int(
                self._kernels.pose_rk4_tracked(
                    poses, omega, slip, self._params, self.substeps, terms, out, failed
                )
            )
        for i in range(poses.shape[0]):
            pose = poses[i].copy()
            ok = self.step_one(pose, omega[i], slip[i if slip.shape[0] > 1 else 0], out[i])
            failed[i] = not ok
            if ok:
                out[i, 0] = (out[i, 0] + math.pi) % (2.0 * math.pi) - math.pi
                self.contact_terms(out[i : i + 1], terms[i : i + 1])
            else:
                out[i] = pose
        return int(np.count_nonzero(failed))

    @staticmethod
    def _row_outputs(
        poses: FloatArray, status: NDArray[np.int8] | None, substeps: NDArray[np.int64] | None
    ) -> tuple[NDArray[np.int8], NDArray[np.int64]]:
        """The per-row outputs of the error-controlled step (fresh arrays where None)."""
        n = poses.shape[0]
        return (
            np.zeros(n, np.int8) if status is None else status,
            np.zeros(n, np.int64) if substeps is None else substeps,
        )


def _check_tolerance(tolerance: Any, max_substeps: Any, stepper: PoseRK4) -> float:
    """``step_tolerance`` as a float (> 0, finite), after checking ``max_substeps`` and that
    ``stepper`` has error-controlled kernels."""
    from rolling_env import checks

    tol = checks.positive_number(
        tolerance, "step_tolerance", "None or a finite number > 0 (metres per substep)",
        KinematicsError,
    )  # fmt: skip
    checks.integer(max_substeps, "max_substeps", "an integer >= 1", KinematicsError, low=1)
    kernels = stepper.model.compiled
    if not stepper.compiled or kernels is None or kernels.error_controlled is None:
        raise KinematicsError(
            f"step_tolerance needs error-controlled kernels: model {stepper.model.name!r} "
            f"with backend {stepper.backend!r} has none on this surface (use model='exact' "
            "with a FourierSurface/FittedSurface and backend 'auto' or 'compiled')"
        )
    return tol
