"""Exact rolling kinematics of a sphere on the fitted 3-D surface (numpy reference).

The paper's model (:mod:`rolling_env.kinematics.fields`) treats the object as its local
straight slice. This module integrates the sphere on the real embedding

    X(u, v) = C(v) + R(u, v) e(u, v),    e = cos u N(v) + sin u B(v)

(skeleton ``C``, section axes ``N, B`` of the curve frame; a straight skeleton for
:class:`~rolling_env.surfaces.FourierSurface`), with the full first and second fundamental
forms of ``X`` and the connection term in the spin: Montana's contact equations. The state,
inputs and pose form are those of the paper model, with the contact frame generalised to a
non-orthogonal chart (docs/kinematics.md, "Exact model"):

- ``x_g = X_u / |X_u|`` (around the section), ``z_g = X_u x X_v / |X_u x X_v|`` (outward),
  ``y_g = z_g x x_g`` (along the skeleton, orthogonal to ``x_g``; ``y_g = X_v/|X_v|`` only
  where ``X_u . X_v = 0``);
- ``J = [X_u, X_v] = [x_g, y_g] M`` with ``M = [[m11, m12], [0, m22]]``;
- ``K`` (2x2, symmetric) the shape operator in ``(x_g, y_g)``: ``dz_g/dt = [x_g, y_g] K a``
  for a contact velocity ``[x_g, y_g] a`` (positive where convex);
- ``Omega_g = c . (u_g_dot, v_g_dot)`` the rate at which ``x_g`` turns about ``z_g``.

With ``b = (-R_s w_y - v_x, R_s w_x - v_y)`` (the sphere centre's tangential velocity)::

    a          = (I + R_s K)^-1 b                (contact velocity on X, in (x_g, y_g))
    (u_g, v_g)' = M^-1 a
    (R_s u_s', R_s cos(u_s) v_s') = R_psi (a + (v_x, v_y))   (contact velocity on the sphere)
    psi'       = w_z - sin(u_s) v_s' + Omega_g
    pose: A' = [w_A]_x A,  w_A = (-w_x + (K a)_y, -w_y - (K a)_x, -w_z - Omega_g)

On a prism (straight skeleton, ``R`` independent of ``v``) ``M = diag(sqrt(S1), alpha)``,
``K = diag(k_nu, 0)``, ``c = 0``, and this is the paper's corrected Eq. 11-12 (tested).

The kinematics layer reaches the surface only through the
:class:`~rolling_env.surfaces.HasEmbeddingDerivatives` protocol (``embedding_derivatives``,
``alpha``, ``v_range``): it never imports :mod:`rolling_env.geometry`. Units: metres, radians,
seconds.
"""

from __future__ import annotations

import contextlib
import weakref
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import KinematicsError
from rolling_env.kinematics.compiled_surface import BACKENDS, N_TERMS
from rolling_env.kinematics.controllability import SingularityMap
from rolling_env.kinematics.controllability import singularity_map as controllability_map
from rolling_env.kinematics.validation import (
    POSE_DIM,
    STATE_DIM,
    validate_poses,
    validate_sphere_radius,
    validate_states,
    validate_surface,
)
from rolling_env.surfaces import ExactSurfaceLike, RangedExactSurfaceLike, SurfaceLike

FloatArray = NDArray[np.float64]

SINGULAR_EPS = 1e-12
"""``|det(I + R_s K)| <= SINGULAR_EPS`` or ``|cos u_s| <= SINGULAR_EPS`` yields NaN in the
right-hand sides (reported as :class:`~rolling_env.errors.SingularityError`)."""


