"""Controllability and singularities of the spin-rolling kinematics (paper Eq. 12-13).

``Q(x) = [g1, g2, g3, [g1, g3], [g2, g3]]`` with the Lie bracket
``[f, g] = (dg/dx) f - (df/dx) g``; since ``g3 = e_psi`` is constant,
``[g_i, g3] = -d g_i / d psi``. Its determinant (corrected Eq. 13) is

    det Q = -R_s^2 S1^(5/2) / (alpha cos(u_s) D^2),   D = R_s S2 + S1^(3/2)

(the printed numerator ``R_s S1^2`` is wrong), so Q has full rank 5 wherever ``D != 0`` and
``cos u_s != 0``. ``D = 0`` where a concave section's curvature radius equals ``R_s``
(``k_nu = -1/R_s``); ``cos u_s = 0`` are the poles of the sphere chart, an artefact of Eq. 6
that the quaternion pose of :mod:`rolling_env.kinematics.orientation` removes.

Every function takes ``model=`` (a name of :data:`~rolling_env.kinematics.models.MODELS` or
a :class:`~rolling_env.kinematics.models.RollingModel`) and analyses that model's
kinematics: for ``"paper"`` the formulas above; for ``"exact"`` the exact model's
``D = det(I + R_s K) = (1 + R_s k_1)(1 + R_s k_2)`` over both principal curvatures of the
fitted surface (curvature margin ``min_i (1 + R_s k_i)``, :mod:`rolling_env.kinematics.exact`),
with ``det Q = -R_s^2 / (cos(u_s) det(M) D^2)``. On a prism the two coincide where
``k_nu <= 0`` (the exact margin is ``min(1 + R_s k_nu, 1)``), so they find the same
singular set there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import KinematicsError
from rolling_env.kinematics.fields import radius_terms, shape_terms, vector_fields
from rolling_env.kinematics.validation import (
    validate_sphere_radius,
    validate_states,
    validate_surface,
)
from rolling_env.surfaces import SurfaceLike

if TYPE_CHECKING:
    from rolling_env.kinematics.models import RollingModel

FloatArray = NDArray[np.float64]


def _model(model: str | RollingModel) -> RollingModel:
    # models imports the exact model, which imports this module: look it up at call time
    from rolling_env.kinematics.models import get_model

    return get_model(model)


def curvature_margin(
    surface: SurfaceLike,
    u: ArrayLike,
    v: ArrayLike,
    sphere_radius: float,
    model: str | RollingModel = "paper",
) -> FloatArray:
    """The model's curvature margin ``1 + R_s k`` at contacts ``(u, v)`` (broadcast), (...).

    ``"paper"``: ``D / S1^(3/2) = 1 + R_s k_nu`` (the section's curvature; 0 at a degenerate
    section point ``R = R_u = 0``). Models with their own margin (``RollingModel.numpy_margin``,
    ``"exact"``): ``1 + R_s k_1`` with ``k_1`` the smaller principal curvature of the
    fitted surface, so ``D = det(I + R_s K) = 0`` where it vanishes. Dimensionless; 0 is the
    singular set, < 0 where a concave region is tighter than the sphere. Unvalidated
    (callers check their arguments).
    """
    rolling = _model(model)
    if rolling.numpy_margin is not None:
        k_min = rolling.numpy_margin(
            surface, np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64),
            sphere_radius,
        )  # fmt: skip
        return np.asarray(1.0 + k_min, dtype=np.float64)
    s1, _, d = shape_terms(*radius_terms(surface, u, v), sphere_radius)
    s32 = s1 * np.sqrt(s1)
    # a degenerate section point (R = R_u = 0, e.g. an extrapolated tip) counts as singular
    return np.divide(d, s32, out=np.zeros_like(s32), where=s32 > 0.0)


class SingularityMargin(NamedTuple):
    """Distances to the two singularities, each of the batch shape (...).

    :ivar curvature: the model's :func:`curvature_margin` (dimensionless); paper model:
        ``D / S1^(3/2) = 1 + R_s k_nu``, 1 on a flat section, > 1 where convex; exact model:
        ``min_i (1 + R_s k_i)``. 0 at the ``D = 0`` singularity, < 0 where a concave region
        is tighter than the sphere (the sphere cannot touch it from outside there).
    :ivar chart: ``cos u_s``: 0 at the sphere-chart poles.
    """

    curvature: FloatArray
    chart: FloatArray


def singularity_margin(
    states: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    model: str | RollingModel = "paper",
) -> SingularityMargin:
    """Margins to ``D = 0`` and ``cos u_s = 0`` for chart states (..., 5), for ``model``.

    Poses (..., 6) are accepted too; their ``chart`` margin is then all ones (no pole).
    """
    rs = validate_sphere_radius(sphere_radius)
    validate_surface(surface)
    x = np.asarray(states, dtype=np.float64)
    if x.ndim and x.shape[-1] == 6:
        chart = np.ones(x.shape[:-1])
    else:
        x = validate_states(x, surface, check_range=False)
        chart = np.cos(x[..., 2])
    curvature = curvature_margin(surface, x[..., 0], x[..., 1], rs, model)
    return SingularityMargin(curvature=curvature, chart=chart)


def singularity_flags(
    states: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    tol: float = 1e-3,
    model: str | RollingModel = "paper",
) -> NDArray[np.bool_]:
    """(..., 2) booleans ``[near D = 0 or beyond, near a sphere pole]``.

    The first flag is set where the model's curvature margin is <= ``tol`` (including the
    region where it is negative), the second where ``|cos u_s| <= tol``.
    """
    margin = singularity_margin(states, surface, sphere_radius, model)
    return np.stack([margin.curvature <= tol, np.abs(margin.chart) <= tol], axis=-1)


def det_q(
    states: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    model: str | RollingModel = "paper",
) -> FloatArray:
    """Closed-form ``det Q`` for chart states (..., 5): the corrected Eq. 13 for
    ``"paper"``, :func:`rolling_env.kinematics.exact.det_q` for ``"exact"``."""
    name = _model(model).name
    if name == "exact":
        from rolling_env.kinematics import exact

        return exact.det_q(states, surface, sphere_radius)  # type: ignore[arg-type]
    if name != "paper":
        raise KinematicsError(
            f"det_q has closed forms for the 'paper' and 'exact' models, got {name!r}; use "
            "np.linalg.det(lie_bracket_matrix(..., model=...))"
        )
    rs = validate_sphere_radius(sphere_radius)
    alpha = validate_surface(surface)
    x = validate_states(states, surface, check_range=False)
    s1, _, d = shape_terms(*radius_terms(surface, x[..., 0], x[..., 1]), rs)
    return -(rs**2) * s1**2.5 / (alpha * np.cos(x[..., 2]) * d**2)


def det_q_printed(states: ArrayLike, surface: SurfaceLike, sphere_radius: float) -> FloatArray:
    """The paper's printed Eq. 13, ``-R_s S1^2 / (alpha cos u_s D^2)``; kept to show the erratum."""
    rs = validate_sphere_radius(sphere_radius)
    alpha = validate_surface(surface)
    x = validate_states(states, surface, check_range=False)
    s1, _, d = shape_terms(*radius_terms(surface, x[..., 0], x[..., 1]), rs)
    return -rs * s1**2 / (alpha * np.cos(x[..., 2]) * d**2)


