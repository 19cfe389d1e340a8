"""Rolling over the poles of the fitted egg on its blended atlas (issue 23).

The atlas is :func:`rolling_env.geometry.fitted_atlas.atlas_from_fit` of the built-in egg's
fit: the tube and two blended caps that equal the tube where the switches happen. The
reference (tests/kinematics/reference_atlas.py) is a rigid-body simulation whose contact is
the closest point of the sphere's centre on the charts' embeddings (Newton on ``|c - X|``),
with none of Montana's equations, frames or switching rules. Inputs are world-frame.

The 5 s rollouts (about a minute each here, the reference several) are ``slow``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rolling_env.geometry.caps import fit_atlas_charts
from rolling_env.geometry.fitted_atlas import atlas_from_fit
from rolling_env.geometry.objects import builtin_object
from rolling_env.kinematics.atlas_rolling import AtlasRoller, contact_view, start_pose

from .reference_atlas import AtlasProjector, simulate
from .test_atlas_rolling import RS as IDENTITY_RS
from .test_atlas_rolling import _contact_velocities

RS = 0.01  # sphere radius (m): the egg's caps are convex, curvature <= 90 1/m
DT = 0.01  # s: 0.03 m/s x 10 ms = 0.3 mm per step, below the 0.70 mm leave margin
T_FINAL = 5.0


@pytest.fixture(scope="module")
def egg_atlas():
    obj = builtin_object("egg", n_points=20_000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_atlas_charts(obj.points, source="egg")
    return fit, atlas_from_fit(fit)


def _omega(fit) -> np.ndarray:
    """World omega rolling the contact round a meridian (over both poles), tilted."""
    v = 0.5 * sum(fit.tube.v_range)
    tangent, normal, _ = fit.tube.frame(np.array(v))
    return 3.0 * np.cross(tangent, normal) + 0.3 * tangent + 0.15 * normal


def _roll(fit, atlas, t_final: float = T_FINAL):
    v = 0.5 * sum(fit.tube.v_range)
    roller = AtlasRoller(atlas, RS, dt=DT, frame="world")
    pose = start_pose(atlas, fit.tube.point(0.0, v))
    return roller, roller.rollout(pose, round(t_final / DT), _omega(fit))


_ROLLS: dict[str, tuple] = {}


def _default_roll(egg_atlas):
    if "default" not in _ROLLS:
        _ROLLS["default"] = _roll(*egg_atlas)
    return _ROLLS["default"]


@pytest.mark.slow
def test_matches_the_independent_reference_over_both_poles(egg_atlas) -> None:
    fit, atlas = egg_atlas
    _, trajectory = _default_roll(egg_atlas)
    names = [atlas.charts[s.target].name for s in trajectory.switches]
    assert len(names) >= 3 and {"cap-start", "cap-end"} <= set(names)
    start = contact_view(atlas, trajectory.poses[0], RS)
    projector = AtlasProjector(atlas.charts)
    projector.seed(0, trajectory.poses[0].a, trajectory.poses[0].b)
    reference = simulate(
        projector, start.point, start.normal, start.rotation, RS, trajectory.t, _omega(fit),
        rtol=1e-9, atol=1e-11,
    )  # fmt: skip
    assert reference.gap < 1e-9  # the reference keeps its sphere on the surface
    assert {1, 2} <= set(reference.chart.tolist())  # it went over both caps too
    # RK4 at 10 ms (h^4 error ~1e-9 m per unit length on curvatures <= 90 1/m) against
    # DOP853 at rtol 1e-9: both ~1e-8 m; 1e-6 m is the target
    error = np.linalg.norm(trajectory.point - reference.contact, axis=1)
    assert error.max() < 1e-6, error.max()
    angle = np.linalg.norm(trajectory.rotation - reference.rotation, axis=(1, 2))
    assert angle.max() < 1e-6, angle.max()
    assert trajectory.min_margin > 0.0


@pytest.mark.slow
def test_the_path_does_not_depend_on_where_the_switch_happens(egg_atlas) -> None:
    fit, atlas = egg_atlas
    _, trajectory = _default_roll(egg_atlas)
    width = atlas.enter_margin / 0.5  # the overlap band (atlas_from_fit's default fractions)
    other_atlas = atlas.with_margins(0.75 * width, 0.05 * width)
    _, other = _roll(fit, other_atlas)
    times = [s.time for s in trajectory.switches]
    other_times = [s.time for s in other.switches]
    assert len(other_times) == len(times) >= 3
    # the switches moved by several steps (0.15 x the band is ~0.6 mm of path, 2 steps)
    assert min(abs(a - b) for a, b in zip(times, other_times, strict=True)) >= DT
    # same surface where either switches: the same path to RK4's rounding of the chart
    # coordinates (~1e-12 m), far below the 1e-6 m target
    assert np.abs(other.point - trajectory.point).max() < 1e-9
    assert np.abs(other.rotation - trajectory.rotation).max() < 1e-8


def test_no_slip_identity_across_switches(egg_atlas) -> None:
    """Without slip the contact moves alike on the object and on the sphere, just before
    and after a switch into a cap and back (a 1.2 s roll over one pole)."""
    fit, atlas = egg_atlas
    _, trajectory = _roll(fit, atlas, t_final=1.2)
    assert trajectory.switches, "the short roll reaches a cap"
    roller = AtlasRoller(atlas, IDENTITY_RS, dt=DT, frame="world")
    omega = _omega(fit)
    for switch in trajectory.switches:
        k = round(switch.time / DT)
        for pose in trajectory.poses[k - 1 : k + 2]:
            on_object, on_sphere = _contact_velocities(atlas, roller, pose, omega, None)
            np.testing.assert_allclose(on_sphere, on_object, atol=1e-14)  # ~0.06 m/s