class ContactGeometry(NamedTuple):
    """Exact local geometry of ``X`` at contact points (...).

    :ivar point: (..., 3) ``X`` (metres).
    :ivar frame: (..., 3, 3) rows ``x_g, y_g, z_g`` (world coordinates).
    :ivar metric: (..., 3) ``[m11, m12, m22]``: ``X_u = m11 x_g``,
        ``X_v = m12 x_g + m22 y_g`` (metres per radian).
    :ivar shape: (..., 3) ``[k_xx, k_xy, k_yy]``, the shape operator in ``(x_g, y_g)``
        (1/metres, positive where convex).
    :ivar connection: (..., 2) ``[c_u, c_v]``: ``x_g`` turns about ``z_g`` at
        ``c_u u_dot + c_v v_dot`` (dimensionless, per radian of chart motion).
    """

    point: FloatArray
    frame: FloatArray
    metric: FloatArray
    shape: FloatArray
    connection: FloatArray


class ExactSingularityMargin(NamedTuple):
    """Distance to the singularities of the exact model, each (...).

    :ivar curvature: ``min_i (1 + R_s k_i)`` over both principal curvatures (``<= 0``:
        the sphere cannot touch there from outside; 0 is the singular set ``D = 0``).
    :ivar chart: ``cos u_s`` (ones for poses).
    :ivar factors: (..., 2) ``1 + R_s k_1``, ``1 + R_s k_2`` (``k_1 <= k_2``).
    :ivar determinant: ``D = det(I + R_s K) = (1 + R_s k_1)(1 + R_s k_2)``.
    """

    curvature: FloatArray
    chart: FloatArray
    factors: FloatArray
    determinant: FloatArray


def validate_embedded_surface(surface: SurfaceLike) -> float:
    """Check that ``surface`` has ``embedding_derivatives`` (``HasEmbeddingDerivatives``).

    Returns alpha.

    :raises KinematicsError: no ``embedding_derivatives`` method or a bad ``alpha``.
    """
    if not callable(getattr(surface, "embedding_derivatives", None)):
        raise KinematicsError(
            "the exact model needs surface.embedding_derivatives(u, v) (a FourierSurface or "
            f"FittedSurface), got {type(surface).__name__}"
        )
    return validate_surface(surface)


def contact_geometry(surface: ExactSurfaceLike, u: ArrayLike, v: ArrayLike) -> ContactGeometry:
    """Frame, metric, shape operator and connection of ``X`` at ``(u, v)`` (see module doc).

    :param surface: an :class:`~rolling_env.surfaces.HasEmbeddingDerivatives`.
    :param u: polar angle(s) ``u_g`` (radians), broadcast with ``v``.
    :param v: skeleton parameter(s) ``v_g`` (radians).
    """
    jet = surface.embedding_derivatives(u, v)
    x_u, x_v = jet.x_u, jet.x_v
    m11 = np.linalg.norm(x_u, axis=-1)
    x_g = x_u / m11[..., None]
    z_g = np.cross(x_u, x_v)
    z_g /= np.linalg.norm(z_g, axis=-1, keepdims=True)
    y_g = np.cross(z_g, x_g)
    m12 = np.sum(x_v * x_g, axis=-1)
    m22 = np.sum(x_v * y_g, axis=-1)
    # Second fundamental form II = [[L, F], [F, N]] with the outward normal; the shape
    # operator in the orthonormal frame is K = -M^-T II M^-1 (positive where convex).
    ell = np.sum(jet.x_uu * z_g, axis=-1)
    eff = np.sum(jet.x_uv * z_g, axis=-1)
    enn = np.sum(jet.x_vv * z_g, axis=-1)
    p11, p12, p22 = 1.0 / m11, -m12 / (m11 * m22), 1.0 / m22  # M^-1 = [[p11, p12], [0, p22]]
    k_xx = -ell * p11 * p11
    k_xy = -p11 * (ell * p12 + eff * p22)
    k_yy = -(ell * p12 * p12 + 2.0 * eff * p12 * p22 + enn * p22 * p22)
    # d x_g / dq_i = (X_ui - x_g (x_g . X_ui)) / m11, so y_g . d x_g = (y_g . X_ui) dq_i / m11.
    c_u = np.sum(y_g * jet.x_uu, axis=-1) / m11
    c_v = np.sum(y_g * jet.x_uv, axis=-1) / m11
    return ContactGeometry(
        point=jet.x,
        frame=np.stack([x_g, y_g, z_g], axis=-2),
        metric=np.stack([m11, m12, m22], axis=-1),
        shape=np.stack([k_xx, k_xy, k_yy], axis=-1),
        connection=np.stack([c_u, c_v], axis=-1),
    )


