"""Fixed-step right-hand sides and RK4 of the rolling-contact kinematics (checked API).

Two state representations (see :mod:`rolling_env.kinematics.orientation`):

- chart states ``[u_g, v_g, u_s, v_s, psi]`` (..., 5), the paper's state (Eq. 12);
- poses ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (..., 6), singularity-free at the sphere poles.

Inputs ``omega`` (..., 3) rad/s and ``slip`` (..., 2) m/s broadcast against the batch of
states; both are held constant over one fixed step. ``model`` selects the right-hand side
(:mod:`rolling_env.kinematics.models`, default the paper's); ``backend`` the path:
``"auto"`` compiled where the surface offers coefficient tables
(:class:`~rolling_env.surfaces.HasCoefficientTables`), ``"compiled"`` (required) or
``"numpy"`` (the reference). Both paths give the same numbers (tested).

These functions raise :class:`~rolling_env.errors.KinematicsError` on bad input,
:class:`~rolling_env.kinematics.validation.ContactRangeError` if an *input* ``v_g`` lies
outside ``surface.v_range`` (results may leave it: check :func:`in_v_range`), and
:class:`~rolling_env.errors.SingularityError` if a result is not finite (the step crossed
``D = 0`` or, for chart states, a sphere pole). They never return NaN or inf.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.kinematics.compiled_surface import (
    BAD_INPUT,
    NON_FINITE,
    OK,
    OUT_OF_RANGE,
    SurfaceData,
    surface_data,
    use_compiled,
)
from rolling_env.kinematics.models import CompiledModel, RollingModel, get_model
from rolling_env.kinematics.validation import (
    POSE_DIM,
    STATE_DIM,
    ContactRangeError,
    as_float_array,
    validate_poses,
    validate_sphere_radius,
    validate_timestep,
    validate_v_range,
    validate_vectors,
)
from rolling_env.surfaces import HasVRange, SurfaceLike

FloatArray = NDArray[np.float64]
_ZERO_SLIP = np.zeros((1, 2))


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
    data: SurfaceData,
    surface: SurfaceLike,
    sphere_radius: float,
    model: RollingModel,
) -> None:
    """Turn a kernel status into the matching, specific exception (the singularity named
    with the model's own margin)."""
    if status == BAD_INPUT:
        validate_vectors(x[row], name, x.shape[1])
        validate_vectors(w[min(row, w.shape[0] - 1)], "omega", 3)
        validate_vectors(v[min(row, v.shape[0] - 1)], "slip", 2)
    if status == OUT_OF_RANGE:
        raise ContactRangeError(
            f"{name}[{row}] has v_g = {float(x[row, 1])!r}, outside the surface's valid range "
            f"{list(data.v_range)!r}"
        )
    if model.numpy_margin is not None:  # the model's own margin (the exact model's D)
        with np.errstate(divide="ignore", invalid="ignore"):
            k_min = model.numpy_margin(surface, x[row, 0], x[row, 1], sphere_radius)
        chart = math.cos(x[row, 2]) if x.shape[1] == STATE_DIM else 1.0
        raise SingularityError(
            f"the step from {name}[{row}] = {x[row].tolist()!r} met a singularity of the "
            f"{model.name} kinematics (det(I + R_s K) = 0: a concave curvature radius equal "
            "to R_s, or cos u_s = 0 for chart states); at the start of the step "
            f"min_i (1 + R_s k_i) = {float(1.0 + k_min):.3g} and cos u_s = {chart:.3g}. "
            "Check singularity_margin() before stepping, use smaller steps, or integrate "
            "poses (no pole)"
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


def compiled_kernels(
    data: SurfaceData, model: RollingModel, backend: str, surface: SurfaceLike
) -> CompiledModel | None:
    """The model's compiled kernels if ``backend`` selects them for this surface, else None."""
    if not use_compiled(data.has_tables, backend):
        return None
    if model.compiled is None or not model.compiled.supports(surface, data):
        if backend == "compiled":
            raise KinematicsError(
                f"model {model.name!r} has no compiled kernels for a {type(surface).__name__}"
            )
        return None
    return model.compiled


def _numpy_check(
    x: FloatArray, w: FloatArray, v: FloatArray, name: str, surface: SurfaceLike, check_range: bool
) -> None:
    validate_vectors(x, name, x.shape[-1])
    validate_vectors(w, "omega", 3)
    validate_vectors(v, "slip", 2)
    if check_range:
        validate_v_range(x[..., 1], surface)


def _derivative(
    x: Any,
    omega: Any,
    surface: SurfaceLike,
    sphere_radius: Any,
    slip: Any,
    pose: bool,
    check_range: bool,
    backend: str,
    model: str | RollingModel,
) -> FloatArray:
    dim, name = (POSE_DIM, "poses") if pose else (STATE_DIM, "states")
    rs = _sphere_radius(sphere_radius)
    data = surface_data(surface)
    rolling = get_model(model)
    fx, fw, fv, batch = _flatten(x, omega, slip, dim, name)
    out = np.empty((*batch, dim))
    flat_out = out.reshape(-1, dim)
    compiled = compiled_kernels(data, rolling, backend, surface)
    if compiled is not None:
        kernel = compiled.pose_rhs_batch if pose else compiled.chart_rhs_batch
        params = compiled.pack(surface, data, rs, 0.0)
        status, row = kernel(fx, fw, fv, params, check_range, flat_out)
        if status != OK:
            _raise_status(status, row, fx, fw, fv, name, data, surface, rs, rolling)
        return out
    _numpy_check(fx, fw, fv, name, surface, check_range)
    flat_out[...] = rolling.numpy_rhs(fx, fw, None if slip is None else fv, surface, rs, pose)
    if not np.all(np.isfinite(flat_out)):
        row = int(np.argwhere(~np.isfinite(flat_out))[0, 0])
        _raise_status(NON_FINITE, row, fx, fw, fv, name, data, surface, rs, rolling)
    return out


def state_derivative(
    states: ArrayLike,
    omega: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
    model: str | RollingModel = "paper",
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
    :param backend: ``"auto"`` (compiled where the surface has coefficient tables),
        ``"compiled"`` or ``"numpy"``.
    :param model: the rolling model (:data:`~rolling_env.kinematics.models.MODELS`).
    :return: (broadcast batch, 5) time derivative (rad/s).
    """
    return _derivative(
        states, omega, surface, sphere_radius, slip, False, check_range, backend, model
    )


def pose_derivative(
    poses: ArrayLike,
    omega: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
    model: str | RollingModel = "paper",
) -> FloatArray:
    """Time derivative of poses ``[u_g, v_g, q]`` (..., 6); see :func:`state_derivative`."""
    return _derivative(
        poses, omega, surface, sphere_radius, slip, True, check_range, backend, model
    )


def _rk4(
    x: Any,
    omega: Any,
    surface: SurfaceLike,
    sphere_radius: Any,
    dt: Any,
    substeps: Any,
    slip: Any,
    out: FloatArray | None,
    pose: bool,
    check_range: bool,
    backend: str,
    model: str | RollingModel,
) -> FloatArray:
    dim, name = (POSE_DIM, "poses") if pose else (STATE_DIM, "states")
    rs = _sphere_radius(sphere_radius)
    data = surface_data(surface)
    rolling = get_model(model)
    compiled = compiled_kernels(data, rolling, backend, surface)
    if (
        compiled is not None
        and type(dt) is float
        and 0.0 < dt < math.inf
        and type(substeps) is int
        and substeps >= 1
    ):
        result = _rk4_one(
            x,
            omega,
            slip,
            out,
            surface,
            data,
            compiled,
            rolling,
            rs,
            dt,
            substeps,
            pose,
            check_range,
        )
        if result is not None:
            return result
    dt, substeps = validate_timestep(dt, substeps)
    fx, fw, fv, batch = _flatten(x, omega, slip, dim, name)
    if pose:
        validate_poses(fx)
    result = _output(out, batch, dim)
    flat_out = result.reshape(-1, dim)
    if compiled is not None:
        kernel = compiled.pose_rk4 if pose else compiled.chart_rk4
        params = compiled.pack(surface, data, rs, dt)
        status, row = kernel(fx, fw, fv, params, substeps, check_range, flat_out)
        if status != OK:
            _raise_status(status, row, fx, fw, fv, name, data, surface, rs, rolling)
        return result
    _numpy_check(fx, fw, fv, name, surface, check_range)
    v = None if slip is None else fv
    h = dt / substeps
    y = fx.copy()
    for _ in range(substeps):
        k1 = rolling.numpy_rhs(y, fw, v, surface, rs, pose)
        k2 = rolling.numpy_rhs(y + 0.5 * h * k1, fw, v, surface, rs, pose)
        k3 = rolling.numpy_rhs(y + 0.5 * h * k2, fw, v, surface, rs, pose)
        k4 = rolling.numpy_rhs(y + h * k3, fw, v, surface, rs, pose)
        y += (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        if pose:
            y[:, 2:] /= np.linalg.norm(y[:, 2:], axis=1, keepdims=True)
    if not np.all(np.isfinite(y)):
        row = int(np.argwhere(~np.isfinite(y))[0, 0])
        _raise_status(NON_FINITE, row, fx, fw, fv, name, data, surface, rs, rolling)
    flat_out[...] = y
    return result


_ZERO_SLIP_1 = np.zeros(2)


def _rk4_one(
    x: Any,
    omega: Any,
    slip: Any,
    out: Any,
    surface: SurfaceLike,
    data: SurfaceData,
    compiled: CompiledModel,
    rolling: RollingModel,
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
    kernel = compiled.pose_rk4_one if pose else compiled.chart_rk4_one
    params = compiled.pack(surface, data, rs, dt)
    status, _ = kernel(x, omega, v, params, substeps, check_range, out)
    if status != OK:
        _raise_status(
            status, 0, x.reshape(1, dim), omega.reshape(1, 3), v.reshape(1, 2),
            "poses" if pose else "states", data, surface, rs, rolling,
        )  # fmt: skip
    return out


def rk4_step(
    states: ArrayLike,
    omega: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    dt: float,
    substeps: int = 1,
    slip: ArrayLike | None = None,
    out: FloatArray | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
    model: str | RollingModel = "paper",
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
        states, omega, surface, sphere_radius, dt, substeps, slip, out, False, check_range,
        backend, model,
    )  # fmt: skip


def rk4_step_pose(
    poses: ArrayLike,
    omega: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    dt: float,
    substeps: int = 1,
    slip: ArrayLike | None = None,
    out: FloatArray | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
    model: str | RollingModel = "paper",
) -> FloatArray:
    """Advance poses ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (..., 6) by ``dt`` with RK4.

    Singularity-free at the sphere poles; the quaternion is renormalised after every substep.
    Read chart states off the result with :func:`poses_to_states`. Arguments as
    :func:`rk4_step`.
    """
    return _rk4(
        poses, omega, surface, sphere_radius, dt, substeps, slip, out, True, check_range,
        backend, model,
    )  # fmt: skip


def in_v_range(states: ArrayLike, surface: SurfaceLike) -> NDArray[np.bool_]:
    """Whether each state's (or pose's) ``v_g`` lies in ``surface.v_range``; shape (...)."""
    x = as_float_array(states, "states")
    if x.ndim == 0 or x.shape[-1] not in (STATE_DIM, POSE_DIM):
        raise KinematicsError(f"states must have shape (..., 5) or (..., 6), got {x.shape}")
    v = x[..., 1]
    if not isinstance(surface, HasVRange):
        return np.ones(v.shape, dtype=bool)
    v_min, v_max = surface.v_range
    return (v >= v_min) & (v <= v_max)
