"""Rolling-contact kinematics of a sphere on a Fourier-series surface (paper Sec. III).

Pure numerical code over numpy arrays (no Gymnasium). The equations are the paper's Eq. 11-13
*corrected* (see docs/kinematics.md for the errata and their derivations) and are checked in
the tests against an independent, coordinate-free 3-D rigid-body simulation.

State and inputs
----------------
- ``u_g`` (rad): polar angle of the contact around the object's cross-section;
- ``v_g`` (rad): skeleton parameter of the contact (arc length ``alpha v_g``);
- ``u_s, v_s`` (rad): the contact on the sphere chart of Eq. 6 (latitude, longitude);
- ``psi`` (rad): angle between the contact frames (Montana's reflection ``R_psi``);
- ``omega = (w_x, w_y, w_z)`` (rad/s): the object's angular velocity relative to the sphere
  in ``(x_g, y_g, z_g)``; the sphere turns at ``-(w_x x_g + w_y y_g + w_z z_g)``;
- ``slip = (v_x, v_y)`` (m/s): velocity of the object's contact point relative to the
  sphere's, in ``(x_g, y_g)``; ``v_z = 0``.

``x_g = f_u/|f_u|`` (around the section), ``y_g = f_v/|f_v|`` (along the skeleton),
``z_g = x_g x y_g`` (outward normal). See docs/kinematics.md for a picture.

Modules, by concern
-------------------
- :mod:`.fields`: the paper model's vector fields and right-hand sides in numpy (reference);
- :mod:`.models`: the model registry (the seam for other right-hand sides);
- :mod:`.compiled_surface`: compiled surface evaluation, packing, the carried contact terms;
- :mod:`.paper_rhs`, :mod:`.paper_rk4`: the paper model's compiled right-hand sides and RK4;
- :mod:`.fixed_step`: checked fixed-step derivatives and RK4 (both backends);
- :mod:`.pose_stepper`: :class:`PoseRK4`, the unchecked stepper of the envs;
- :mod:`.exact_adaptive`: error-controlled (Dormand-Prince) tracked steps of the exact
  model, imported only when a stepper asks for them (``step_tolerance``);
- :mod:`.adaptive`: :func:`integrate_adaptive` (scipy ``solve_ivp``);
- :mod:`.atlas_rolling`: the exact model's pose rolled across the charts of an
  :class:`~rolling_env.atlas.atlas.Atlas` (the whole closed surface; numpy reference);
- :mod:`.atlas_charts`, :mod:`.atlas_kernels`: the same, compiled and batched, over the
  charts packed as kind-coded tables (imported on first use);
- :mod:`.orientation`, :mod:`.controllability`, :mod:`.validation`.

Main entry points
-----------------
- :func:`state_derivative` / :func:`pose_derivative`: batched right-hand sides;
- :func:`rk4_step` / :func:`rk4_step_pose`: batched fixed-step RK4 (compiled for surfaces
  with coefficient tables, a few microseconds for one state);
- :class:`PoseRK4`: the same pose RK4 bound to one configuration, without per-call
  argument checks, for environment hot loops;
- :data:`MODELS` / :class:`RollingModel`: the replaceable right-hand side (``model=``);
- :func:`integrate_adaptive`: scipy ``solve_ivp`` (RK45, paper tolerances by default) with
  events for leaving the v-range and for singularities;
- :func:`states_to_poses` / :func:`poses_to_states`: chart <-> quaternion pose;
- :func:`singularity_margin`, :func:`singularity_flags`, :func:`singularity_map`,
  :func:`det_q`, :func:`lie_bracket_rank`, :func:`curvature_margin`: singularities and
  controllability, each for ``model=`` (the paper's ``D`` or the exact ``det(I + R_s K)``);
- :func:`vector_fields`, :func:`slip_fields`: ``g1, g2, g3`` and ``h_x, h_y``;
- :mod:`rolling_env.kinematics.exact`: the exact model on the fitted 3-D surface
  (``exact.state_derivative``, ``exact.pose_derivative``, ``exact.principal_curvatures``,
  ``exact.singularity_margin``, ``exact.det_q``; compiled RK4 in ``exact_kernels``).
"""

from __future__ import annotations

from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.kinematics import exact
from rolling_env.kinematics.adaptive import Trajectory, integrate_adaptive
from rolling_env.kinematics.compiled_surface import BACKENDS, N_TERMS
from rolling_env.kinematics.controllability import (
    SingularityMap,
    SingularityMargin,
    curvature_margin,
    det_q,
    det_q_printed,
    lie_bracket_matrix,
    lie_bracket_rank,
    model_vector_fields,
    singularity_flags,
    singularity_map,
    singularity_margin,
)
from rolling_env.kinematics.fields import (
    contact_frame,
    radius_terms,
    shape_terms,
    slip_fields,
    vector_fields,
)
from rolling_env.kinematics.fixed_step import (
    in_v_range,
    pose_derivative,
    rk4_step,
    rk4_step_pose,
    state_derivative,
)
from rolling_env.kinematics.models import MODELS, RollingModel, get_model, register_model
from rolling_env.kinematics.orientation import (
    chart_to_rotation,
    poses_to_states,
    quaternion_to_rotation,
    rotation_to_chart,
    rotation_to_quaternion,
    sphere_frame,
    states_to_poses,
    wrap_angle,
)
from rolling_env.kinematics.pose_stepper import PoseRK4
from rolling_env.kinematics.validation import (
    POSE_DIM,
    STATE_DIM,
    ContactRangeError,
    raise_if_singular,
    validate_poses,
    validate_sphere_radius,
    validate_states,
    validate_surface,
    validate_timestep,
    validate_vectors,
)

__all__ = [
    "BACKENDS",
    "MODELS",
    "N_TERMS",
    "POSE_DIM",
    "STATE_DIM",
    "ContactRangeError",
    "KinematicsError",
    "PoseRK4",
    "RollingModel",
    "SingularityError",
    "SingularityMap",
    "SingularityMargin",
    "Trajectory",
    "chart_to_rotation",
    "contact_frame",
    "curvature_margin",
    "det_q",
    "det_q_printed",
    "exact",
    "get_model",
    "in_v_range",
    "integrate_adaptive",
    "lie_bracket_matrix",
    "lie_bracket_rank",
    "model_vector_fields",
    "pose_derivative",
    "poses_to_states",
    "quaternion_to_rotation",
    "radius_terms",
    "raise_if_singular",
    "register_model",
    "rk4_step",
    "rk4_step_pose",
    "rotation_to_chart",
    "rotation_to_quaternion",
    "shape_terms",
    "singularity_flags",
    "singularity_map",
    "singularity_margin",
    "slip_fields",
    "sphere_frame",
    "state_derivative",
    "states_to_poses",
    "validate_poses",
    "validate_sphere_radius",
    "validate_states",
    "validate_surface",
    "validate_timestep",
    "validate_vectors",
    "vector_fields",
    "wrap_angle",
]