def principal_curvatures(surface: SurfaceLike, u: ArrayLike, v: ArrayLike) -> FloatArray:
    """Principal curvatures ``(k_1, k_2)``, ``k_1 <= k_2``, of ``X`` at ``(u, v)``, (..., 2).

    1/metres, positive where convex (outward normal).
    """
    validate_embedded_surface(surface)
    # cast: validate_embedded_surface checked embedding_derivatives at runtime (the model
    # seam passes a plain SurfaceLike); a protocol cannot express that check.
    return _eigenvalues(contact_geometry(cast(ExactSurfaceLike, surface), u, v).shape)


def _eigenvalues(shape: FloatArray) -> FloatArray:
    k_xx, k_xy, k_yy = shape[..., 0], shape[..., 1], shape[..., 2]
    mean = 0.5 * (k_xx + k_yy)
    radius = np.hypot(0.5 * (k_xx - k_yy), k_xy)
    return np.stack([mean - radius, mean + radius], axis=-1)


def contact_terms(
    surface: SurfaceLike, u: ArrayLike, v: ArrayLike, sphere_radius: float
) -> FloatArray:
    """The exact model's columns of the tracked stepper's contact terms, (..., 10).

    ``[R_s k_1, R_s k_2, m11, m12, m22, k_xx, k_xy, k_yy, c_u, c_v]``: the principal
    curvatures in sphere units (:func:`principal_curvatures`) and the
    :class:`ContactGeometry` metric, shape operator and connection, the layout of
    ``compiled_surface`` from ``TERM_MARGIN`` on (the numpy reference of the kernels'
    ``contact_terms``).
    """
    validate_embedded_surface(surface)
    geometry = contact_geometry(cast(ExactSurfaceLike, surface), u, v)
    rs = float(sphere_radius)
    return np.concatenate(
        [rs * _eigenvalues(geometry.shape), geometry.metric, geometry.shape, geometry.connection],
        axis=-1,
    )


class _Rates(NamedTuple):
    """Contact rates at a batch of contacts (all (...))."""

    u_dot: FloatArray
    v_dot: FloatArray
    a_x: FloatArray  # contact velocity on X in (x_g, y_g), m/s
    a_y: FloatArray
    b_x: FloatArray  # sphere centre's tangential velocity, m/s
    b_y: FloatArray
    spin: FloatArray  # Omega_g, rad/s


def _contact_rates(
    geometry: ContactGeometry, omega: FloatArray, slip: FloatArray | None, rs: float
) -> _Rates:
    w_x, w_y = omega[..., 0], omega[..., 1]
    v_x = 0.0 if slip is None else slip[..., 0]
    v_y = 0.0 if slip is None else slip[..., 1]
    b_x = -rs * w_y - v_x
    b_y = rs * w_x - v_y
    k_xx, k_xy, k_yy = np.moveaxis(geometry.shape, -1, 0)
    a11, a12, a22 = 1.0 + rs * k_xx, rs * k_xy, 1.0 + rs * k_yy
    det = a11 * a22 - a12 * a12
    det = np.where(np.abs(det) <= SINGULAR_EPS, np.nan, det)  # D = 0: flag, not 1e16
    a_x = (a22 * b_x - a12 * b_y) / det
    a_y = (a11 * b_y - a12 * b_x) / det
    m11, m12, m22 = np.moveaxis(geometry.metric, -1, 0)
    v_dot = a_y / m22
    u_dot = (a_x - m12 * v_dot) / m11
    spin = geometry.connection[..., 0] * u_dot + geometry.connection[..., 1] * v_dot
    return _Rates(u_dot, v_dot, a_x, a_y, b_x, b_y, spin)


