"""Error-controlled steps of the exact model (kinematics/exact_adaptive.py).

Checked against things that share nothing with the stepper but the right-hand side: scipy's
DOP853 at tight tolerances (the ODE's solution) and the independent 3-D rigid-body
simulation of tests/kinematics/reference_3d.py (the physics).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rolling_env.errors import KinematicsError
from rolling_env.geometry import resolve_surface
from rolling_env.kinematics import N_TERMS, PoseRK4, exact, states_to_poses
from rolling_env.kinematics import exact_adaptive as ea
from rolling_env.kinematics.compiled_surface import OK, STEP_LIMIT

from . import reference_3d as ref
from .exact_surfaces import torus_segment
from .test_exact_reference import YCB_BANANA

RS, DT = 0.01, 0.05
RECOMMENDED = 1e-6  # metres per substep (benchmarks/results/step_control.md)


def batch(surface, n: int, seed: int = 0, margin: float = 0.2):
    """Random poses with ``v_g`` away from the ends by ``margin`` of the range, omega up to
    5 rad/s and slip up to 0.05 m/s (the env's action bounds)."""
    rng = np.random.default_rng(seed)
    lo, hi = surface.v_range
    states = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(lo + margin * (hi - lo), hi - margin * (hi - lo), n),
            rng.uniform(-1, 1, n), rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
        ]
    )  # fmt: skip
    return states_to_poses(states), rng.uniform(-5, 5, (n, 3)), rng.uniform(-0.05, 0.05, (n, 2))


def adaptive_step(surface, poses, omega, slip, tol, max_substeps=1000):
    """One error-controlled control step; returns (poses, status, substeps, stepper)."""
    stepper = PoseRK4(surface, RS, DT, model="exact", step_tolerance=tol, max_substeps=max_substeps)
    out = poses.copy()
    terms = np.empty((len(poses), N_TERMS))
    stepper.contact_terms(out, terms)
    failed = np.zeros(len(poses), bool)
    status = np.zeros(len(poses), np.int8)
    substeps = np.zeros(len(poses), np.int64)
    stepper.step_tracked(out, omega, slip, terms, out, failed, status, substeps)
    assert np.array_equal(failed, status != OK)
    out[:, 0] = poses[:, 0] + (out[:, 0] - poses[:, 0] + np.pi) % (2 * np.pi) - np.pi
    return out, status, substeps, stepper


def solve(surface, pose, omega, slip, t_final=DT):
    """The ODE's solution by DOP853 at rtol 1e-13 (unit quaternion)."""
    sol = solve_ivp(
        lambda t, y: exact.pose_derivative(y, omega, surface, RS, slip, check_range=False),
        (0.0, t_final), pose, method="DOP853", rtol=1e-13, atol=1e-15,
    )  # fmt: skip
    y = sol.y[:, -1]
    y[2:] /= np.linalg.norm(y[2:])
    return y


def metres(surface, poses, truth):
    """The stepper's error norm of ``poses - truth`` (module doc of exact_adaptive), the
    ``u_g`` difference wrapped to [-pi, pi)."""
    metric = exact.contact_geometry(surface, truth[:, 0], truth[:, 1]).metric
    d = poses - truth
    d[:, 0] = (d[:, 0] + np.pi) % (2 * np.pi) - np.pi
    along_u = metric[:, 0] * d[:, 0] + metric[:, 1] * d[:, 1]
    along_v = metric[:, 2] * d[:, 1]
    return np.sqrt(along_u**2 + along_v**2 + (2 * RS) ** 2 * np.sum(d[:, 2:] ** 2, axis=1))


def test_estimate_bounds_and_tracks_the_true_error_on_a_smooth_surface() -> None:
    """On a surface whose right-hand side is smooth along the step (a bent torus segment), the
    propagated 5th-order solution errs by at most the estimate (measured <= 1.06 tol per
    substep), and halving the tolerance shrinks the largest true error."""
    surface = torus_segment(0.05, 0.12, 0.015, 0.003)
    poses, omega, slip = batch(surface, 32)
    truth = np.array([solve(surface, p, w, v) for p, w, v in zip(poses, omega, slip)])
    largest = []
    for tol in (2e-8, 1e-8, 5e-9, 2.5e-9):
        out, status, substeps, _ = adaptive_step(surface, poses, omega, slip, tol)
        assert np.all(status == OK)
        error = metres(surface, out, truth)
        # the estimate is of the 4th-order solution; the 5th-order one is propagated: 2x
        # headroom over the measured 1.06
        assert np.all(error <= 2.0 * substeps * tol), (tol, np.max(error / (substeps * tol)))
        largest.append(error.max())
    assert all(a > b for a, b in itertools.pairwise(largest)), largest


