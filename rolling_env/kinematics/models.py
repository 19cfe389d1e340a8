"""Rolling models: the replaceable right-hand side of the kinematics (one seam).

A :class:`RollingModel` bundles what the integrators need from a model of the contact
kinematics over the chart state ``[u_g, v_g, u_s, v_s, psi]`` (or the quaternion pose
``[u_g, v_g, q]``) with inputs ``omega = (w_x, w_y, w_z)`` and optional ``slip = (v_x,
v_y)``:

- ``numpy_rhs``: the readable numpy right-hand side (the reference path, any surface);
- ``compiled``: optional :class:`CompiledModel` kernels over coefficient tables (the fast
  path), with the signatures of :mod:`rolling_env.kinematics.paper_rhs` and
  :mod:`rolling_env.kinematics.paper_rk4`.

Every integrator (:func:`~rolling_env.kinematics.rk4_step`,
:class:`~rolling_env.kinematics.PoseRK4`, :func:`~rolling_env.kinematics.integrate_adaptive`,
...) and the env engine take ``model=`` (a name of :data:`MODELS` or a
:class:`RollingModel`); ``"paper"``, the paper's local model (corrected Eq. 11-13), is the
kinematics default; ``"exact"`` is the exact rolling on the fitted 3-D surface
(:mod:`rolling_env.kinematics.exact`), the default of the v1 env ids. A new model is one
:func:`register_model` call; see docs/architecture.md, "Seams".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import KinematicsError
from rolling_env.kinematics import compiled_surface, fields, paper_rhs, paper_rk4
from rolling_env.kinematics.compiled_surface import SurfaceData
from rolling_env.surfaces import SurfaceLike

FloatArray = NDArray[np.float64]
NumpyRhs = Callable[
    [FloatArray, FloatArray, "FloatArray | None", SurfaceLike, float, bool], FloatArray
]
"""``(x, omega, slip or None, surface, R_s, pose) -> x_dot``; ``pose`` selects the
(..., 6) pose form instead of the (..., 5) chart form. NaN where singular."""


def _pack_radius_tables(
    surface: SurfaceLike, data: SurfaceData, sphere_radius: float, dt: float
) -> FloatArray:
    """The paper kernels' packed surface (:func:`compiled_surface.pack_surface`)."""
    return data.kernel_params(sphere_radius, dt)


def _has_radius_tables(surface: SurfaceLike, data: SurfaceData) -> bool:
    return data.has_tables


@dataclass(frozen=True)
class CompiledModel:
    """The compiled kernels of a model (numba dispatchers; signatures as the paper's)."""

    chart_rhs_batch: Any
    pose_rhs_batch: Any
    chart_rk4: Any
    pose_rk4: Any
    chart_rk4_one: Any
    pose_rk4_one: Any
    pose_rk4_tracked: Any
    """Unchecked, blocked pose RK4 carrying the contact terms (the envs' stepper)."""
    contact_terms: Any = compiled_surface.contact_terms
    """``(poses (B, 6), packed, out (B, N_TERMS))``: the terms the tracked stepper carries."""
    pack: Callable[[SurfaceLike, SurfaceData, float, float], FloatArray] = _pack_radius_tables
    """``(surface, surface_data(surface), R_s, dt) -> packed surface`` for these kernels
    (default: the radius coefficient tables, :func:`compiled_surface.pack_surface`)."""
    supports: Callable[[SurfaceLike, SurfaceData], bool] = _has_radius_tables
    """Whether these kernels can evaluate ``surface`` (else the numpy path)."""
    exact_margin: bool = False
    """Whether ``contact_terms`` fills ``TERM_MARGIN`` (the envs then use it)."""
    error_controlled: Callable[[], Any] | None = None
    """``() -> module`` with the error-controlled tracked step (``pose_dopri_rows``,
    ``control_array``; :mod:`~rolling_env.kinematics.exact_adaptive`), imported (and
    compiled) only when asked for; None: fixed RK4 substeps only."""


@dataclass(frozen=True)
class RollingModel:
    """A rolling-contact model.

    :param name: registry key (``model=`` argument).
    :param summary: one line for docs and error messages.
    :param numpy_rhs: the numpy right-hand side (see :data:`NumpyRhs`).
    :param compiled: compiled kernels, or None (then only ``backend="numpy"`` works).
    :param numpy_margin: the model's own singularity margin (see the attribute), or None.
    """

    name: str
    summary: str
    numpy_rhs: NumpyRhs
    compiled: CompiledModel | None = None
    numpy_margin: Callable[[SurfaceLike, FloatArray, FloatArray, float], FloatArray] | None = None
    """``(surface, u, v, R_s) -> R_s k_min`` (the ``TERM_MARGIN`` column) for models whose
    singularity margin is not the paper's; None for the paper model."""
    numpy_terms: Callable[[SurfaceLike, FloatArray, FloatArray, float], FloatArray] | None = None
    """``(surface, u, v, R_s) -> (..., N_TERMS - TERM_MARGIN)``: the contact-term columns
    from ``TERM_MARGIN`` on (numpy path of the tracked stepper), for models that fill
    them; None for the paper model."""