def _chart_rates(
    x: FloatArray, omega: FloatArray, slip: FloatArray | None, surface: ExactSurfaceLike, rs: float
) -> FloatArray:
    """Unchecked numpy chart right-hand side (NaN at singularities)."""
    geometry = contact_geometry(surface, x[..., 0], x[..., 1])
    rates = _contact_rates(geometry, omega, slip, rs)
    u_s, psi = x[..., 2], x[..., 4]
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)
    cos_us = np.cos(u_s)
    cos_us = np.where(np.abs(cos_us) <= SINGULAR_EPS, np.nan, cos_us)
    # Contact velocity on the sphere (a + slip), in the sphere's Gauss frame via R_psi.
    s_x = rates.a_x + (0.0 if slip is None else slip[..., 0])
    s_y = rates.a_y + (0.0 if slip is None else slip[..., 1])
    sigma_u = cos_psi * s_x - sin_psi * s_y
    sigma_v = -sin_psi * s_x - cos_psi * s_y
    v_s_dot = sigma_v / (rs * cos_us)
    batch = np.broadcast_shapes(x.shape[:-1], omega.shape[:-1], rates.u_dot.shape)
    out = np.empty((*batch, STATE_DIM))
    out[..., 0] = rates.u_dot
    out[..., 1] = rates.v_dot
    out[..., 2] = sigma_u / rs
    out[..., 3] = v_s_dot
    out[..., 4] = omega[..., 2] - np.sin(u_s) * v_s_dot + rates.spin
    return out


def _pose_rates(
    x: FloatArray, omega: FloatArray, slip: FloatArray | None, surface: ExactSurfaceLike, rs: float
) -> FloatArray:
    """Unchecked numpy pose right-hand side (NaN at singularities)."""
    geometry = contact_geometry(surface, x[..., 0], x[..., 1])
    rates = _contact_rates(geometry, omega, slip, rs)
    # K a = ((I + R_s K) a - a) / R_s = (b - a) / R_s: the normal's rate along the path.
    ka_x = (rates.b_x - rates.a_x) / rs
    ka_y = (rates.b_y - rates.a_y) / rs
    w_ax = -omega[..., 0] + ka_y
    w_ay = -omega[..., 1] - ka_x
    w_az = -omega[..., 2] - rates.spin
    q_w, q_x, q_y, q_z = x[..., 2], x[..., 3], x[..., 4], x[..., 5]
    batch = np.broadcast_shapes(x.shape[:-1], omega.shape[:-1], rates.u_dot.shape)
    out = np.empty((*batch, POSE_DIM))
    out[..., 0] = rates.u_dot
    out[..., 1] = rates.v_dot
    # q_dot = (1/2) (0, w_A) * q (Hamilton product; A_dot = [w_A]_x A).
    out[..., 2] = -0.5 * (w_ax * q_x + w_ay * q_y + w_az * q_z)
    out[..., 3] = 0.5 * (w_ax * q_w + w_ay * q_z - w_az * q_y)
    out[..., 4] = 0.5 * (w_ay * q_w + w_az * q_x - w_ax * q_z)
    out[..., 5] = 0.5 * (w_az * q_w + w_ax * q_y - w_ay * q_x)
    return out


def numpy_rhs(
    x: FloatArray,
    omega: FloatArray,
    slip: FloatArray | None,
    surface: SurfaceLike,
    sphere_radius: float,
    pose: bool,
) -> FloatArray:
    """The exact model's right-hand side at the model seam
    (:data:`~rolling_env.kinematics.models.NumpyRhs`): unchecked, NaN where singular."""
    validate_embedded_surface(surface)
    rates = _pose_rates if pose else _chart_rates
    with np.errstate(divide="ignore", invalid="ignore"):
        # cast: checked by validate_embedded_surface above (the seam's type is SurfaceLike).
        return rates(x, omega, slip, cast(ExactSurfaceLike, surface), sphere_radius)


