"""Input checks of the rolling-contact kinematics.

Every public function of :mod:`rolling_env.kinematics` validates its arguments with these
helpers, so bad input fails early with a :class:`~rolling_env.errors.KinematicsError` that
names the argument and the offending value, never with a NaN or a numpy traceback.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env import checks
from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.surfaces import HasVRange, SurfaceLike

FloatArray = NDArray[np.float64]

STATE_DIM = 5
"""Length of the chart state ``[u_g, v_g, u_s, v_s, psi]``."""

POSE_DIM = 6
"""Length of the pose ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (orientation as a unit quaternion)."""


class ContactRangeError(KinematicsError):
    """The contact left the valid part of the surface (``v_g`` outside ``surface.v_range``)."""


def as_float_array(value: ArrayLike, name: str) -> FloatArray:
    """``value`` as a float64 array; :class:`KinematicsError` if it is not numeric."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"{name} must be a real numeric array, got {value!r}") from exc
    return array


def _check_finite(array: FloatArray, name: str) -> None:
    if not np.all(np.isfinite(array)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise KinematicsError(f"{name} must be finite, got {float(array[bad])!r} at index {bad}")


def validate_vectors(value: ArrayLike, name: str, dim: int) -> FloatArray:
    """Return ``value`` as a finite float64 array of shape (..., dim).

    :param value: array-like of shape (..., dim).
    :param name: argument name used in the error message.
    :param dim: required length of the last axis.
    :raises KinematicsError: wrong shape, non-numeric, NaN or inf.
    """
    array = as_float_array(value, name)
    if array.ndim == 0 or array.shape[-1] != dim:
        raise KinematicsError(f"{name} must have shape (..., {dim}), got shape {array.shape}")
    _check_finite(array, name)
    return array


def validate_states(
    states: ArrayLike, surface: SurfaceLike | None = None, *, check_range: bool = True
) -> FloatArray:
    """Check chart states ``[u_g, v_g, u_s, v_s, psi]`` of shape (..., 5).

    :param states: chart states (radians).
    :param surface: if given (and ``check_range``), ``v_g`` must lie in ``surface.v_range``.
    :param check_range: whether to check ``v_g`` against the surface's valid range.
    :raises KinematicsError: bad shape or non-finite entries.
    :raises ContactRangeError: ``v_g`` outside ``surface.v_range``.
    """
    array = validate_vectors(states, "states", STATE_DIM)
    if surface is not None and check_range:
        validate_v_range(array[..., 1], surface)
    return array


def validate_poses(
    poses: ArrayLike, surface: SurfaceLike | None = None, *, check_range: bool = True
) -> FloatArray:
    """Check poses ``[u_g, v_g, q_w, q_x, q_y, q_z]`` of shape (..., 6).

    The quaternion must have a norm within 1e-6 of 1 (it is renormalised by the integrators).

    :raises KinematicsError: bad shape, non-finite entries or a non-unit quaternion.
    :raises ContactRangeError: ``v_g`` outside ``surface.v_range``.
    """
    array = validate_vectors(poses, "poses", POSE_DIM)
    norm = np.linalg.norm(array[..., 2:], axis=-1)
    if np.any(np.abs(norm - 1.0) > 1e-6):
        worst = float(norm.flat[np.argmax(np.abs(norm - 1.0))])
        raise KinematicsError(f"pose quaternions must have unit norm, got norm {worst!r}")
    if surface is not None and check_range:
        validate_v_range(array[..., 1], surface)
    return array


def validate_v_range(v: FloatArray, surface: SurfaceLike) -> None:
    """Raise :class:`ContactRangeError` if any ``v`` lies outside ``surface.v_range``.

    Surfaces without a ``v_range`` attribute are taken as valid for all ``v``.
    """
    if not isinstance(surface, HasVRange):
        return
    v_min, v_max = surface.v_range
    outside = (v < v_min) | (v > v_max)
    if np.any(outside):
        bad = float(np.asarray(v)[outside].flat[0])
        raise ContactRangeError(
            f"v_g = {bad!r} is outside the surface's valid range [{v_min!r}, {v_max!r}]"
        )


def positive_number(value: Any, name: str, requirement: str) -> float:
    """``value`` as a finite float > 0, or :class:`KinematicsError` (``name must be
    requirement, got value``)."""
    return checks.positive_number(value, name, requirement, KinematicsError)


def validate_sphere_radius(sphere_radius: Any) -> float:
    """Return ``sphere_radius`` as a positive finite float (metres).

    :raises KinematicsError: not a real number, not finite, or <= 0.
    """
    return positive_number(sphere_radius, "sphere_radius", "a positive length in metres")


def validate_timestep(dt: Any, substeps: Any = 1) -> tuple[float, int]:
    """Return ``(dt, substeps)`` checked: ``dt`` finite and > 0 (s), ``substeps`` an int >= 1."""
    dt_value = positive_number(dt, "dt", "a positive time in seconds")
    steps = checks.integer(substeps, "substeps", "an integer >= 1", KinematicsError, low=1)
    return dt_value, steps


def validate_surface(surface: SurfaceLike) -> float:
    """Check that ``surface`` has ``radius(u, v, du)`` and a positive ``alpha``; return alpha.

    :raises KinematicsError: missing method/attribute or a non-positive ``alpha``.
    """
    if not callable(getattr(surface, "radius", None)):
        raise KinematicsError(
            f"surface must provide radius(u, v, du=0) (e.g. a FourierSurface), got {surface!r}"
        )
    return positive_number(getattr(surface, "alpha", None), "surface.alpha", "a positive length")


def raise_if_singular(
    curvature_margin: FloatArray, chart_margin: FloatArray | None = None, tol: float = 1e-9
) -> None:
    """Raise :class:`SingularityError` where ``|1 + R_s k| <= tol`` or ``|cos u_s| <= tol``.

    :param curvature_margin: ``D / S1^(3/2) = 1 + R_s k_nu`` (see
        :func:`rolling_env.kinematics.singularity_margin`).
    :param chart_margin: ``cos u_s``, or None to skip the sphere-chart check.
    """
    if np.any(np.abs(curvature_margin) <= tol):
        raise SingularityError(
            "the contact is at D = R_s S2 + S1^(3/2) = 0 (a concave region whose curvature "
            f"radius equals the sphere radius): curvature margin "
            f"{float(np.min(np.abs(curvature_margin)))!r}"
        )
    if chart_margin is not None and np.any(np.abs(chart_margin) <= tol):
        raise SingularityError(
            "the sphere contact is at a pole of the sphere chart (cos u_s = 0): "
            f"|cos u_s| = {float(np.min(np.abs(chart_margin)))!r}; integrate poses "
            "(quaternion orientation) instead of chart states"
        )
