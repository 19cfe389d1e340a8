"""The compiled exact kernels give the numpy reference's numbers (right-hand sides and RK4)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from rolling_env import kinematics as kin
from rolling_env.errors import KinematicsError, SingularityError
from rolling_env.geometry import resolve_surface
from rolling_env.kinematics import exact, exact_kernels

from .cases import CONVEX
from .exact_surfaces import cone, torus_segment


@pytest.fixture(scope="module", params=["carrot", "banana", "egg", "torus", "cone", "prism"])
def surface(request):
    if request.param == "torus":
        return torus_segment(0.05, 0.12, 0.015, 0.003)
    if request.param == "cone":
        return cone()
    if request.param == "prism":
        return CONVEX.surface
    return resolve_surface(request.param)


def batch(surface, n=400, seed=0):
    rng = np.random.default_rng(seed)
    v_min, v_max = surface.v_range
    states = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(v_min + 0.02, v_max - 0.02, n),
            rng.uniform(-1.3, 1.3, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )
    return states, rng.normal(size=(n, 3)), 0.01 * rng.normal(size=(n, 2))


def test_compiled_equals_numpy_reference(surface) -> None:
    states, omega, slip = batch(surface)
    poses = kin.states_to_poses(states)
    rs = 0.01
    for function, x in ((exact.state_derivative, states), (exact.pose_derivative, poses)):
        for s in (None, slip):
            reference = function(x, omega, surface, rs, s, backend="numpy")
            compiled = function(x, omega, surface, rs, s, backend="compiled")
            np.testing.assert_allclose(
                compiled, reference, rtol=0, atol=1e-12 * np.max(np.abs(reference))
            )
    for step, x in ((exact.rk4_step, states), (exact.rk4_step_pose, poses)):
        reference = step(x, omega, surface, rs, 0.05, 4, slip, check_range=False, backend="numpy")
        compiled = step(x, omega, surface, rs, 0.05, 4, slip, check_range=False, backend="compiled")
        np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-12)


def test_compiled_geometry_equals_numpy(surface) -> None:
    states, _, _ = batch(surface, 50, 1)
    g = exact.contact_geometry(surface, states[:, 0], states[:, 1])
    breaks, table, sk_breaks, sk_table = exact_kernels.exact_tables(surface)
    for k, (u, v) in enumerate(states[:, :2]):
        compiled = exact_kernels.contact_geometry(u, v, breaks, table, sk_breaks, sk_table)
        expected = np.concatenate([g.metric[k], g.shape[k], g.connection[k]])
        np.testing.assert_allclose(compiled, expected, rtol=1e-12, atol=1e-12)


def test_compiled_paths_report_singularities_and_bad_input() -> None:
    surface = resolve_surface("banana")
    omega = np.array([0.1, -1.0, 0.2])
    with pytest.raises(SingularityError):
        exact.rk4_step(
            [0.1, 1.5, np.pi / 2, 0.0, 0.0], omega, surface, 0.01, 0.01, backend="compiled"
        )
    with pytest.raises(KinematicsError, match="backend"):
        exact.state_derivative([0.1, 1.5, 0.1, 0.0, 0.0], omega, surface, 0.01, backend="fast")
    with pytest.raises(KinematicsError, match="compiled"):
        exact.state_derivative(
            [0.1, 1.5, 0.1, 0.0, 0.0], omega, _Analytic(surface), 0.01, backend="compiled"
        )
    with pytest.raises(KinematicsError, match="unit norm"):
        exact.rk4_step_pose([0.1, 1.5, 2.0, 0.0, 0.0, 0.0], omega, surface, 0.01, 0.01)
    with pytest.raises(kin.ContactRangeError):
        exact.rk4_step_pose([0.1, 3.1, 1.0, 0.0, 0.0, 0.0], omega, surface, 0.01, 0.01)
    # A surface the kernels cannot read still works on the numpy path.
    x = np.array([0.1, 1.5, 0.1, 0.0, 0.0])
    np.testing.assert_allclose(
        exact.state_derivative(x, omega, _Analytic(surface), 0.01),
        exact.state_derivative(x, omega, surface, 0.01),
        rtol=1e-14,
    )


class _Analytic:
    """A surface with only the embedding protocol (no coefficient tables)."""

    def __init__(self, inner) -> None:
        self._inner = inner
        self.alpha = inner.alpha
        self.v_range = inner.v_range

    def radius(self, u, v, du=0):
        return self._inner.radius(u, v, du)

    def embedding_derivatives(self, u, v):
        return self._inner.embedding_derivatives(u, v)


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_bound_pose_stepper_flags_singular_rows(backend: str) -> None:
    """ExactPoseRK4.step_batch = rk4_step_pose (u_g wrapped); a row stepped into D = 0 keeps
    its pose and is flagged, the others are stepped."""
    torus = torus_segment(0.03, 0.06, 0.01, nodes=1001)
    rs, dt = 0.025, 0.05
    stepper = exact.ExactPoseRK4(torus, rs, dt, 2, backend=backend)
    assert stepper.compiled == (backend == "auto")
    # Row 1 starts on the singular curve of the torus's inner side (cos u = rho / (R_s + r)).
    u_singular = brentq(
        lambda u: exact.singularity_margin([u, 1.2, 0, 0, 0], torus, rs).curvature,
        0.4,
        0.7,
        xtol=1e-16,
    )
    states = np.array(
        [[3.0, 1.5, 0.1, 0.2, 0.3], [u_singular, 1.2, -0.3, 0.1, 1.0], [3.1, 1.6, 0.2, 0.0, 0.0]]
    )
    poses = kin.states_to_poses(states)
    omega = np.array([[0.2, -1.0, 0.3], [0.0, -1.0, 0.0], [0.1, 2.0, -0.5]])
    slip = np.zeros((1, 2))
    out, failed = np.empty_like(poses), np.zeros(3, dtype=bool)
    n_failed = stepper.step_batch(poses, omega, slip, out, failed)
    assert n_failed == 1 and failed.tolist() == [False, True, False]
    np.testing.assert_array_equal(out[1], poses[1])
    for i in (0, 2):
        expected = exact.rk4_step_pose(poses[i], omega[i], torus, rs, dt, 2, backend="numpy")
        expected[0] = (expected[0] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(out[i], expected, rtol=0, atol=1e-12)


def test_tables_only_for_the_stock_embedding() -> None:
    """A subclass that bends the skeleton without matching tables takes the numpy path."""
    from rolling_env.surfaces import FourierSurface

    class Bent(FourierSurface):
        def skeleton_jet(self, v):
            centre, normal, binormal = super().skeleton_jet(v)
            centre[..., 0, 0] += 0.01 * np.sin(v)
            return centre, normal, binormal

    bent = Bent.extrusion(0.02, length=0.1)
    assert exact_kernels.exact_tables(bent) is None
    assert exact_kernels.exact_tables(CONVEX.surface) is not None
    with pytest.raises(KinematicsError, match="compiled"):
        exact.state_derivative(
            [0.1, 1.5, 0.1, 0.0, 0.0], [0.0, 1.0, 0.0], bent, 0.01, backend="compiled"
        )


def test_tracked_stepper_carries_the_geometry(surface) -> None:
    """pose_rk4_tracked (first stage from the carried terms, several steps in a row) gives
    the poses of the numpy RK4 and terms equal to exact.contact_terms at each new pose."""
    states, omega, slip = batch(surface, 200, 2)
    rs, dt, substeps = 0.01, 0.02, 2
    poses = kin.states_to_poses(states)
    poses[:, 0] = (poses[:, 0] + np.pi) % (2 * np.pi) - np.pi
    packed = exact.compiled_tables(surface).pack(surface, rs, dt)
    terms = np.empty((poses.shape[0], kin.N_TERMS))
    exact_kernels.contact_terms(poses, packed, terms)
    reference = poses.copy()
    out, failed = poses.copy(), np.zeros(poses.shape[0], dtype=bool)
    for _ in range(3):
        n_failed = exact_kernels.pose_rk4_tracked(
            out, omega, slip, packed, substeps, terms, out, failed
        )
        assert n_failed == 0
        reference = exact.rk4_step_pose(
            reference, omega, surface, rs, dt, substeps, slip, check_range=False,
            backend="numpy",
        )  # fmt: skip
        reference[:, 0] = (reference[:, 0] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_allclose(out, reference, rtol=0, atol=1e-11)
        expected = exact.contact_terms(surface, out[:, 0], out[:, 1], rs)
        scale = np.maximum(np.max(np.abs(expected), axis=0), 1e-2)  # m12 = 0 on a torus
        assert np.all(np.abs(terms[:, 5:] - expected) <= 1e-11 * scale)
        np.testing.assert_allclose(terms[:, 3], np.sin(out[:, 0]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(terms[:, 4], np.cos(out[:, 0]), rtol=0, atol=1e-14)


def _revolution(profile, slope, alpha: float, n_intervals: int = 400):
    """A body of revolution on a straight skeleton: ``R(v)`` the cubic Hermite interpolant of
    ``profile(t)`` (``slope = dR/dt``) at ``t = alpha v``, v in [0, pi]."""
    from rolling_env.surfaces import FourierSurface

    breaks = np.linspace(0.0, np.pi, n_intervals + 1)
    h = breaks[1] - breaks[0]
    p, m = profile(alpha * breaks), alpha * slope(alpha * breaks)  # R and dR/dv at the nodes
    coefficients = np.zeros((4, n_intervals, 5))
    dp = (p[1:] - p[:-1]) / h
    coefficients[0, :, 0] = (m[:-1] + m[1:] - 2.0 * dp) / h**2
    coefficients[1, :, 0] = (3.0 * dp - 2.0 * m[:-1] - m[1:]) / h
    coefficients[2, :, 0] = m[:-1]
    coefficients[3, :, 0] = p[:-1]
    return FourierSurface(breaks, coefficients, alpha, (0.3, np.pi - 0.3))


def _kernel_curvatures(surface, u, v, rs: float = 0.01):
    """Both principal curvatures (1/m) from the kernels' contact terms at (u, v)."""
    poses = np.zeros((u.size, 6))
    poses[:, 0], poses[:, 1], poses[:, 2] = u, v, 1.0
    terms = np.empty((u.size, kin.N_TERMS))
    exact_kernels.contact_terms(poses, exact.compiled_tables(surface).pack(surface, rs, 0.1), terms)
    return np.stack([terms[:, 5], terms[:, 6]], axis=-1) / rs