def test_tighter_tolerance_shrinks_the_error_on_a_fitted_object() -> None:
    """On fitted objects the right-hand side jumps at the skeleton spline's knots (its third
    derivative enters N_vv), where an embedded estimate underrates the error (measured up
    to ~100x on banana/carrot, docs/environments.md); the error still falls with the
    tolerance, by decades."""
    surface = resolve_surface("banana")
    poses, omega, slip = batch(surface, 32, seed=1)
    truth = np.array([solve(surface, p, w, v) for p, w, v in zip(poses, omega, slip)])
    largest = []
    for tol in (1e-5, 1e-7, 1e-9):
        out, status, _, _ = adaptive_step(surface, poses, omega, slip, tol)
        assert np.all(status == OK)
        largest.append(metres(surface, out, truth).max())
    assert largest[0] > largest[1] > largest[2], largest
    assert largest[2] < 2e-6  # measured 9.7e-7 m (64 rows), 32 m/s-scale steps


def test_agrees_with_solve_ivp_at_tight_tolerance() -> None:
    """1 s of error-controlled control steps (inputs held) at 1e-12 m per substep against
    DOP853 over the whole second: the poses agree to 5e-8 (measured 1.4e-8; both
    integrators cross the skeleton's knots, where their estimates underrate the error: see
    above)."""
    surface = resolve_surface("banana")
    poses, omega, slip = batch(surface, 4, seed=2)
    omega *= 0.4  # stay on the surface for 1 s
    for p, w, v in zip(poses, omega, slip):
        y = p[None].copy()
        for _ in range(20):
            y, status, _, _ = adaptive_step(surface, y, w[None], v[None], 1e-12)
            assert status[0] == OK
        truth = solve(surface, p, w, v, t_final=20 * DT)
        y[0, 0] = truth[0] + (y[0, 0] - truth[0] + np.pi) % (2 * np.pi) - np.pi
        assert np.max(np.abs(y[0] - truth)) < 5e-8, np.abs(y[0] - truth)


def test_rows_are_stepped_independently() -> None:
    """A row that needs many substeps changes neither the results nor the substeps of the
    others: each row equals its own one-row step (the same compiled code on the same
    numbers, so exactly)."""
    surface = resolve_surface("banana")
    poses, omega, slip = batch(surface, 6, seed=3)
    omega[0] = (5.0, 5.0, 5.0)  # the hard row
    tol = 1e-10
    out, status, substeps, _ = adaptive_step(surface, poses, omega, slip, tol)
    assert np.all(status == OK)
    assert substeps[0] > np.max(substeps[1:])
    for i in range(1, 6):
        alone, _, n, _ = adaptive_step(
            surface, poses[i : i + 1], omega[i : i + 1], slip[i : i + 1], tol
        )
        np.testing.assert_array_equal(alone[0], out[i])
        assert n[0] == substeps[i]


def test_step_limit_is_a_named_outcome() -> None:
    """A tolerance that cannot be met within max_substeps trials: status STEP_LIMIT, the row
    failed and kept (pose and terms), counted in the control array; never NaN."""
    surface = resolve_surface("carrot")
    poses, omega, slip = batch(surface, 5, seed=4)
    stepper = PoseRK4(surface, RS, DT, model="exact", step_tolerance=1e-15, max_substeps=3)
    out = poses.copy()
    terms = np.empty((5, N_TERMS))
    stepper.contact_terms(out, terms)
    before = terms.copy()
    failed = np.zeros(5, bool)
    status = np.zeros(5, np.int8)
    n_failed = stepper.step_tracked(out, omega, slip, terms, out, failed, status)
    assert n_failed == 5 and np.all(failed) and np.all(status == STEP_LIMIT)
    np.testing.assert_array_equal(out, poses)
    np.testing.assert_array_equal(terms, before)
    assert stepper.control is not None
    assert stepper.control[ea.C_LIMITED] == 5 and stepper.control[ea.C_MOST] == 3


