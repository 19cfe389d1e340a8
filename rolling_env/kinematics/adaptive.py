"""Adaptive integration of the kinematics with scipy's ``solve_ivp`` (the paper's ODE45)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.kinematics.compiled_surface import OK, surface_data
from rolling_env.kinematics.controllability import curvature_margin
from rolling_env.kinematics.fixed_step import compiled_kernels
from rolling_env.kinematics.models import RollingModel, get_model
from rolling_env.kinematics.orientation import poses_to_states, states_to_poses
from rolling_env.kinematics.validation import (
    POSE_DIM,
    STATE_DIM,
    as_float_array,
    positive_number,
    validate_sphere_radius,
    validate_states,
    validate_vectors,
)
from rolling_env.surfaces import SurfaceLike

FloatArray = NDArray[np.float64]
_ZERO_SLIP = np.zeros((1, 2))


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


def integrate_adaptive(
    initial_state: ArrayLike,
    surface: SurfaceLike,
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
    backend: str = "auto",
    model: str | RollingModel = "paper",
) -> Trajectory:
    """Integrate the kinematics with :func:`scipy.integrate.solve_ivp` (default: the paper's
    ODE45 equivalent, RK45 with ``atol = 1e-5`` and MATLAB's default ``rtol = 1e-3``).

    Terminal events stop the run when ``v_g`` leaves ``surface.v_range`` (``"left_v_range"``),
    when the model's curvature margin falls to ``singularity_tol`` (``"curvature_singularity"``:
    :func:`~rolling_env.kinematics.controllability.curvature_margin`, ``D / S1^(3/2) =
    1 + R_s k_nu`` for ``"paper"``, ``min_i (1 + R_s k_i)`` over both principal curvatures
    of the fitted surface for ``"exact"``) and, for chart states, when ``|cos u_s|`` falls to
    ``singularity_tol`` (``"sphere_pole"``;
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
    :param backend: ``"auto"``, ``"compiled"`` or ``"numpy"`` (see :func:`rk4_step`).
    :param model: the rolling model (:data:`~rolling_env.kinematics.models.MODELS`).
    :raises KinematicsError: bad arguments; ``ContactRangeError`` for a start outside
        ``surface.v_range``; ``SingularityError`` if the right-hand side stops being finite.
    """
    from scipy.integrate import solve_ivp

    rs = validate_sphere_radius(sphere_radius)
    state0 = validate_states(initial_state, surface)
    if state0.shape != (STATE_DIM,):
        raise KinematicsError(f"initial_state must have shape (5,), got {state0.shape}")
    t_final = positive_number(t_final, "t_final", "a positive time in seconds")
    tol = as_float_array(singularity_tol, "singularity_tol")
    if tol.shape != () or not (np.isfinite(tol) and tol >= 0.0):
        raise KinematicsError(f"singularity_tol must be finite and >= 0, got {singularity_tol!r}")
    singularity_tol = float(tol)
    omega_fn = _input_function(omega, 3, "omega")
    if omega_fn is None:
        raise KinematicsError("omega must be given (a (3,) array or a callable of t)")
    slip_fn = _input_function(slip, 2, "slip")
    data = surface_data(surface)
    rolling = get_model(model)
    compiled = compiled_kernels(data, rolling, backend, surface)
    dim = POSE_DIM if orientation else STATE_DIM
    pose_flag = bool(orientation)
    params = compiled.pack(surface, data, rs, 0.0) if compiled is not None else None
    deriv = np.empty((1, dim))
    counter = [0]

    def rhs(t: float, y: FloatArray) -> FloatArray:
        counter[0] += 1
        w = omega_fn(t).reshape(1, 3)
        v = _ZERO_SLIP if slip_fn is None else slip_fn(t).reshape(1, 2)
        if compiled is not None:
            kernel = compiled.pose_rhs_batch if pose_flag else compiled.chart_rhs_batch
            status, _ = kernel(y.reshape(1, dim), w, v, params, False, deriv)
            result = deriv[0].copy()
        else:
            status = OK
            result = rolling.numpy_rhs(
                y.reshape(1, dim), w, None if slip_fn is None else v, surface, rs, pose_flag
            )[0]
        if status != OK or not np.all(np.isfinite(result)):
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
        # the active model's margin: 1 + R_s k_nu (paper), min_i (1 + R_s k_i) (exact)
        return float(curvature_margin(surface, y[0], y[1], rs, rolling)) - singularity_tol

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