def test_principal_curvatures_closed_forms() -> None:
    """Kernel contact terms and exact.principal_curvatures against closed forms: a cylinder
    (0, 1/a), a sphere (1/rho twice; exactly, for the interpolated profile: the body of
    revolution's -R_tt / (1 + R_t^2)^1.5 and 1 / (R sqrt(1 + R_t^2))) and a bent torus
    (1/r, -cos u / (rho - r cos u))."""
    rng = np.random.default_rng(5)
    u = rng.uniform(-np.pi, np.pi, 60)
    v = rng.uniform(0.4, np.pi - 0.4, 60)
    a, rho = 0.015, 0.04
    cylinder = _revolution(lambda t: a + 0 * t, lambda t: 0 * t, 0.05)
    centre = 0.8 * rho  # the zone |t - centre| <= 0.8 rho of the sphere (no poles)
    sphere = _revolution(
        lambda t: np.sqrt(rho**2 - (t - centre) ** 2),
        lambda t: -(t - centre) / np.sqrt(rho**2 - (t - centre) ** 2),
        2.0 * centre / np.pi,
    )
    r, _, r_v, _, _, r_vv = np.moveaxis(sphere.radius_jet(u, v), -1, 0)
    r_t, r_tt = r_v / sphere.alpha, r_vv / sphere.alpha**2
    meridian = -r_tt / (1.0 + r_t**2) ** 1.5
    parallel = 1.0 / (r * np.sqrt(1.0 + r_t**2))
    torus_r, torus_rho = 0.015, 0.05
    torus = torus_segment(torus_rho, 0.12, torus_r)
    v_torus = rng.uniform(0.2, 2.9, 60)
    cases = [
        (cylinder, v, np.stack([0 * u, np.full_like(u, 1.0 / a)], -1), 1e-9),
        (sphere, v, np.sort(np.stack([meridian, parallel], -1), -1), 1e-9),
        (sphere, v, np.full((u.size, 2), 1.0 / rho), 1e-4),  # the interpolated sphere
        (torus, v_torus, np.sort(np.stack(
            [np.full_like(u, 1 / torus_r), -np.cos(u) / (torus_rho - torus_r * np.cos(u))], -1
        ), -1), 1e-6),
    ]  # fmt: skip
    for surface, vs, expected, rtol in cases:
        for k in (_kernel_curvatures(surface, u, vs), exact.principal_curvatures(surface, u, vs)):
            np.testing.assert_allclose(k, expected, rtol=rtol, atol=rtol * np.max(expected))


def test_kernel_curvatures_equal_the_numpy_reference(surface) -> None:
    states, _, _ = batch(surface, 200, 3)
    np.testing.assert_allclose(
        _kernel_curvatures(surface, states[:, 0], states[:, 1]),
        exact.principal_curvatures(surface, states[:, 0], states[:, 1]),
        rtol=1e-11,
        atol=1e-11,
    )