def model_vector_fields(
    states: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    model: str | RollingModel = "paper",
) -> FloatArray:
    """The input vector fields ``g1, g2, g3`` of ``model`` at chart states, (..., 5, 3).

    Column ``i`` is ``x_dot`` for ``omega = e_i`` and zero slip (the pure-rolling kinematics
    are linear in ``omega``): :func:`~rolling_env.kinematics.fields.vector_fields` for the
    paper model, the exact model's right-hand side for ``"exact"``. NaN where singular.
    """
    rolling = _model(model)
    x = np.asarray(states, dtype=np.float64)
    if rolling.name == "paper":
        return vector_fields(x, surface, sphere_radius)
    # one call for the three unit inputs (the geometry is evaluated once per batch)
    units = np.broadcast_to(np.eye(3).reshape(3, *([1] * (x.ndim - 1)), 3), (3, *x.shape[:-1], 3))
    columns = rolling.numpy_rhs(
        np.broadcast_to(x, (3, *x.shape)), np.ascontiguousarray(units), None, surface,
        sphere_radius, False,
    )  # fmt: skip
    return np.moveaxis(columns, 0, -1)


def lie_bracket_matrix(
    states: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    step: float = 1e-6,
    model: str | RollingModel = "paper",
) -> FloatArray:
    """Numerical ``Q = [g1, g2, g3, [g1, g3], [g2, g3]]`` (..., 5, 5) of ``model``, brackets
    by central differences of the vector fields along each other (no use of ``g3``'s
    special form, nor of the closed-form :func:`det_q`).
    """
    rs = validate_sphere_radius(sphere_radius)
    validate_surface(surface)
    x = validate_states(states, surface, check_range=False)
    fields = model_vector_fields(x, surface, rs, model)  # (..., 5, 3)

    def directional(field_index: int, direction: FloatArray) -> FloatArray:
        """d g_field / dx . direction by central differences."""
        plus = model_vector_fields(x + step * direction, surface, rs, model)[..., field_index]
        minus = model_vector_fields(x - step * direction, surface, rs, model)[..., field_index]
        return (plus - minus) / (2.0 * step)

    g1, g2, g3 = fields[..., 0], fields[..., 1], fields[..., 2]
    bracket_13 = directional(2, g1) - directional(0, g3)
    bracket_23 = directional(2, g2) - directional(1, g3)
    return np.stack([g1, g2, g3, bracket_13, bracket_23], axis=-1)


