"""Rolling over the edges of a fitted rounded box (issue 24) against independent references.

The box (72 x 67 x 89 mm, 2 mm edges) is fitted from 20k exact samples as a six-chart
radial atlas (:func:`rolling_env.geometry.compact.fit_compact`). The sphere (radius 10 mm:
below the fit's ``max_sphere_radius``, the largest with ``1 + R_s k > 0`` on the fitted
surface, about 12 mm because the spline rings slightly concave beside a 2 mm edge) is spun
about an axis near the box's x axis, so the contact runs round the box over four edges.

- :class:`AtlasRoller` on the fitted atlas against the rigid-body reference of
  ``tests/kinematics/reference_closed.py`` whose contact is the closest point of the
  *fitted* surface, found by Newton's method in a chart (``reference_atlas.py``): the same
  surface, none of the rolling model.
- The same rollout against the reference on the *exact* rounded box (closed-form closest
  point): they differ by the fit's error and what it makes the path drift.
"""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.geometry.compact import fit_compact
from rolling_env.geometry.compact_shapes import compact_object
from rolling_env.kinematics.atlas_rolling import AtlasRoller, contact_view, start_pose

from .reference_atlas import AtlasProjection, ExactProjection
from .reference_closed import simulate

RS = 0.01  # sphere radius (m)
T_FINAL = 5.0  # s
DT = 5e-3  # s: the contact moves <= 0.1 m/s x 5 ms = 0.5 mm, below the 0.67 mm leave margin


@pytest.fixture(scope="module")
def rolled():
    sample = compact_object("box_2mm", 20_000, seed=3)
    fit = fit_compact(sample.points)
    assert fit.quality is not None and fit.quality.max_sphere_radius > 1.1 * RS
    frame = fit.frame
    omega = frame.T @ np.array([9.0, 0.8, 0.5])  # world, rad/s: mostly about the x axis
    roller = AtlasRoller(fit.atlas, RS, DT, method="DOP853", rtol=1e-10, atol=1e-12, frame="world")
    start = fit.surface_points(frame[2][None])[0]  # the middle of the +z face
    pose = start_pose(fit.atlas, start)
    trajectory = roller.rollout(pose, round(T_FINAL / DT), omega)
    view = contact_view(fit.atlas, trajectory.poses[0], RS)
    return sample, fit, omega, trajectory, view


def test_rolls_over_box_edges_as_the_fitted_surface_reference(rolled) -> None:
    _, fit, omega, trajectory, view = rolled
    ref = simulate(
        AtlasProjection(fit.atlas, fit.centre), view.point, view.normal, view.rotation, RS,
        trajectory.t, lambda t: omega, rtol=1e-11, atol=1e-13,
    )  # fmt: skip
    assert ref.gap < 1e-9  # the reference keeps the sphere on the fitted surface
    assert len(trajectory.switches) >= 3
    # both integrate the same surface to ~1e-10 (DOP853 at rtol 1e-10 / 1e-11 over a C^2
    # spline): 1e-6 m leaves room for a rate error of 2e-7 m/s, far below a formula slip
    error = np.linalg.norm(trajectory.point - ref.contact, axis=1)
    assert error.max() < 1e-6, error.max()
    angle = np.linalg.norm(trajectory.rotation - ref.rotation, axis=(1, 2))
    assert angle.max() < 1e-6, angle.max()
    assert trajectory.min_margin > 0.0
    # it went over edges: the contact visited the 2 mm rounded edges (curvature ~500 1/m
    # there: within 2.5 mm of an edge of the exact box, i.e. off every flat face)
    exact_inner = np.array(rolled[0].shape.inner)  # the box is centred on the world axes
    off_faces = np.sum(np.abs(trajectory.point) > exact_inner - 1e-4, axis=1) >= 2
    assert off_faces.sum() > 20


def test_follows_the_exact_box_to_the_fit_accuracy(rolled) -> None:
    """Against the exact rounded box the contact differs by the fit's error (0.05 mm p95
    here) and the drift it causes: the path integrates the surface, so a small error in the
    edges' shape shifts every later contact. Bounded by 1 mm over 5 s (measured ~0.1 mm,
    benchmarks/results/compact.md)."""
    sample, _, omega, trajectory, view = rolled
    shape = sample.shape
    point, normal = shape.closest((view.point + RS * view.normal)[None])
    ref = simulate(
        ExactProjection(shape), point[0], normal[0], view.rotation, RS, trajectory.t,
        lambda t: omega, rtol=1e-11, atol=1e-13,
    )  # fmt: skip
    assert ref.gap < 1e-10
    error = np.linalg.norm(trajectory.point - ref.contact, axis=1)
    assert error.max() < 1e-3, error.max()
