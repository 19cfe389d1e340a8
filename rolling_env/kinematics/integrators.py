"""Right-hand sides and integrators of the rolling-contact kinematics.

Two state representations (see :mod:`rolling_env.kinematics.orientation`):

- chart states ``[u_g, v_g, u_s, v_s, psi]`` (..., 5), the paper's state (Eq. 12);
- poses ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (..., 6), singularity-free at the sphere poles.

Inputs ``omega`` (..., 3) rad/s and ``slip`` (..., 2) m/s broadcast against the batch of
states; both are held constant over one fixed step. FourierSurface instances take a compiled
(numba) path that reads the coefficient tables directly; any other object with
``radius(u, v, du)`` and ``alpha`` takes the numpy path. Both give the same numbers (tested).

Fixed-step functions raise :class:`~rolling_env.errors.KinematicsError` on bad input,
:class:`~rolling_env.kinematics.validation.ContactRangeError` if an *input* ``v_g`` lies
outside ``surface.v_range`` (results may leave it: check :func:`in_v_range`), and
:class:`~rolling_env.errors.SingularityError` if a result is not finite (the step crossed
``D = 0`` or, for chart states, a sphere pole). They never return NaN or inf.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.kinematics import _kernels
from rolling_env.kinematics.fields import chart_rhs, pose_rhs, radius_terms, shape_terms
from rolling_env.kinematics.orientation import poses_to_states, states_to_poses
from rolling_env.kinematics.validation import (
    POSE_DIM,
    STATE_DIM,
    ContactRangeError,
    as_float_array,
    validate_poses,
    validate_sphere_radius,
    validate_states,
    validate_surface,
    validate_timestep,
    validate_v_range,
    validate_vectors,
)

FloatArray = NDArray[np.float64]
_ZERO_SLIP = np.zeros((1, 2))
BACKENDS = ("auto", "numba", "numpy")


class _SurfaceData:
    """What the kernels need from a surface, extracted once per surface object.

    The coefficient tables are copied on first use: a surface whose arrays are modified in
    place afterwards is not seen by the compiled path (surfaces are treated as immutable).
    """

    __slots__ = ("__weakref__", "alpha", "breaks", "packed", "table", "v_range")

    def __init__(self, surface: Any) -> None:
        self.alpha = validate_surface(surface)
        v_range = getattr(surface, "v_range", None)
        self.v_range = (-math.inf, math.inf) if v_range is None else tuple(map(float, v_range))
        tables = _kernels.fourier_tables(surface) if _kernels.NUMBA_AVAILABLE else None
        self.breaks, self.table = tables if tables is not None else (None, None)
        self.packed: dict[tuple[float, float], FloatArray] = {}

    def kernel_params(self, sphere_radius: float, dt: float) -> FloatArray:
        """The packed surface of :func:`_kernels.pack_surface` for ``(R_s, dt)``."""
        key = (sphere_radius, dt)
        packed = self.packed.get(key)
        if packed is None:
            if len(self.packed) >= 32:  # many (R_s, dt) pairs: bound the memory
                self.packed.clear()
            packed = _kernels.pack_surface(
                self.breaks, self.table, self.alpha, sphere_radius, dt, self.v_range
            )
            self.packed[key] = packed
        return packed


_SURFACE_CACHE: weakref.WeakKeyDictionary[Any, _SurfaceData] = weakref.WeakKeyDictionary()


def _surface_data(surface: Any) -> _SurfaceData:
    try:
        return _SURFACE_CACHE[surface]
    except KeyError:
        data = _SurfaceData(surface)
        _SURFACE_CACHE[surface] = data
        return data
    except TypeError:  # not weak-referenceable or unhashable: no caching
        return _SurfaceData(surface)


def _sphere_radius(value: Any) -> float:
    if type(value) is float and value > 0.0 and value != math.inf:
        return value
    return validate_sphere_radius(value)


def _flatten(
    x: Any, omega: Any, slip: Any, dim: int, name: str
) -> tuple[FloatArray, FloatArray, FloatArray, tuple[int, ...]]:
    """Float64 (B, dim), (B|1, 3), (B|1, 2) arrays and the batch shape."""
    x = as_float_array(x, name)
    omega = as_float_array(omega, "omega")
    if x.shape == (dim,) and omega.shape == (3,):  # the single-state fast path
        if slip is None:
            return x.reshape(1, dim), omega.reshape(1, 3), _ZERO_SLIP, ()
        slip = as_float_array(slip, "slip")
        if slip.shape == (2,):
            return x.reshape(1, dim), omega.reshape(1, 3), slip.reshape(1, 2), ()
    if x.ndim == 0 or x.shape[-1] != dim:
        raise KinematicsError(f"{name} must have shape (..., {dim}), got shape {x.shape}")
    if omega.ndim == 0 or omega.shape[-1] != 3:
        raise KinematicsError(f"omega must have shape (..., 3), got shape {omega.shape}")
    if slip is None:
        slip = _ZERO_SLIP
        slip_batch: tuple[int, ...] = ()
    else:
        slip = as_float_array(slip, "slip")
        if slip.ndim == 0 or slip.shape[-1] != 2:
            raise KinematicsError(f"slip must have shape (..., 2), got shape {slip.shape}")
        slip_batch = slip.shape[:-1]
    batch = x.shape[:-1]
    if omega.shape[:-1] != batch or slip_batch not in ((), batch):
        try:
            batch = np.broadcast_shapes(batch, omega.shape[:-1], slip_batch)
        except ValueError as exc:
            raise KinematicsError(
                f"{name} {x.shape}, omega {omega.shape} and slip {np.shape(slip)} have "
                "incompatible batch shapes"
            ) from exc
        x = np.broadcast_to(x, (*batch, dim))
    size = math.prod(batch)
    flat_x = np.ascontiguousarray(x.reshape(size, dim))
    flat_w = _flat_input(omega, batch, size, 3)
    flat_v = _flat_input(slip, batch, size, 2)
    return flat_x, flat_w, flat_v, batch


def _flat_input(value: FloatArray, batch: tuple[int, ...], size: int, dim: int) -> FloatArray:
    if value.size == dim:
        return np.ascontiguousarray(value.reshape(1, dim))
    return np.ascontiguousarray(np.broadcast_to(value, (*batch, dim)).reshape(size, dim))


def _output(out: FloatArray | None, batch: tuple[int, ...], dim: int) -> FloatArray:
    if out is None:
        return np.empty((*batch, dim))
    if (
        not isinstance(out, np.ndarray)
        or out.shape != (*batch, dim)
        or out.dtype != np.float64
        or not out.flags.c_contiguous
    ):
        raise KinematicsError(
            f"out must be a C-contiguous float64 array of shape {(*batch, dim)}, got "
            f"{getattr(out, 'shape', type(out))}"
        )
    return out


def _raise_status(
    status: int,
    row: int,
    x: FloatArray,
    w: FloatArray,
    v: FloatArray,
    name: str,
    data: _SurfaceData,
    surface: Any,
    sphere_radius: float,
) -> None:
    """Turn a kernel status into the matching, specific exception."""
    if status == _kernels.BAD_INPUT:
        validate_vectors(x[row], name, x.shape[1])
        validate_vectors(w[min(row, w.shape[0] - 1)], "omega", 3)
        validate_vectors(v[min(row, v.shape[0] - 1)], "slip", 2)
    if status == _kernels.OUT_OF_RANGE:
        raise ContactRangeError(
            f"{name}[{row}] has v_g = {float(x[row, 1])!r}, outside the surface's valid range "
            f"{list(data.v_range)!r}"
        )
    from rolling_env.kinematics.controllability import singularity_margin

    margin = singularity_margin(x[row], surface, sphere_radius)
    raise SingularityError(
        f"the step from {name}[{row}] = {x[row].tolist()!r} met a singularity of the "
        "kinematics (D = R_s S2 + S1^(3/2) = 0, or cos u_s = 0 for chart states); at the "
        f"start of the step 1 + R_s k_nu = {float(margin.curvature):.3g} and cos u_s = "
        f"{float(margin.chart):.3g}. Check singularity_margin() before stepping, use smaller "
        "steps, or integrate poses (no pole)"
    )


def _use_kernel(data: _SurfaceData, backend: str) -> bool:
    if backend == "auto":
        return data.table is not None
    if backend == "numba":
        if data.table is None:
            raise KinematicsError(
                "backend='numba' needs numba and a FourierSurface (coefficient tables); "
                "use backend='auto' or 'numpy'"
            )
        return True
    if backend == "numpy":
        return False
    raise KinematicsError(f"backend must be one of {BACKENDS}, got {backend!r}")


def _numpy_rhs(
    x: FloatArray, w: FloatArray, v: FloatArray | None, surface: Any, rs: float, pose: bool
) -> FloatArray:
    r, r_u, r_uu = radius_terms(surface, x[..., 0], x[..., 1])
    alpha = float(surface.alpha)
    rhs = pose_rhs if pose else chart_rhs
    # Degenerate sections (R = R_u = 0) give NaN here, which the callers turn into errors.
    with np.errstate(divide="ignore", invalid="ignore"):
        return rhs(x, w, v, r, r_u, r_uu, alpha, rs)


def _numpy_check(
    x: FloatArray, w: FloatArray, v: FloatArray, name: str, surface: Any, check_range: bool
) -> None:
    validate_vectors(x, name, x.shape[-1])
    validate_vectors(w, "omega", 3)
    validate_vectors(v, "slip", 2)
    if check_range:
        validate_v_range(x[..., 1], surface)


def _derivative(
    x: Any,
    omega: Any,
    surface: Any,
    sphere_radius: Any,
    slip: Any,
    pose: bool,
    check_range: bool,
    backend: str,
) -> FloatArray:
    dim, name = (POSE_DIM, "poses") if pose else (STATE_DIM, "states")
    rs = _sphere_radius(sphere_radius)
    data = _surface_data(surface)
    fx, fw, fv, batch = _flatten(x, omega, slip, dim, name)
    out = np.empty((*batch, dim))
    flat_out = out.reshape(-1, dim)
    if _use_kernel(data, backend):
        kernel = _kernels.pose_rhs_batch if pose else _kernels.chart_rhs_batch
        params = data.kernel_params(rs, 0.0)
        status, row = kernel(fx, fw, fv, params, check_range, flat_out)
        if status != _kernels.OK:
            _raise_status(status, row, fx, fw, fv, name, data, surface, rs)
        return out
    _numpy_check(fx, fw, fv, name, surface, check_range)
    flat_out[...] = _numpy_rhs(fx, fw, None if slip is None else fv, surface, rs, pose)
    if not np.all(np.isfinite(flat_out)):
        row = int(np.argwhere(~np.isfinite(flat_out))[0, 0])
        _raise_status(_kernels.NON_FINITE, row, fx, fw, fv, name, data, surface, rs)
    return out


def state_derivative(
    states: ArrayLike,
    omega: ArrayLike,
    surface: Any,
    sphere_radius: float,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """``x_dot`` of chart states (corrected Eq. 11-12), shape (..., 5).

    :param states: (..., 5) ``[u_g, v_g, u_s, v_s, psi]`` (radians).
    :param omega: (..., 3) ``(w_x, w_y, w_z)``, the object's angular velocity relative to the
        sphere in the contact frame (rad/s).
    :param surface: FourierSurface, FittedSurface or any object with ``radius(u, v, du)`` and
        ``alpha``.
    :param sphere_radius: ``R_s`` (metres, > 0).
    :param slip: None (pure rolling) or (..., 2) ``(v_x, v_y)``, the velocity of the object's
        contact point relative to the sphere's (m/s).
    :param check_range: raise :class:`ContactRangeError` if a ``v_g`` is outside
        ``surface.v_range``.
    :param backend: ``"auto"`` (compiled for FourierSurface), ``"numba"`` or ``"numpy"``.
    :return: (broadcast batch, 5) time derivative (rad/s).
    """
    return _derivative(states, omega, surface, sphere_radius, slip, False, check_range, backend)


def pose_derivative(
    poses: ArrayLike,
    omega: ArrayLike,
    surface: Any,
    sphere_radius: float,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """Time derivative of poses ``[u_g, v_g, q]`` (..., 6); see :func:`state_derivative`."""
    return _derivative(poses, omega, surface, sphere_radius, slip, True, check_range, backend)


def _rk4(
    x: Any,
    omega: Any,
    surface: Any,
    sphere_radius: Any,
    dt: Any,
    substeps: Any,
    slip: Any,
    out: FloatArray | None,
    pose: bool,
    check_range: bool,
    backend: str,
) -> FloatArray:
    dim, name = (POSE_DIM, "poses") if pose else (STATE_DIM, "states")
    rs = _sphere_radius(sphere_radius)
    data = _surface_data(surface)
    if (
        data.table is not None
        and backend == "auto"
        and type(dt) is float
        and 0.0 < dt < math.inf
        and type(substeps) is int
        and substeps >= 1
    ):
        result = _rk4_one(x, omega, slip, out, surface, data, rs, dt, substeps, pose, check_range)
        if result is not None:
            return result
    dt, substeps = validate_timestep(dt, substeps)
    fx, fw, fv, batch = _flatten(x, omega, slip, dim, name)
    if pose:
        validate_poses(fx)
    result = _output(out, batch, dim)
    flat_out = result.reshape(-1, dim)
    if _use_kernel(data, backend):
        kernel = _kernels.pose_rk4 if pose else _kernels.chart_rk4
        params = data.kernel_params(rs, dt)
        status, row = kernel(fx, fw, fv, params, substeps, check_range, flat_out)
        if status != _kernels.OK:
            _raise_status(status, row, fx, fw, fv, name, data, surface, rs)
        return result
    _numpy_check(fx, fw, fv, name, surface, check_range)
    v = None if slip is None else fv
    h = dt / substeps
    y = fx.copy()
    for _ in range(substeps):
        k1 = _numpy_rhs(y, fw, v, surface, rs, pose)
        k2 = _numpy_rhs(y + 0.5 * h * k1, fw, v, surface, rs, pose)
        k3 = _numpy_rhs(y + 0.5 * h * k2, fw, v, surface, rs, pose)
        k4 = _numpy_rhs(y + h * k3, fw, v, surface, rs, pose)
        y += (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        if pose:
            y[:, 2:] /= np.linalg.norm(y[:, 2:], axis=1, keepdims=True)
    if not np.all(np.isfinite(y)):
        row = int(np.argwhere(~np.isfinite(y))[0, 0])
        _raise_status(_kernels.NON_FINITE, row, fx, fw, fv, name, data, surface, rs)
    flat_out[...] = y
    return result


_ZERO_SLIP_1 = np.zeros(2)


def _rk4_one(
    x: Any,
    omega: Any,
    slip: Any,
    out: Any,
    surface: Any,
    data: _SurfaceData,
    rs: float,
    dt: float,
    substeps: int,
    pose: bool,
    check_range: bool,
) -> FloatArray | None:
    """Compiled single-state step, or None if the arguments are not plain single vectors."""
    dim = POSE_DIM if pose else STATE_DIM
    try:
        x = np.asarray(x, dtype=np.float64)
        omega = np.asarray(omega, dtype=np.float64)
        v = _ZERO_SLIP_1 if slip is None else np.asarray(slip, dtype=np.float64)
    except (TypeError, ValueError):  # the general path reports it properly
        return None
    if x.shape != (dim,) or omega.shape != (3,) or v.shape != (2,):
        return None
    if out is None:
        out = np.empty(dim)
    elif not (type(out) is np.ndarray and out.shape == (dim,) and out.dtype == np.float64):
        return None
    if pose and abs(x[2] * x[2] + x[3] * x[3] + x[4] * x[4] + x[5] * x[5] - 1.0) > 2e-6:
        validate_poses(x)
    kernel = _kernels.pose_rk4_one if pose else _kernels.chart_rk4_one
    params = data.kernel_params(rs, dt)
    status, _ = kernel(x, omega, v, params, substeps, check_range, out)
    if status != _kernels.OK:
        _raise_status(
            status, 0, x.reshape(1, dim), omega.reshape(1, 3), v.reshape(1, 2),
            "poses" if pose else "states", data, surface, rs,
        )  # fmt: skip
    return out


def rk4_step(
    states: ArrayLike,
    omega: ArrayLike,
    surface: Any,
    sphere_radius: float,
    dt: float,
    substeps: int = 1,
    slip: ArrayLike | None = None,
    out: FloatArray | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """Advance chart states by ``dt`` seconds with ``substeps`` classical RK4 steps.

    ``omega`` and ``slip`` are held constant over ``dt``. ``v_s`` and ``psi`` are not wrapped.

    :param states: (..., 5) chart states.
    :param dt: step length (s, > 0).
    :param substeps: number of RK4 steps of ``dt / substeps`` (>= 1).
    :param out: optional C-contiguous float64 array of the result's shape to write into; may
        be ``states`` itself for an in-place update.
    :return: (..., 5) new states (``out`` if given).
    :raises SingularityError: the step met ``D = 0`` or ``cos u_s = 0`` (use
        :func:`rk4_step_pose` to go through the sphere poles).

    Other arguments as :func:`state_derivative`.
    """
    return _rk4(
        states, omega, surface, sphere_radius, dt, substeps, slip, out, False, check_range, backend
    )


def rk4_step_pose(
    poses: ArrayLike,
    omega: ArrayLike,
    surface: Any,
    sphere_radius: float,
    dt: float,
    substeps: int = 1,
    slip: ArrayLike | None = None,
    out: FloatArray | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """Advance poses ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (..., 6) by ``dt`` with RK4.

    Singularity-free at the sphere poles; the quaternion is renormalised after every substep.
    Read chart states off the result with :func:`poses_to_states`. Arguments as
    :func:`rk4_step`.
    """
    return _rk4(
        poses, omega, surface, sphere_radius, dt, substeps, slip, out, True, check_range, backend
    )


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
    :param backend: ``"auto"`` (compiled where available) or ``"numpy"`` (the reference path).
    """

    def __init__(
        self,
        surface: Any,
        sphere_radius: float,
        dt: float,
        substeps: int = 1,
        backend: str = "auto",
    ) -> None:
        if backend not in ("auto", "numpy"):
            raise KinematicsError(f"backend must be 'auto' or 'numpy', got {backend!r}")
        self.surface = surface
        self.sphere_radius = validate_sphere_radius(sphere_radius)
        self.dt, self.substeps = validate_timestep(dt, substeps)
        data = _surface_data(surface)
        self.compiled: bool = backend == "auto" and data.table is not None
        self._params = data.kernel_params(self.sphere_radius, self.dt) if self.compiled else None

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_params"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._params = (
            _surface_data(self.surface).kernel_params(self.sphere_radius, self.dt)
            if self.compiled
            else None
        )

    def step_one(
        self, pose: FloatArray, omega: FloatArray, slip: FloatArray, out: FloatArray
    ) -> bool:
        """Advance one pose (6,) with omega (3,) and slip (2,) into ``out`` (6,).

        :return: True if the result is finite, False if the step met a singularity
            (``out`` then holds unspecified values).
        """
        if self.compiled:
            status, _ = _kernels.pose_rk4_one(
                pose, omega, slip, self._params, self.substeps, False, out
            )
            return status == _kernels.OK
        try:
            rk4_step_pose(
                pose, omega, self.surface, self.sphere_radius, self.dt, self.substeps, slip,
                out, check_range=False, backend="numpy",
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
        if self.compiled:
            status, row = _kernels.pose_rk4(
                poses, omega, slip, self._params, self.substeps, False, out
            )
            return -1 if status == _kernels.OK else int(row)
        for i in range(poses.shape[0]):
            if not self.step_one(poses[i], omega[i], slip[i if slip.shape[0] > 1 else 0], out[i]):
                return i
        return -1

    def contact_terms(self, poses: FloatArray, out: FloatArray) -> None:
        """Contact terms of poses (B, 6) into ``out`` (B, 5), for :meth:`step_tracked`.

        Columns ``[R, R_u, R_uu, sin u_g, cos u_g]`` at each pose's contact (m, m, m, -, -).
        """
        if self.compiled:
            _kernels.contact_terms(poses, self._params, out)
            return
        r, r_u, r_uu = radius_terms(self.surface, poses[:, 0], poses[:, 1])
        out[:, 0], out[:, 1], out[:, 2] = r, r_u, r_uu
        out[:, 3], out[:, 4] = np.sin(poses[:, 0]), np.cos(poses[:, 0])

    def step_tracked(
        self,
        poses: FloatArray,
        omega: FloatArray,
        slip: FloatArray,
        terms: FloatArray,
        out: FloatArray,
        failed: NDArray[np.bool_],
    ) -> int:
        """:meth:`step_batch` for a caller that carries the contact terms of its poses.

        ``terms`` (B, 5) must hold :meth:`contact_terms` of ``poses`` and is updated to
        those of ``out`` (so the radius at the start of a step is not evaluated again).
        ``out`` (B, 6; may be ``poses`` itself) receives the poses with ``u_g`` wrapped to
        [-pi, pi). A row whose step met a singularity keeps its pose and terms and gets
        ``failed[i] = True`` (the others False); the other rows are stepped normally.

        :return: the number of failed rows.
        """
        if self.compiled:
            return int(
                _kernels.pose_rk4_tracked(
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


def in_v_range(states: ArrayLike, surface: Any) -> NDArray[np.bool_]:
    """Whether each state's (or pose's) ``v_g`` lies in ``surface.v_range``; shape (...)."""
    x = as_float_array(states, "states")
    if x.ndim == 0 or x.shape[-1] not in (STATE_DIM, POSE_DIM):
        raise KinematicsError(f"states must have shape (..., 5) or (..., 6), got {x.shape}")
    v = x[..., 1]
    v_range = getattr(surface, "v_range", None)
    if v_range is None:
        return np.ones(v.shape, dtype=bool)
    return (v >= v_range[0]) & (v <= v_range[1])


# ---------------------------------------------------------------------- adaptive solver


InputLike = ArrayLike | Callable[[float], ArrayLike] | None


@dataclass
class Trajectory:
    """Result of :func:`integrate_adaptive`.

    :ivar t: (N,) output times (s).
    :ivar states: (N, 5) chart states (read off the quaternion when integrating poses, with
        ``v_s`` and ``psi`` then wrapped to (-pi, pi]).
    :ivar poses: (N, 6) poses, or None when chart states were integrated.
    :ivar event: name of the terminal event that stopped the run, or None.
    :ivar t_event: time of that event (s), or None.
    :ivar n_rhs: number of right-hand-side evaluations.
    :ivar message: the solver's message.
    :ivar success: whether the solver reached ``t_final`` or a terminal event.
    """

    t: FloatArray
    states: FloatArray
    poses: FloatArray | None
    event: str | None
    t_event: float | None
    n_rhs: int
    message: str
    success: bool = True


def _input_function(value: InputLike, dim: int, name: str) -> Callable[[float], FloatArray] | None:
    if value is None:
        return None
    if callable(value):

        def evaluate(t: float) -> FloatArray:
            return validate_vectors(value(t), name, dim).reshape(dim)

        return evaluate
    constant = validate_vectors(value, name, dim)
    if constant.shape != (dim,):
        raise KinematicsError(f"{name} must have shape ({dim},) or be a callable of t")
    return lambda t: constant


def _positive_float(value: Any, message: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"{message}, got {value!r}") from exc
    if not (math.isfinite(number) and number > 0.0):
        raise KinematicsError(f"{message}, got {value!r}")
    return number


def integrate_adaptive(
    initial_state: ArrayLike,
    surface: Any,
    sphere_radius: float,
    t_final: float,
    omega: InputLike,
    slip: InputLike = None,
    *,
    method: str = "RK45",
    rtol: float = 1e-3,
    atol: float = 1e-5,
    max_step: float = np.inf,
    t_eval: ArrayLike | None = None,
    orientation: bool = False,
    singularity_tol: float = 1e-6,
) -> Trajectory:
    """Integrate the kinematics with :func:`scipy.integrate.solve_ivp` (default: the paper's
    ODE45 equivalent, RK45 with ``atol = 1e-5`` and MATLAB's default ``rtol = 1e-3``).

    Terminal events stop the run when ``v_g`` leaves ``surface.v_range`` (``"left_v_range"``),
    when ``D / S1^(3/2) = 1 + R_s k_nu`` falls to ``singularity_tol`` (``"curvature_singularity"``)
    and, for chart states, when ``|cos u_s|`` falls to ``singularity_tol`` (``"sphere_pole"``;
    pass ``orientation=True`` to integrate the quaternion pose instead, which has no pole).

    :param initial_state: (5,) chart state ``[u_g, v_g, u_s, v_s, psi]``.
    :param t_final: end time (s, > 0).
    :param omega: (3,) constant angular velocity or a callable ``t -> (3,)`` (rad/s).
    :param slip: None, (2,) constant slip velocity or a callable ``t -> (2,)`` (m/s).
    :param method: any solve_ivp method (``"RK45"``, ``"DOP853"``, ...).
    :param orientation: integrate poses (quaternion orientation) instead of chart states.
    :param t_eval: output times; default: the solver's steps.
    :param max_step: largest solver step (s).
    :param singularity_tol: event threshold (>= 0) of the two singularity margins.
    :raises KinematicsError: bad arguments; ``ContactRangeError`` for a start outside
        ``surface.v_range``; ``SingularityError`` if the right-hand side stops being finite.
    """
    from scipy.integrate import solve_ivp

    rs = validate_sphere_radius(sphere_radius)
    state0 = validate_states(initial_state, surface)
    if state0.shape != (STATE_DIM,):
        raise KinematicsError(f"initial_state must have shape (5,), got {state0.shape}")
    t_final = _positive_float(t_final, "t_final must be a positive time in seconds")
    tol = as_float_array(singularity_tol, "singularity_tol")
    if tol.shape != () or not (np.isfinite(tol) and tol >= 0.0):
        raise KinematicsError(f"singularity_tol must be finite and >= 0, got {singularity_tol!r}")
    singularity_tol = float(tol)
    omega_fn = _input_function(omega, 3, "omega")
    if omega_fn is None:
        raise KinematicsError("omega must be given (a (3,) array or a callable of t)")
    slip_fn = _input_function(slip, 2, "slip")
    data = _surface_data(surface)
    fast = data.table is not None
    dim = POSE_DIM if orientation else STATE_DIM
    pose_flag = bool(orientation)
    params = data.kernel_params(rs, 0.0) if fast else None
    deriv = np.empty((1, dim))
    counter = [0]

    def rhs(t: float, y: FloatArray) -> FloatArray:
        counter[0] += 1
        w = omega_fn(t).reshape(1, 3)
        v = _ZERO_SLIP if slip_fn is None else slip_fn(t).reshape(1, 2)
        if fast:
            kernel = _kernels.pose_rhs_batch if pose_flag else _kernels.chart_rhs_batch
            status, _ = kernel(y.reshape(1, dim), w, v, params, False, deriv)
            result = deriv[0].copy()
        else:
            status = _kernels.OK
            result = _numpy_rhs(
                y.reshape(1, dim), w, None if slip_fn is None else v, surface, rs, pose_flag
            )[0]
        if status != _kernels.OK or not np.all(np.isfinite(result)):
            # normally the terminal events stop the run first; this is the last line of defence
            raise SingularityError(
                f"the kinematics are not finite at t = {t!r} s, state {y.tolist()!r}: a "
                "singularity (D = 0 or cos u_s = 0) was reached; raise singularity_tol or "
                "integrate poses (orientation=True)"
            )
        return result

    v_min, v_max = data.v_range
    events: list[Callable[[float, FloatArray], float]] = []
    names: list[str] = []

    def left_v_range(t: float, y: FloatArray) -> float:
        return min(y[1] - v_min, v_max - y[1]) if np.isfinite(v_min + v_max) else 1.0

    def curvature_singularity(t: float, y: FloatArray) -> float:
        r, r_u, r_uu = radius_terms(surface, y[0], y[1])
        s1, _, d = shape_terms(r, r_u, r_uu, rs)
        return float(d / (s1 * np.sqrt(s1))) - singularity_tol

    chart_side = 1.0 if math.cos(state0[2]) >= 0.0 else -1.0

    def sphere_pole(t: float, y: FloatArray) -> float:
        # signed, so that crossing the pole (where |cos u_s| only touches 0) is detected
        return chart_side * math.cos(y[2]) - singularity_tol

    for name, event in (
        ("left_v_range", left_v_range),
        ("curvature_singularity", curvature_singularity),
        ("sphere_pole", sphere_pole),
    ):
        if name == "sphere_pole" and orientation:
            continue
        event.terminal = True  # type: ignore[attr-defined]
        events.append(event)
        names.append(name)

    y0 = states_to_poses(state0) if orientation else state0
    result = solve_ivp(
        rhs,
        (0.0, t_final),
        y0,
        method=method,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        t_eval=None if t_eval is None else np.asarray(t_eval, dtype=np.float64),
        events=events,
    )
    event_name, t_event = None, None
    for name, times in zip(names, result.t_events):
        if len(times):
            event_name, t_event = name, float(times[0])
    y = result.y.T
    if orientation:
        y[:, 2:] /= np.linalg.norm(y[:, 2:], axis=1, keepdims=True)
        poses = y
        states = poses_to_states(poses)
    else:
        poses, states = None, y
    return Trajectory(
        t=result.t,
        states=states,
        poses=poses,
        event=event_name,
        t_event=t_event,
        n_rhs=counter[0],
        message=str(result.message),
        success=bool(result.success),
    )
