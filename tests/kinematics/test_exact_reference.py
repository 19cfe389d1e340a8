"""The exact model against the independent coordinate-free 3-D rigid-body simulation.

tests/kinematics/reference_3d.py integrates the sphere's centre and orientation in space and
finds the contact by closest-point projection onto ``X = surface.point`` (nothing else is
shared). Issue 11 requires, over 5 s, max error < 1e-6 m in the contact point and < 1e-6 rad
in the orientation, on the built-in objects, the YCB banana scan, a bent torus segment and a
cone, with constant and time-varying omega, with and without slip. The paper model fails the
same check on the bent and tapered surfaces (the test can tell the two apart).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rolling_env import kinematics as kin
from rolling_env.geometry import resolve_surface
from rolling_env.kinematics import exact

from . import reference_3d as ref
from .exact_surfaces import cone, torus_segment

YCB_BANANA = Path(__file__).resolve().parents[2].parent / "shared/data/ycb_banana/banana_scan.obj"
T_EVAL = np.linspace(0.0, 5.0, 11)
RS = 0.01


def constant(seed: int):
    w = np.random.default_rng(seed).uniform([-0.3, -2.0, -1.0], [0.3, 2.0, 1.0])
    return lambda t: w


def varying(t: float) -> np.ndarray:
    return np.array([0.3 * np.cos(1.3 * t), -1.5 + 0.6 * np.sin(0.7 * t), 0.5 * np.sin(2.0 * t)])


def slipping(t: float) -> np.ndarray:
    return np.array([0.002 * np.sin(t), -0.001 * np.cos(0.5 * t)])


@functools.cache
def surface_named(name: str):
    if name == "torus":
        return torus_segment(0.05, 0.12, 0.015, 0.003)
    if name == "cone":
        return cone()
    if name == "ycb_banana":
        if not YCB_BANANA.is_file():
            pytest.skip(f"real scan not found at {YCB_BANANA}")
        return resolve_surface(YCB_BANANA)
    return resolve_surface(name)


# (surface, omega, slip, pose form, start [u_g, u_s, v_s, psi] with v_g mid-range)
RUNS = {
    "carrot-constant": ("carrot", constant(1), None, False),
    "banana-varying-slip": ("banana", varying, slipping, True),
    "egg-varying": ("egg", varying, None, True),
    "ycb_banana-constant-slip": ("ycb_banana", constant(2), slipping, False),
    "torus-varying-slip": ("torus", varying, slipping, True),
    "cone-constant": ("cone", constant(3), None, False),
}


def integrate_model(surface, state0, omega, slip, pose, derivative, t_eval=T_EVAL):
    y0 = kin.states_to_poses(state0) if pose else state0

    def rhs(t, y):
        return derivative(y, omega(t), surface, RS, None if slip is None else slip(t))

    sol = solve_ivp(
        rhs, (0.0, t_eval[-1]), y0, method="DOP853", t_eval=t_eval, rtol=1e-10, atol=1e-12
    )
    assert sol.success, sol.message
    return sol.y.T


def errors(surface, reference, trajectory) -> tuple[float, float]:
    """Max contact-point (m) and orientation (rad) error over the samples."""
    contact = rotation = 0.0
    for k, x in enumerate(trajectory):
        p, q = ref.model_configuration(surface, x)
        contact = max(contact, float(np.linalg.norm(p - reference.contact[k])))
        rotation = max(rotation, ref.rotation_angle(q, reference.rotation[k]))
    return contact, rotation


@pytest.mark.parametrize("run", list(RUNS))
def test_exact_model_matches_3d_rigid_body_reference(run: str) -> None:
    name, omega, slip, pose = RUNS[run]
    surface = surface_named(name)
    state0 = np.array([0.6, 0.5 * sum(surface.v_range), 0.2, 0.1, 0.3])
    reference = ref.simulate(surface, state0, RS, T_EVAL, omega, slip)
    assert reference.gap < 1e-9  # the reference keeps the sphere tangent to X
    derivative = exact.pose_derivative if pose else exact.state_derivative
    contact, rotation = errors(
        surface, reference, integrate_model(surface, state0, omega, slip, pose, derivative)
    )
    assert contact < 1e-6 and rotation < 1e-6, (contact, rotation)
    if name != "cone":  # the paper model is exact only on prisms
        paper = kin.pose_derivative if pose else kin.state_derivative
        contact, rotation = errors(
            surface, reference, integrate_model(surface, state0, omega, slip, pose, paper)
        )
        assert max(contact, rotation) > 1e-4, (contact, rotation)


def test_numpy_reference_path_matches_3d_reference() -> None:
    """The same check on the numpy implementation itself (0.5 s, banana, pose, slip); the
    runs above use the compiled kernels, equal to it to 1e-12 (test_exact_kernels.py)."""
    surface = surface_named("banana")
    state0 = np.array([0.6, 0.5 * sum(surface.v_range), 0.2, 0.1, 0.3])
    t_eval = np.linspace(0.0, 0.5, 3)
    reference = ref.simulate(surface, state0, RS, t_eval, varying, slipping)

    def numpy_pose_derivative(*args):
        return exact.pose_derivative(*args, backend="numpy")

    trajectory = integrate_model(
        surface, state0, varying, slipping, True, numpy_pose_derivative, t_eval
    )
    contact, rotation = errors(surface, reference, trajectory)
    assert contact < 1e-6 and rotation < 1e-6, (contact, rotation)
