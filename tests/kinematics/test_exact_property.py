"""Property test: 10^5 random exact-model steps per surface stay finite and normalised.

Surfaces from the geometry pipeline (the fitted built-in objects and the YCB banana scan,
through the fit cache) and the analytic torus and cone; random poses, random omega and slip
(re-drawn every step, as an agent would), compiled pose RK4. Rows that leave ``v_range``
or meet a singularity are re-drawn, as an environment would reset them.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from rolling_env import kinematics as kin
from rolling_env.geometry import resolve_surface
from rolling_env.kinematics import exact

from .exact_surfaces import cone, torus_segment
from .test_exact import YCB_BANANA

BATCH, STEPS = 1000, 100  # 10^5 state-steps per surface


def random_poses(surface, n: int, rng: np.random.Generator) -> np.ndarray:
    v_min, v_max = surface.v_range
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(v_min, v_max, n), q])


@pytest.mark.parametrize("name", ["carrot", "banana", "egg", "ycb_banana", "torus", "cone"])
def test_random_steps_stay_finite_and_normalised(name: str) -> None:
    if name == "ycb_banana":
        if not YCB_BANANA.is_file():
            pytest.skip(f"real scan not found at {YCB_BANANA}")
        surface = resolve_surface(YCB_BANANA)
    elif name == "torus":
        surface = torus_segment(0.05, 0.12, 0.015, 0.003)
    elif name == "cone":
        surface = cone()
    else:
        surface = resolve_surface(name)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    stepper = exact.ExactPoseRK4(surface, 0.01, 0.05)
    poses = random_poses(surface, BATCH, rng)
    failed = np.zeros(BATCH, dtype=bool)
    v_min, v_max = surface.v_range
    redrawn = 0
    for _ in range(STEPS):
        omega = rng.uniform(-3.0, 3.0, (BATCH, 3))
        slip = rng.uniform(-0.01, 0.01, (BATCH, 2)) * rng.integers(0, 2, (BATCH, 1))
        stepper.step_batch(poses, omega, slip, poses, failed)
        assert np.all(np.isfinite(poses))
        np.testing.assert_allclose(np.linalg.norm(poses[:, 2:], axis=1), 1.0, atol=1e-12)
        assert np.all((poses[:, 0] >= -np.pi) & (poses[:, 0] < np.pi))
        out = failed | (poses[:, 1] < v_min) | (poses[:, 1] > v_max)
        redrawn += int(np.count_nonzero(out))
        poses[out] = random_poses(surface, int(np.count_nonzero(out)), rng)
    # The observation read-off and the contact point stay finite and on the surface.
    states = kin.poses_to_states(poses)
    assert np.all(np.isfinite(states))
    point = surface.point(poses[:, 0], poses[:, 1])
    assert np.all(np.isfinite(point))
    margin = exact.singularity_margin(poses, surface, 0.01)
    assert np.all(np.isfinite(margin.curvature))
    assert redrawn < BATCH * STEPS  # most steps are ordinary steps
