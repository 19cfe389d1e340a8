"""Bad input gets a specific KinematicsError, never a NaN or a numpy traceback."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env import kinematics as kin
from rolling_env.errors import KinematicsError, RollingEnvError
from rolling_env.surfaces import FourierSurface

SURFACE = FourierSurface.extrusion(0.02, a=(0.002,), length=0.17, v_range=(0.2, 2.9))
STATE = np.array([0.1, 1.5, 0.1, 0.1, 1.5])
OMEGA = np.array([0.1, 0.2, 0.3])


class NoAlpha:
    def radius(self, u, v, du=0):
        return np.ones_like(u)


STEPPERS = {
    "rk4_step": lambda x, w, s, r, slip=None, **kw: kin.rk4_step(x, w, s, r, 0.01, 2, slip, **kw),
    "state_derivative": lambda x, w, s, r, slip=None, **kw: kin.state_derivative(
        x, w, s, r, slip, **kw
    ),
}
BACKENDS = ("auto", "numpy")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("step", list(STEPPERS))
@pytest.mark.parametrize("batched", [False, True], ids=["single", "batch"])
def test_non_finite_inputs(step: str, backend: str, batched: bool) -> None:
    fn = STEPPERS[step]
    tile = (lambda a: np.tile(a, (3, 1))) if batched else (lambda a: a.copy())
    bad_state = tile(STATE)
    bad_state[..., 2] = np.nan
    with pytest.raises(KinematicsError, match=r"states must be finite, got nan"):
        fn(bad_state, OMEGA, SURFACE, 0.01, backend=backend)
    bad_omega = tile(OMEGA)
    bad_omega[..., 1] = np.inf
    with pytest.raises(KinematicsError, match=r"omega must be finite, got inf"):
        fn(tile(STATE), bad_omega, SURFACE, 0.01, backend=backend)
    with pytest.raises(KinematicsError, match=r"slip must be finite"):
        fn(tile(STATE), OMEGA, SURFACE, 0.01, np.array([0.0, np.nan]), backend=backend)


@pytest.mark.parametrize("step", list(STEPPERS))
def test_wrong_shapes(step: str) -> None:
    fn = STEPPERS[step]
    with pytest.raises(KinematicsError, match=r"states must have shape \(\.\.\., 5\)"):
        fn(np.zeros(4), OMEGA, SURFACE, 0.01)
    with pytest.raises(KinematicsError, match=r"omega must have shape \(\.\.\., 3\)"):
        fn(STATE, np.zeros(2), SURFACE, 0.01)
    with pytest.raises(KinematicsError, match=r"slip must have shape \(\.\.\., 2\)"):
        fn(STATE, OMEGA, SURFACE, 0.01, np.zeros(3))
    with pytest.raises(KinematicsError, match="incompatible batch shapes"):
        fn(np.tile(STATE, (3, 1)), np.tile(OMEGA, (2, 1)), SURFACE, 0.01)
    with pytest.raises(KinematicsError, match="real numeric"):
        kin.validate_states("abc")
    with pytest.raises(KinematicsError, match="states must be a real numeric array"):
        fn(["a", "b", "c", "d", "e"], OMEGA, SURFACE, 0.01)
    with pytest.raises(KinematicsError, match="omega must be a real numeric array"):
        fn(STATE, [None, {}, 1], SURFACE, 0.01)


@pytest.mark.parametrize("radius", [0.0, -0.01, np.nan, np.inf, "big", None])
def test_bad_sphere_radius(radius: object) -> None:
    for fn in STEPPERS.values():
        with pytest.raises(KinematicsError, match="sphere_radius must be a positive length"):
            fn(STATE, OMEGA, SURFACE, radius)


@pytest.mark.parametrize("backend", BACKENDS)
def test_state_outside_v_range(backend: str) -> None:
    outside = STATE.copy()
    outside[1] = 3.0
    for fn in STEPPERS.values():
        with pytest.raises(kin.ContactRangeError, match=r"v_g = 3\.0"):
            fn(outside, OMEGA, SURFACE, 0.01, backend=backend)
        with pytest.raises(kin.ContactRangeError):
            fn(np.tile(outside, (2, 1)), OMEGA, SURFACE, 0.01, backend=backend)
        result = fn(outside, OMEGA, SURFACE, 0.01, backend=backend, check_range=False)
        assert np.all(np.isfinite(result))
    assert issubclass(kin.ContactRangeError, KinematicsError)
    assert issubclass(kin.ContactRangeError, RollingEnvError)


@pytest.mark.parametrize(
    ("dt", "substeps", "match"),
    [
        (0.0, 1, "dt must be a positive time"),
        (-1.0, 1, "dt must be a positive time"),
        (np.nan, 1, "dt must be a positive time"),
        ("x", 1, "dt must be a positive time"),
        (0.01, 0, "substeps must be an integer >= 1"),
        (0.01, 1.5, "substeps must be an integer >= 1"),
        (0.01, True, "substeps must be an integer >= 1"),
    ],
)
def test_bad_timestep(dt: object, substeps: object, match: str) -> None:
    with pytest.raises(KinematicsError, match=match):
        kin.rk4_step(STATE, OMEGA, SURFACE, 0.01, dt, substeps)
    with pytest.raises(KinematicsError, match=match):
        kin.rk4_step_pose(kin.states_to_poses(STATE), OMEGA, SURFACE, 0.01, dt, substeps)


def test_bad_surface_backend_and_out() -> None:
    with pytest.raises(KinematicsError, match=r"surface must provide radius"):
        kin.state_derivative(STATE, OMEGA, object(), 0.01)
    with pytest.raises(KinematicsError, match=r"surface.alpha must be a positive length"):
        kin.state_derivative(STATE, OMEGA, NoAlpha(), 0.01)
    with pytest.raises(KinematicsError, match="backend must be one of"):
        kin.rk4_step(STATE, OMEGA, SURFACE, 0.01, 0.01, backend="cuda")
    wrapped = type("Wrapped", (), {"alpha": 0.05, "radius": SURFACE.radius})()
    with pytest.raises(KinematicsError, match="backend='compiled' needs"):
        kin.rk4_step(STATE, OMEGA, wrapped, 0.01, 0.01, backend="compiled")
    for out in (np.empty(4), np.empty(5, dtype=np.float32), [0.0] * 5):
        with pytest.raises(KinematicsError, match="out must be a C-contiguous float64 array"):
            kin.rk4_step(STATE, OMEGA, SURFACE, 0.01, 0.01, out=out)


def test_bad_poses() -> None:
    pose = kin.states_to_poses(STATE)
    pose[2:] *= 1.1
    with pytest.raises(KinematicsError, match="unit norm"):
        kin.rk4_step_pose(pose, OMEGA, SURFACE, 0.01, 0.01)
    with pytest.raises(KinematicsError, match="unit norm"):
        kin.poses_to_states(pose)
    with pytest.raises(KinematicsError, match=r"poses must have shape \(\.\.\., 6\)"):
        kin.rk4_step_pose(STATE, OMEGA, SURFACE, 0.01, 0.01)


def test_bad_adaptive_arguments() -> None:
    for t_final in (-1.0, np.nan, "long"):
        with pytest.raises(KinematicsError, match="t_final must be a positive time"):
            kin.integrate_adaptive(STATE, SURFACE, 0.01, t_final, OMEGA)
    with pytest.raises(KinematicsError, match="omega must be given"):
        kin.integrate_adaptive(STATE, SURFACE, 0.01, 1.0, None)
    with pytest.raises(KinematicsError, match=r"initial_state must have shape \(5,\)"):
        kin.integrate_adaptive(np.tile(STATE, (2, 1)), SURFACE, 0.01, 1.0, OMEGA)
    with pytest.raises(KinematicsError, match="omega must be finite"):
        kin.integrate_adaptive(STATE, SURFACE, 0.01, 1.0, lambda t: [0.0, np.nan, 0.0])
    with pytest.raises(KinematicsError, match="singularity_tol must be finite and >= 0"):
        kin.integrate_adaptive(STATE, SURFACE, 0.01, 1.0, OMEGA, singularity_tol=-1.0)
    with pytest.raises(KinematicsError, match="singularity_tol must be a real numeric"):
        kin.integrate_adaptive(STATE, SURFACE, 0.01, 1.0, OMEGA, singularity_tol="tight")
    with pytest.raises(kin.ContactRangeError):
        kin.integrate_adaptive(STATE + np.array([0, 2, 0, 0, 0]), SURFACE, 0.01, 1.0, OMEGA)
