"""Rolling from one branch over the junction into another (issue 24).

The atlas is :func:`rolling_env.geometry.branch_atlas.atlas_from_branches` of the
procedural Y (20k points, 0.5 mm noise): three tubes, three blended leaf caps and the six
junction faces, every switch in a band where the two charts are the same surface. The
sphere starts on an arm's tube 45 mm from the node, rolls along the arm over the top of the
junction (+x, +z, -x faces) into the stem's tube. The reference
(``tests/kinematics/reference_atlas.py``) is a rigid-body simulation whose contact is the
closest point of the sphere's centre on the charts' embeddings, with none of Montana's
equations, frames or switching rules. Inputs are world-frame.

The sphere radius: the fitted junction's most concave principal curvature is about
-920 1/m in the crotch between the arms (the exact surface's is -490 1/m), so the largest
sphere with ``1 + R_s k > 0`` over the whole junction is about 1.08 mm; ``R_s`` = 1 mm is
admissible everywhere (the path itself stays on the convex top).

The numpy junction chart solves a ray onto a tube per evaluation, so these are slow: the
default test rolls 0.8 s (over the first switch, tube -> junction), the 5 s one is
``slow`` (about 2 minutes for the roller, 10+ for its reference on a loaded machine).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rolling_env.geometry.branch_atlas import atlas_from_branches
from rolling_env.geometry.branch_fit import fit_branches
from rolling_env.geometry.branch_shapes import branched_object
from rolling_env.kinematics.atlas_rolling import AtlasRoller, contact_view, start_pose

from .reference_atlas import AtlasProjector, simulate

RS = 0.001  # sphere radius (m): below the fitted junction's admissible 1.08 mm
DT = 0.01  # s, 2 substeps: the contact moves 16 mm/s, 0.08 mm per substep (leave 0.35 mm)
OMEGA = 16.0  # rad/s
_ROLLS: dict[float, tuple] = {}


@pytest.fixture(scope="module")
def y_atlas():
    obj = branched_object("y", "mixed", seed=1, n_points=20_000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_branches(obj.points)
    return atlas_from_branches(fit)


def _start_and_omega(ba) -> tuple[np.ndarray, np.ndarray]:
    """A point on the first arm's top (+ the branches' plane normal) 15 % into its trusted
    range from the junction, and the world omega rolling the contact towards the node."""
    plan = ba.junctions[0]
    end = plan.ends[0]
    chart = ba.tubes[end.branch]
    lo, hi = chart.trusted
    v = lo + 0.15 * (hi - lo) if end.side == 0 else hi - 0.15 * (hi - lo)
    normal = plan.charts[4].frame[2]  # the +z face's axis: normal to the branches' plane
    above = end.tube.axis_point(np.array([v]))[0] + 0.05 * normal
    start = chart.embedding_derivatives(*chart.inverse(above)).x
    omega = OMEGA * np.cross(-end.axis, normal) + 0.05 * OMEGA * normal
    return start, omega


def _rolled(ba, t_final: float):
    if t_final not in _ROLLS:
        start, omega = _start_and_omega(ba)
        roller = AtlasRoller(ba.atlas, RS, dt=DT, substeps=2, frame="world")
        trajectory = roller.rollout(start_pose(ba.atlas, start), round(t_final / DT), omega)
        _ROLLS[t_final] = (omega, trajectory)
    return _ROLLS[t_final]


def _check(ba, t_final: float, charts: set[str]) -> None:
    assert ba.max_sphere_radius > RS
    omega, trajectory = _rolled(ba, t_final)
    atlas = ba.atlas
    names = [atlas.charts[s.target].name for s in trajectory.switches]
    assert charts <= {atlas.charts[trajectory.poses[0].chart].name, *names}, names
    start = contact_view(atlas, trajectory.poses[0], RS)
    projector = AtlasProjector(atlas.charts)
    projector.seed(trajectory.poses[0].chart, trajectory.poses[0].a, trajectory.poses[0].b)
    reference = simulate(
        projector, start.point, start.normal, start.rotation, RS, trajectory.t, omega,
        rtol=1e-10, atol=1e-12,
    )  # fmt: skip
    error = np.linalg.norm(trajectory.point - reference.contact, axis=1)
    angle = np.linalg.norm(trajectory.rotation - reference.rotation, axis=(1, 2))
    print(  # the figures of benchmarks/results/branches.md (pytest -s shows them)
        f"Y junction {t_final} s: switches {names}, contact error max {error.max():.2e} m, "
        f"rotation error max {angle.max():.2e}, min margin {trajectory.min_margin:.2e} m, "
        f"reference gap {reference.gap:.2e} m"
    )
    # the reference keeps its sphere on the surface to its own integration error (DOP853
    # at rtol 1e-10; measured 4.5e-9 m over 5 s)
    assert reference.gap < 1e-7
    # RK4 at 5 ms substeps against DOP853 at rtol 1e-10: the 1e-6 m (measured
    # 7.2e-7 m over 5 s with one 10 ms substep)
    assert error.max() < 1e-6, error.max()
    # orientation (Frobenius): RK4's truncation on a fast spin (0.08 rad per substep) over
    # C^2 splines (the order drops at their knots); measured 1.0e-3 with one 10 ms substep
    assert angle.max() < 2e-4, angle.max()
    assert trajectory.min_margin > 0.0


def test_rolls_from_an_arm_into_the_junction_as_the_reference(y_atlas) -> None:
    _check(y_atlas, 0.8, {"tube-0", "junction-0+x"})


@pytest.mark.slow  # 5 s of rolling: minutes for the model, more for its reference
def test_rolls_5s_from_an_arm_over_the_junction_into_the_stem(y_atlas) -> None:
    _check(y_atlas, 5.0, {"tube-0", "junction-0+x", "junction-0+z", "tube-1"})