def test_bad_arguments_are_refused() -> None:
    surface = resolve_surface("carrot")
    with pytest.raises(KinematicsError, match="step_tolerance"):
        PoseRK4(surface, RS, DT, model="exact", step_tolerance=0.0)
    with pytest.raises(KinematicsError, match="max_substeps"):
        PoseRK4(surface, RS, DT, model="exact", step_tolerance=1e-6, max_substeps=0)
    with pytest.raises(KinematicsError, match="error-controlled"):
        PoseRK4(surface, RS, DT, model="paper", step_tolerance=1e-6)
    with pytest.raises(KinematicsError, match="error-controlled"):
        PoseRK4(surface, RS, DT, model="exact", backend="numpy", step_tolerance=1e-6)


# ----------------------------------------------------------------- the 3-D reference
def tip_case(surface, frac, omega, u_g):
    """A start near the YCB banana scan's tip (v_g at ``frac`` of the range)."""
    lo, hi = surface.v_range
    return np.array([u_g, lo + frac * (hi - lo), 0.2, 0.1, 0.3]), np.array(omega)


SLIP = np.array([0.002, -0.001])
REFERENCE_RUNS = {
    # name: (object, start fraction of v_range or None = mid, omega, u_g, slip)
    "carrot-slip": ("carrot", None, (0.3, -1.8, 0.7), 0.6, SLIP),
    "banana": ("banana", None, (0.3, -1.8, 0.7), 0.6, None),
    "egg": ("egg", None, (0.3, -1.8, 0.7), 0.6, None),
    # near the scan's tip, where one RK4 step per 0.05 s errs by 2.7 / 0.56 mm after 5 s
    "ycb_tip-slip-a": ("ycb_banana", 0.983, (-0.36, 2.78, -1.5), -0.62, SLIP),
    "ycb_tip-slip-b": ("ycb_banana", 0.958, (0.0, -2.82, 1.28), 0.07, SLIP),
}


@pytest.mark.parametrize(
    "run",
    [  # the scan's reference runs took 12-34 s (load 5-10): slow
        pytest.param(run, marks=pytest.mark.slow) if run.startswith("ycb") else run
        for run in REFERENCE_RUNS
    ],
)
def test_recommended_tolerance_against_the_3d_reference(run: str) -> None:
    """At the recommended tolerance the contact stays within 0.1 mm of the independent 3-D
    simulation over 5 s (100 control steps, inputs held; measured <= 0.0053 mm, where one
    RK4 step per control step is off by 2.7 mm)."""
    name, frac, omega, u_g, slip = REFERENCE_RUNS[run]
    if name == "ycb_banana" and not YCB_BANANA.is_file():
        pytest.skip(f"real scan not found at {YCB_BANANA}")
    surface = resolve_surface(YCB_BANANA if name == "ycb_banana" else name)
    if frac is None:
        state0, w = np.array([u_g, 0.5 * sum(surface.v_range), 0.2, 0.1, 0.3]), np.array(omega)
    else:
        state0, w = tip_case(surface, frac, omega, u_g)
    t_eval = np.linspace(0.0, 5.0, 6)
    reference = ref.simulate(
        surface, state0, RS, t_eval, lambda t: w, None if slip is None else (lambda t: slip)
    )
    assert reference.gap < 1e-9
    v = np.zeros(2) if slip is None else slip
    y = states_to_poses(state0)[None].copy()
    worst = 0.0
    for k in range(1, 101):
        y, status, _, _ = adaptive_step(surface, y, w[None], v[None], RECOMMENDED)
        assert status[0] == OK
        if k % 20 == 0:
            point, _ = ref.model_configuration(surface, y[0])
            worst = max(worst, float(np.linalg.norm(point - reference.contact[k // 20])))
    assert worst < 1e-4, worst


def test_tracked_contract_kernel_equals_the_per_row_one() -> None:
    """``pose_dopri_tracked`` (the argument list of ``pose_rk4_tracked``, for fused callers)
    steps exactly as ``pose_dopri_rows`` from fresh rows (same compiled row code)."""
    surface = resolve_surface("banana")
    poses, omega, slip = batch(surface, 8, seed=6)
    expected, _, _, stepper = adaptive_step(surface, poses, omega, slip, RECOMMENDED)
    out = poses.copy()
    terms = np.empty((8, N_TERMS))
    stepper.contact_terms(out, terms)
    failed = np.ones(8, bool)
    control = ea.control_array(RECOMMENDED, 1000)
    n_failed = ea.pose_dopri_tracked(
        out, omega, slip, stepper.packed_surface, control, terms, out, failed
    )
    assert n_failed == 0 and not failed.any()
    out[:, 0] = poses[:, 0] + (out[:, 0] - poses[:, 0] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_array_equal(out, expected)
    assert control[ea.C_ACCEPTED] >= 8 and control[ea.C_FAILED] == 0