def _paper_numpy_rhs(
    x: FloatArray,
    omega: FloatArray,
    slip: FloatArray | None,
    surface: SurfaceLike,
    sphere_radius: float,
    pose: bool,
) -> FloatArray:
    r, r_u, r_uu = fields.radius_terms(surface, x[..., 0], x[..., 1])
    alpha = float(surface.alpha)
    rhs = fields.pose_rhs if pose else fields.chart_rhs
    # Degenerate sections (R = R_u = 0) give NaN here, which the callers turn into errors.
    with np.errstate(divide="ignore", invalid="ignore"):
        return rhs(x, omega, slip, r, r_u, r_uu, alpha, sphere_radius)


PAPER = RollingModel(
    name="paper",
    summary="the paper's local model (corrected Eq. 11-13; R, R_u, R_uu at the contact)",
    numpy_rhs=_paper_numpy_rhs,
    compiled=CompiledModel(
        chart_rhs_batch=paper_rhs.chart_rhs_batch,
        pose_rhs_batch=paper_rhs.pose_rhs_batch,
        chart_rk4=paper_rk4.chart_rk4,
        pose_rk4=paper_rk4.pose_rk4,
        chart_rk4_one=paper_rk4.chart_rk4_one,
        pose_rk4_one=paper_rk4.pose_rk4_one,
        pose_rk4_tracked=paper_rk4.pose_rk4_tracked,
    ),
)

MODELS: dict[str, RollingModel] = {"paper": PAPER}


def _exact_pack(surface: SurfaceLike, data: SurfaceData, rs: float, dt: float) -> FloatArray:
    """The exact kernels' packed surface (radius and skeleton tables)."""
    from rolling_env.kinematics import exact

    compiled = exact.compiled_tables(surface)
    if compiled is None:
        raise KinematicsError("the exact kernels cannot evaluate this surface")
    return compiled.pack(surface, rs, dt)


def _exact_supports(surface: SurfaceLike, data: SurfaceData) -> bool:
    from rolling_env.kinematics import exact

    return data.has_tables and exact.compiled_tables(surface) is not None


def _exact_margin(surface: SurfaceLike, u: FloatArray, v: FloatArray, rs: float) -> FloatArray:
    """``R_s k_min``: the smaller principal curvature of X in sphere units."""
    from rolling_env.kinematics import exact

    return rs * exact.principal_curvatures(surface, u, v)[..., 0]


def _exact_adaptive() -> Any:
    """The exact model's error-controlled kernels (imported on first use)."""
    from rolling_env.kinematics import exact_adaptive

    return exact_adaptive


def _exact_model() -> RollingModel:
    """The exact 3-D model (:mod:`rolling_env.kinematics.exact`, numba kernels)."""
    from rolling_env.kinematics import exact, exact_kernels

    return RollingModel(
        name="exact",
        summary="exact rolling on the fitted 3-D surface X(u, v) (Montana's equations)",
        numpy_rhs=exact.numpy_rhs,
        compiled=CompiledModel(
            chart_rhs_batch=exact_kernels.chart_rhs_batch,
            pose_rhs_batch=exact_kernels.pose_rhs_batch,
            chart_rk4=exact_kernels.chart_rk4,
            pose_rk4=exact_kernels.pose_rk4,
            chart_rk4_one=exact_kernels.chart_rk4_one,
            pose_rk4_one=exact_kernels.pose_rk4_one,
            pose_rk4_tracked=exact_kernels.pose_rk4_tracked,
            contact_terms=exact_kernels.contact_terms,
            pack=_exact_pack,
            supports=_exact_supports,
            exact_margin=True,
            error_controlled=_exact_adaptive,
        ),
        numpy_margin=_exact_margin,
        numpy_terms=exact.contact_terms,
    )


MODELS["exact"] = _exact_model()


def register_model(model: RollingModel) -> None:
    """Add ``model`` to :data:`MODELS` (its name must be new)."""
    if model.name in MODELS:
        raise KinematicsError(f"a rolling model named {model.name!r} is already registered")
    MODELS[model.name] = model


def get_model(model: str | RollingModel) -> RollingModel:
    """A :class:`RollingModel` as is, or look one up by name in :data:`MODELS`."""
    if isinstance(model, RollingModel):
        return model
    try:
        return MODELS[model]
    except (KeyError, TypeError):
        raise KinematicsError(f"model must be one of {sorted(MODELS)}, got {model!r}") from None
