"""The exact model's right-hand sides: prisms equal the paper model, the no-slip identity on
every object, the slip identity, and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from rolling_env import kinematics as kin
from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.geometry import resolve_surface
from rolling_env.kinematics import exact

from .cases import CASES, Case
from .exact_surfaces import cone, torus_segment

YCB_BANANA = Path(__file__).resolve().parents[2].parent / "shared/data/ycb_banana/banana_scan.obj"
RS = 0.01


def random_states(surface, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v_min, v_max = surface.v_range
    return np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(v_min, v_max, n),
            rng.uniform(-1.4, 1.4, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )


def surfaces() -> dict[str, object]:
    found = {name: resolve_surface(name) for name in ("carrot", "banana", "egg")}
    found["torus"] = torus_segment(0.05, 0.12, 0.015, 0.003)
    found["cone"] = cone()
    return found


@pytest.fixture(scope="module")
def all_surfaces() -> dict[str, object]:
    return surfaces()


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_prism_equals_paper_model(case: Case) -> None:
    surface = case.surface
    x = random_states(surface, 500, 1)
    rng = np.random.default_rng(2)
    omega, slip = rng.normal(size=(500, 3)), 0.01 * rng.normal(size=(500, 2))
    rs = case.sphere_radius
    paper = kin.state_derivative(x, omega, surface, rs, slip, backend="numpy")
    np.testing.assert_allclose(
        exact.state_derivative(x, omega, surface, rs, slip), paper, rtol=0, atol=1e-10
    )
    poses = kin.states_to_poses(x)
    paper = kin.pose_derivative(poses, omega, surface, rs, slip, backend="numpy")
    np.testing.assert_allclose(
        exact.pose_derivative(poses, omega, surface, rs, slip), paper, rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(exact.det_q(x, surface, rs), kin.det_q(x, surface, rs), rtol=1e-10)
    margin = exact.singularity_margin(x, surface, rs)
    paper_margin = kin.singularity_margin(x, surface, rs).curvature
    np.testing.assert_allclose(
        np.min(margin.factors, -1), np.minimum(paper_margin, 1.0), rtol=1e-12
    )
    np.testing.assert_allclose(margin.determinant, paper_margin, rtol=1e-12)  # k_2 = 0


def contact_speeds(surface, states, rates, rs):
    """Speed of the contact on X (|X_u u' + X_v v'|) and on the sphere (Eq. 6 chart)."""
    jet = surface.embedding_derivatives(states[:, 0], states[:, 1])
    on_object = np.linalg.norm(jet.x_u * rates[:, :1] + jet.x_v * rates[:, 1:2], axis=-1)
    on_sphere = rs * np.hypot(rates[:, 2], np.cos(states[:, 2]) * rates[:, 3])
    return on_object, on_sphere


@pytest.mark.parametrize("name", ["carrot", "banana", "egg", "torus", "cone", "ycb_banana"])
def test_no_slip_identity(name: str, all_surfaces) -> None:
    """Zero slip: the contact moves as fast on X as on the sphere (1000 random states)."""
    if name == "ycb_banana":
        if not YCB_BANANA.is_file():
            pytest.skip(f"real scan not found at {YCB_BANANA}")
        surface = resolve_surface(YCB_BANANA)
    else:
        surface = all_surfaces[name]
    states = random_states(surface, 1000, 3)
    omega = np.random.default_rng(4).normal(size=(1000, 3))
    for backend in ("numpy", "auto"):
        rates = exact.state_derivative(states, omega, surface, RS, backend=backend)
        on_object, on_sphere = contact_speeds(surface, states, rates, RS)
        assert np.max(np.abs(on_object - on_sphere) / on_sphere) < 1e-9
    # The paper model's rates on the real X break the identity (the 14 % / 27 %).
    if name in ("banana", "egg"):
        paper = kin.state_derivative(states, omega, surface, RS, backend="numpy")
        paper_object, paper_sphere = contact_speeds(surface, states, paper, RS)
        assert np.max(np.abs(paper_object - paper_sphere) / paper_sphere) > 0.05


def test_slip_moves_the_sphere_contact_by_the_slip_velocity(all_surfaces) -> None:
    """With slip, the contact's velocity on the sphere minus that on X is the slip vector."""
    surface = all_surfaces["banana"]
    states = random_states(surface, 300, 5)
    rng = np.random.default_rng(6)
    omega, slip = rng.normal(size=(300, 3)), 0.01 * rng.normal(size=(300, 2))
    rates = exact.state_derivative(states, omega, surface, RS, slip)
    g = exact.contact_geometry(surface, states[:, 0], states[:, 1])
    jet = surface.embedding_derivatives(states[:, 0], states[:, 1])
    on_object = jet.x_u * rates[:, :1] + jet.x_v * rates[:, 1:2]
    # Sphere-chart velocity (R_s u_s', R_s cos u_s v_s') in (x_s, y_s) = R_psi (x_g, y_g).
    c, s = np.cos(states[:, 4]), np.sin(states[:, 4])
    x_s = c[:, None] * g.frame[:, 0] - s[:, None] * g.frame[:, 1]
    y_s = -s[:, None] * g.frame[:, 0] - c[:, None] * g.frame[:, 1]
    on_sphere = RS * (rates[:, 2:3] * x_s + (np.cos(states[:, 2]) * rates[:, 3])[:, None] * y_s)
    expected = slip[:, :1] * g.frame[:, 0] + slip[:, 1:] * g.frame[:, 1]
    np.testing.assert_allclose(on_sphere - on_object, expected, rtol=0, atol=1e-15)


def test_bad_input_raises_specific_errors(all_surfaces) -> None:
    surface = all_surfaces["banana"]
    state = np.array([0.1, 1.5, 0.1, 0.1, 0.1])
    omega = np.array([0.1, -1.0, 0.2])
    with pytest.raises(KinematicsError, match="embedding_derivatives"):
        exact.state_derivative(state, omega, object(), RS)
    with pytest.raises(KinematicsError, match="sphere_radius"):
        exact.state_derivative(state, omega, surface, -1.0)
    with pytest.raises(KinematicsError, match="finite"):
        exact.state_derivative([0.1, np.nan, 0.1, 0.1, 0.1], omega, surface, RS)
    with pytest.raises(KinematicsError, match="shape"):
        exact.pose_derivative(state, omega, surface, RS)
    with pytest.raises(kin.ContactRangeError, match="outside"):
        exact.state_derivative([0.1, 3.14, 0.1, 0.1, 0.1], omega, surface, RS)
    with pytest.raises(KinematicsError, match="incompatible"):
        exact.state_derivative(np.tile(state, (3, 1)), np.tile(omega, (2, 1)), surface, RS)
    with pytest.raises(SingularityError, match="cos u_s"):
        exact.state_derivative([0.1, 1.5, np.pi / 2, 0.1, 0.1], omega, surface, RS)
    # D = 0 on the torus's inner side, where cos u = rho / (R_s + r).
    torus = torus_segment(0.03, 0.06, 0.01, nodes=1001)
    u_singular = brentq(
        lambda u: exact.singularity_margin([u, 1.5, 0, 0, 0], torus, 0.025).curvature,
        0.4,
        0.7,
        xtol=1e-16,
    )
    assert u_singular == pytest.approx(np.arccos(0.03 / 0.035), abs=1e-4)
    with pytest.raises(SingularityError, match="det"):
        exact.state_derivative([u_singular, 1.5, 0.1, 0.1, 0.1], omega, torus, 0.025)