class _Compiled:
    """The compiled tables of one surface and its packed arrays per ``(R_s, dt)``."""

    __slots__ = ("packed", "tables")

    def __init__(self, tables: tuple[FloatArray, ...]) -> None:
        self.tables = tables
        self.packed: dict[tuple[float, float], FloatArray] = {}

    def pack(self, surface: SurfaceLike, rs: float, dt: float) -> FloatArray:
        packed = self.packed.get((rs, dt))
        if packed is None:
            from rolling_env.kinematics import exact_kernels

            if len(self.packed) >= 32:  # many (R_s, dt) pairs: bound the memory
                self.packed.clear()
            v_range = getattr(surface, "v_range", (-np.inf, np.inf))
            packed = exact_kernels.pack_exact_surface(
                self.tables, float(surface.alpha), rs, dt, v_range
            )
            self.packed[(rs, dt)] = packed
        return packed


_COMPILED: weakref.WeakKeyDictionary[Any, _Compiled | None] = weakref.WeakKeyDictionary()


def _compiled(surface: SurfaceLike, backend: str) -> _Compiled | None:
    """Compiled tables of ``surface`` for ``backend``, or None for the numpy path.

    Surfaces are treated as immutable: their tables are copied on first use.
    """
    if backend not in BACKENDS:
        raise KinematicsError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return None
    from rolling_env.kinematics import exact_kernels

    try:
        compiled = _COMPILED[surface]
    except (KeyError, TypeError):
        tables = exact_kernels.exact_tables(surface)
        compiled = None if tables is None else _Compiled(tables)
        with contextlib.suppress(TypeError):  # not weak-referenceable: no caching
            _COMPILED[surface] = compiled
    if compiled is None and backend == "compiled":
        raise KinematicsError(
            f"backend='compiled' needs a FourierSurface/FittedSurface, got {type(surface).__name__}"
        )
    return compiled


def compiled_tables(surface: SurfaceLike) -> _Compiled | None:
    """The compiled tables of ``surface`` (cached), or None if the kernels cannot evaluate it
    (only FourierSurface/FittedSurface with their stock radius and embedding)."""
    return _compiled(surface, "auto")