def lie_bracket_rank(
    states: ArrayLike,
    surface: SurfaceLike,
    sphere_radius: float,
    rtol: float = 1e-8,
    model: str | RollingModel = "paper",
) -> NDArray[np.int64]:
    """Numerical rank of the distribution ``Q`` of ``model`` at each state (...); 5 means
    controllable.

    Singular values below ``rtol`` times the largest are counted as zero.
    """
    q = lie_bracket_matrix(states, surface, sphere_radius, model=model)
    sigma = np.linalg.svd(q, compute_uv=False)
    return np.sum(sigma > rtol * sigma[..., :1], axis=-1)


@dataclass(frozen=True)
class SingularityMap:
    """Where the model is singular on a (u, v) grid of the surface, for one ``R_s``.

    :ivar u: (Nu,) polar angles (rad). :ivar v: (Nv,) skeleton parameters (rad).
    :ivar curvature_margin: (Nv, Nu) the model's :func:`curvature_margin` (paper:
        ``D / S1^(3/2) = 1 + R_s k_nu``; exact: ``1 + R_s k_1``).
    :ivar singular: (Nv, Nu) True where the margin is <= ``tol`` (``D = 0`` or beyond).
    :ivar crossings: (Nv, Nu) True where the margin changes sign to the next grid point in u
        or v: the ``D = 0`` curve itself.
    :ivar sphere_radius: ``R_s`` (m). The sphere-chart poles ``cos u_s = 0`` are a state
        property (not a surface one): see :func:`singularity_margin`.
    """

    u: FloatArray
    v: FloatArray
    curvature_margin: FloatArray
    singular: NDArray[np.bool_]
    crossings: NDArray[np.bool_]
    sphere_radius: float

    @property
    def singular_fraction(self) -> float:
        """Fraction of grid points at or beyond ``D = 0``."""
        return float(np.mean(self.singular))

    @property
    def critical_sphere_radius(self) -> float:
        """Largest ``R_s`` for which the grid is free of ``D = 0``: ``min 1/|k_nu|`` over the
        concave points (inf on a convex surface)."""
        kappa = (self.curvature_margin - 1.0) / self.sphere_radius
        concave = kappa < 0
        return float(np.min(-1.0 / kappa[concave])) if np.any(concave) else float("inf")


def singularity_map(
    surface: SurfaceLike,
    sphere_radius: float,
    n_u: int = 181,
    n_v: int = 91,
    tol: float = 0.0,
    model: str | RollingModel = "paper",
) -> SingularityMap:
    """Map ``model``'s ``D = 0`` over an ``n_v x n_u`` grid of ``u in [-pi, pi]`` and
    ``surface.v_range``."""
    rs = validate_sphere_radius(sphere_radius)
    validate_surface(surface)
    v_min, v_max = getattr(surface, "v_range", (0.0, np.pi))
    u = np.linspace(-np.pi, np.pi, int(n_u))
    v = np.linspace(v_min, v_max, int(n_v))
    margin = curvature_margin(surface, u[None, :], v[:, None], rs, model)
    return map_margin(u, v, np.broadcast_to(margin, (v.size, u.size)), rs, tol)


def map_margin(
    u: FloatArray, v: FloatArray, margin: FloatArray, sphere_radius: float, tol: float
) -> SingularityMap:
    """A :class:`SingularityMap` from a curvature margin ``1 + R_s k`` (Nv, Nu) on a grid."""
    rs = sphere_radius
    sign = np.sign(margin)
    crossings = np.zeros(margin.shape, dtype=bool)
    crossings[:, :-1] |= sign[:, :-1] != sign[:, 1:]
    crossings[:-1, :] |= sign[:-1, :] != sign[1:, :]
    return SingularityMap(u, v, margin, margin <= tol, crossings, rs)
