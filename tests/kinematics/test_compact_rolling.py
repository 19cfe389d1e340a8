"""Rolling over the edges of a fitted rounded box (issue 24) against independent references.

The box (72 x 67 x 89 mm, 5 mm edges) is fitted from 20k exact samples as a six-chart
radial atlas (:func:`rolling_env.geometry.compact.fit_compact`). The sphere (radius 10 mm,
below the fit's ``max_sphere_radius`` of about 30 mm, the largest with ``1 + R_s k > 0`` on
the fitted surface) is spun about an axis near the box's long axis, so the contact runs
round the box over its edges (a switch of chart at each).

- :class:`AtlasRoller` on the fitted atlas against the rigid-body reference of
  ``tests/kinematics/reference_atlas.py`` whose contact is the closest point of the
  *fitted* surface, found by Newton's method in the charts' embeddings: the same surface,
  none of the rolling model.
- The same rollout against the reference of ``tests/kinematics/reference_closed.py`` on
  the *exact* rounded box (its closed-form closest point): they differ by the fit's error
  and what it makes the path drift.

The cubic spline's curvature has kinks at its knots, so both sides integrate with
DOP853 (error control resolves them; a fixed RK4 step leaves ~1e-5 m there); that makes
the 5 s rollout of the issue's target slow (``-m slow``, ~4 CPU minutes with its
reference); the default suite rolls its first 0.8 s, over the first edge.
"""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.geometry.compact import fit_compact
from rolling_env.geometry.compact_shapes import compact_object
from rolling_env.kinematics.atlas_rolling import AtlasRoller, contact_view, start_pose

from .reference_atlas import AtlasProjector
from .reference_atlas import simulate as simulate_atlas
from .reference_closed import simulate

RS = 0.01  # sphere radius (m)
DT = 5e-3  # s: the contact moves <= 0.1 m/s x 5 ms = 0.5 mm, below the 0.67 mm leave margin
_ROLLS: dict[float, tuple] = {}


class ExactProjection:
    """``project(c)`` of a shape with a closed-form ``closest(points) -> (point, normal)``
    (the rounded box of :mod:`rolling_env.geometry.compact_shapes`)."""

    def __init__(self, shape) -> None:
        self.shape = shape

    def project(self, c: np.ndarray) -> np.ndarray:
        return self.shape.closest(np.asarray(c, dtype=float)[None])[0][0]


def _rolled(t_final: float):
    if t_final not in _ROLLS:
        sample = compact_object("box_5mm", 20_000, seed=3)
        fit = fit_compact(sample.points)
        assert fit.quality is not None and fit.quality.max_sphere_radius > 2 * RS
        omega = fit.frame.T @ np.array([9.0, 0.8, 0.5])  # world, rad/s: about the long axis
        roller = AtlasRoller(
            fit.atlas, RS, DT, method="DOP853", rtol=1e-9, atol=1e-11, frame="world"
        )
        start = fit.surface_points(fit.frame[2][None])[0]  # the middle of a face
        trajectory = roller.rollout(start_pose(fit.atlas, start), round(t_final / DT), omega)
        view = contact_view(fit.atlas, trajectory.poses[0], RS)
        _ROLLS[t_final] = (sample, fit, omega, trajectory, view)
    return _ROLLS[t_final]


def _check_against_fitted_reference(t_final: float, min_switches: int) -> None:
    sample, fit, omega, trajectory, view = _rolled(t_final)
    projector = AtlasProjector(fit.atlas.charts)
    projector.seed(trajectory.poses[0].chart, trajectory.poses[0].a, trajectory.poses[0].b)
    ref = simulate_atlas(
        projector, view.point, view.normal, view.rotation, RS, trajectory.t, omega,
        rtol=1e-10, atol=1e-12,
    )  # fmt: skip
    # the reference keeps the sphere on the fitted surface to its own integration error
    # (~1e-8 m: DOP853 error control across the spline's curvature kinks)
    assert ref.gap < 1e-7
    assert len(trajectory.switches) >= min_switches
    # both integrate the same surface to ~1e-9 relative (DOP853 at rtol 1e-9 / 1e-10):
    # 1e-6 m leaves room for a rate error of 2e-7 m/s, far below any formula slip
    error = np.linalg.norm(trajectory.point - ref.contact, axis=1)
    assert error.max() < 1e-6, error.max()
    angle = np.linalg.norm(trajectory.rotation - ref.rotation, axis=(1, 2))
    assert angle.max() < 1e-6, angle.max()
    assert trajectory.min_margin > 0.0
    # it went over edges: the contact was on the rounded edges (within 5 mm of two faces'
    # planes of the exact box, i.e. off every flat face) at some samples
    exact_inner = np.array(sample.shape.inner)  # the box is centred on the world axes
    off_faces = np.sum(np.abs(trajectory.point) > exact_inner - 1e-4, axis=1) >= 2
    assert off_faces.sum() > 5 * min_switches


def test_rolls_over_a_box_edge_as_the_fitted_surface_reference() -> None:
    _check_against_fitted_reference(0.8, 1)


@pytest.mark.slow  # 5 s of rolling: ~75 s CPU for the model, more for its reference
def test_rolls_5s_over_box_edges_as_the_fitted_surface_reference() -> None:
    _check_against_fitted_reference(5.0, 3)


def test_follows_the_exact_box_to_the_fit_accuracy() -> None:
    """Against the exact rounded box the contact differs by the fit's error (0.034 mm p95
    here) and the drift it causes: the path integrates the surface, so a small error in the
    edges' shape shifts every later contact, and on the edge itself the contact is where
    the normal points at the sphere's centre, so a normal off by ``delta`` moves it by about
    ``(R_s + 5 mm) delta``. Bounded by 1 mm over the first edge (measured 0.52 mm)."""
    sample, _, omega, trajectory, view = _rolled(0.8)
    shape = sample.shape
    point, normal = shape.closest((view.point + RS * view.normal)[None])
    ref = simulate(
        ExactProjection(shape), point[0], normal[0], view.rotation, RS, trajectory.t,
        lambda t: omega, rtol=1e-11, atol=1e-13,
    )  # fmt: skip
    assert ref.gap < 1e-10
    error = np.linalg.norm(trajectory.point - ref.contact, axis=1)
    assert error.max() < 1e-3, error.max()