def state_derivative(
    states: ArrayLike,
    omega: ArrayLike,
    surface: ExactSurfaceLike,
    sphere_radius: float,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """``x_dot`` of chart states ``[u_g, v_g, u_s, v_s, psi]`` under the exact model, (..., 5).

    :param states: (..., 5) chart states (radians).
    :param omega: (..., 3) ``(w_x, w_y, w_z)``, the object's angular velocity relative to the
        sphere in ``(x_g, y_g, z_g)`` (rad/s).
    :param surface: a ``HasEmbeddingDerivatives`` (FourierSurface, FittedSurface).
    :param sphere_radius: ``R_s`` (metres, > 0).
    :param slip: None or (..., 2) ``(v_x, v_y)``: velocity of the object's contact point
        relative to the sphere's, in ``(x_g, y_g)`` (m/s).
    :param check_range: raise ContactRangeError for ``v_g`` outside ``surface.v_range``.
    :param backend: ``"auto"`` (compiled for FourierSurface/FittedSurface), ``"compiled"`` or
        ``"numpy"`` (the reference implementation).
    :return: (broadcast batch, 5) rad/s.
    :raises KinematicsError: bad input; :class:`SingularityError` at ``D = 0`` or a pole.
    """
    return _fixed_step("state_derivative", surface)(
        states, omega, surface, sphere_radius, slip, check_range=check_range, backend=backend,
        model="exact",
    )  # fmt: skip


def pose_derivative(
    poses: ArrayLike,
    omega: ArrayLike,
    surface: ExactSurfaceLike,
    sphere_radius: float,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """Time derivative of poses ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (..., 6), exact model.

    ``q`` is the unit quaternion of ``A`` (sphere body -> ``(x_g, y_g, z_g)`` coordinates);
    ``A_dot = [w_A]_x A`` with ``w_A`` the sphere's angular velocity minus the contact
    frame's, ``(-w_x + (K a)_y, -w_y - (K a)_x, -w_z - Omega_g)``, in the contact frame.
    Arguments as :func:`state_derivative`; no pole singularity. The quaternion need not
    have unit norm: the rate is linear in ``q`` and keeps its norm, so an adaptive
    integrator can use this right-hand side directly (normalise when reading ``A``).
    """
    return _fixed_step("pose_derivative", surface)(
        poses, omega, surface, sphere_radius, slip, check_range=check_range, backend=backend,
        model="exact",
    )  # fmt: skip


def _fixed_step(name: str, surface: SurfaceLike) -> Any:
    """``fixed_step.<name>`` (the one checked implementation; imported here to avoid the
    import cycle models -> exact -> fixed_step -> models) after the exact model's own
    surface check (its message names ``embedding_derivatives``)."""
    validate_embedded_surface(surface)
    from rolling_env.kinematics import fixed_step

    return getattr(fixed_step, name)


def rk4_step(
    states: ArrayLike,
    omega: ArrayLike,
    surface: ExactSurfaceLike,
    sphere_radius: float,
    dt: float,
    substeps: int = 1,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """Classical RK4 of chart states over ``dt`` (s) in ``substeps`` steps, inputs held.

    Shapes as :func:`state_derivative`; returns the new states (..., 5). Compiled for
    FourierSurface/FittedSurface (``backend="auto"``), numpy otherwise:
    :func:`rolling_env.kinematics.rk4_step` with ``model="exact"``.
    """
    return _fixed_step("rk4_step", surface)(
        states, omega, surface, sphere_radius, dt, substeps, slip, check_range=check_range,
        backend=backend, model="exact",
    )  # fmt: skip


def rk4_step_pose(
    poses: ArrayLike,
    omega: ArrayLike,
    surface: ExactSurfaceLike,
    sphere_radius: float,
    dt: float,
    substeps: int = 1,
    slip: ArrayLike | None = None,
    *,
    check_range: bool = True,
    backend: str = "auto",
) -> FloatArray:
    """RK4 of poses (..., 6); the quaternion is renormalised after every substep
    (:func:`rolling_env.kinematics.rk4_step_pose` with ``model="exact"``)."""
    return _fixed_step("rk4_step_pose", surface)(
        poses, omega, surface, sphere_radius, dt, substeps, slip, check_range=check_range,
        backend=backend, model="exact",
    )  # fmt: skip


class ExactPoseRK4:
    """Exact-model pose RK4 bound to one ``(surface, R_s, dt, substeps)``, for hot loops.

    Validates the configuration once; :meth:`step_batch` then steps preallocated float64
    arrays with no per-call checks (shapes and finiteness are the caller's contract; ``v_g``
    is not checked against ``v_range``), through the compiled kernel where the surface has
    tables and the numpy reference otherwise: a thin adapter of
    :class:`~rolling_env.kinematics.PoseRK4` with ``model="exact"`` (its tracked step).

    :param surface: an :class:`~rolling_env.surfaces.HasEmbeddingDerivatives`.
    :param sphere_radius: ``R_s`` (metres, > 0).
    :param dt: step length (s, > 0); ``substeps`` RK4 steps of ``dt / substeps``.
    :param backend: ``"auto"``, ``"compiled"`` or ``"numpy"``.
    """

    def __init__(
        self, surface: ExactSurfaceLike, sphere_radius: float, dt: float, substeps: int = 1,
        backend: str = "auto",
    ) -> None:  # fmt: skip
        validate_embedded_surface(surface)
        from rolling_env.kinematics.pose_stepper import PoseRK4

        self._stepper = PoseRK4(surface, sphere_radius, dt, substeps, backend, model="exact")
        self.surface = surface
        self.sphere_radius = self._stepper.sphere_radius
        self.dt, self.substeps = self._stepper.dt, self._stepper.substeps

    @property
    def compiled(self) -> bool:
        """Whether steps run through the compiled (numba) kernel."""
        return self._stepper.compiled

    def step_batch(
        self,
        poses: FloatArray,
        omega: FloatArray,
        slip: FloatArray,
        out: FloatArray,
        failed: NDArray[np.bool_],
    ) -> int:
        """Advance poses (B, 6) with omega (B|1, 3) and slip (B|1, 2) into ``out`` (B, 6).

        ``out`` may be ``poses``; ``out[:, 0]`` is ``u_g`` wrapped to [-pi, pi). A row whose
        step met a singularity (``D = 0``) keeps its pose and gets ``failed[i] = True`` (the
        others False). Returns the number of failed rows.
        """
        terms = np.empty((poses.shape[0], N_TERMS))
        self._stepper.contact_terms(poses, terms)
        omega = np.broadcast_to(omega, (poses.shape[0], 3))
        return self._stepper.step_tracked(poses, omega, slip, terms, out, failed)


def singularity_margin(
    states_or_poses: ArrayLike, surface: ExactSurfaceLike, sphere_radius: float
) -> ExactSingularityMargin:
    """Exact singularity quantities at chart states (..., 5) or poses (..., 6).

    ``D = det(I + R_s K) = (1 + R_s k_1)(1 + R_s k_2)`` is the determinant the contact
    velocity is divided by (the paper's ``D / S1^(3/2) = 1 + R_s k_nu`` on a prism, where
    ``k_2 = 0``); ``curvature = min_i (1 + R_s k_i)``. ``chart = cos u_s`` (ones for poses).
    """
    rs = validate_sphere_radius(sphere_radius)
    validate_embedded_surface(surface)
    x = np.asarray(states_or_poses, dtype=np.float64)
    if x.ndim and x.shape[-1] == POSE_DIM:
        x = validate_poses(x)
        chart = np.ones(x.shape[:-1])
    else:
        x = validate_states(x)
        chart = np.cos(x[..., 2])
    factors = 1.0 + rs * principal_curvatures(surface, x[..., 0], x[..., 1])
    return ExactSingularityMargin(
        curvature=factors[..., 0],
        chart=chart,
        factors=factors,
        determinant=factors[..., 0] * factors[..., 1],
    )


def singularity_map(
    surface: RangedExactSurfaceLike,
    sphere_radius: float,
    n_u: int = 181,
    n_v: int = 91,
    tol: float = 0.0,
) -> SingularityMap:
    """Map the exact singular set ``min_i (1 + R_s k_i) = 0`` over a grid of ``X``.

    ``u`` in [-pi, pi] (``n_u`` points) and ``surface.v_range`` (``n_v``); the result's
    ``curvature_margin`` is ``1 + R_s k_1`` and ``critical_sphere_radius`` the largest safe
    ``R_s`` on the grid, ``min 1/|k_1|`` over the points with ``k_1 < 0`` (concave in some
    direction; inf on a convex surface).
    """
    validate_embedded_surface(surface)
    return controllability_map(surface, sphere_radius, n_u, n_v, tol, model="exact")


def det_q(states: ArrayLike, surface: ExactSurfaceLike, sphere_radius: float) -> FloatArray:
    """``det [g1, g2, g3, [g1, g3], [g2, g3]]`` of the exact model at chart states, (...).

    ``Q`` is block triangular as in the paper's Eq. 13 (``psi`` enters only through
    ``R_psi``): ``det Q = -R_s^2 / (cos(u_s) det(M) D^2)`` with ``det M = m11 m22`` the
    area element of the chart and ``D = det(I + R_s K)``. On a prism ``det M = sqrt(S1)
    alpha``, which gives the corrected Eq. 13. Full rank wherever ``D != 0``, ``cos u_s != 0``.
    """
    rs = validate_sphere_radius(sphere_radius)
    validate_embedded_surface(surface)
    x = validate_states(states)
    geometry = contact_geometry(surface, x[..., 0], x[..., 1])
    factors = 1.0 + rs * _eigenvalues(geometry.shape)
    d = factors[..., 0] * factors[..., 1]
    area = geometry.metric[..., 0] * geometry.metric[..., 2]
    return -(rs**2) / (np.cos(x[..., 2]) * area * d**2)
