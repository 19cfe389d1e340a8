"""The branched fit as one atlas: leaf caps, junction charts (issue 24).

Checked against independent things: finite differences of the junction chart's jets, the
tube itself where the junction chart claims to equal it, the exact surface of the
procedural shapes (accuracy, coverage, concavity), and a least-squares line meeting point
with a known answer.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from rolling_env.errors import AtlasError, GeometryError
from rolling_env.geometry.blended_cap import step_jet
from rolling_env.geometry.branch_atlas import atlas_from_branches
from rolling_env.geometry.branch_fit import fit_branches
from rolling_env.geometry.branch_shapes import branched_object
from rolling_env.geometry.branching import lines_meet
from rolling_env.geometry.cap_quality import atlas_accuracy
from rolling_env.geometry.junction import axis_frame, cos_jet, plan_end, plan_junction, weight_jet


def _branched_atlas(name: str):
    obj = branched_object(name, "mixed", seed=1, n_points=20_000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_branches(obj.points)
    return obj, atlas_from_branches(fit)


@pytest.fixture(scope="module")
def y_atlas():
    return _branched_atlas("y")


def _fd_jet(f, a: float, b: float, h: float):
    """Central differences of ``f(a, b)`` (scalar or vector): value, d/da, d/db, d2/da2,
    d2/dadb, d2/db2."""
    f0 = f(a, b)
    fa = (f(a + h, b) - f(a - h, b)) / (2 * h)
    fb = (f(a, b + h) - f(a, b - h)) / (2 * h)
    faa = (f(a + h, b) - 2 * f0 + f(a - h, b)) / h**2
    fbb = (f(a, b + h) - 2 * f0 + f(a, b - h)) / h**2
    fab = (f(a + h, b + h) - f(a + h, b - h) - f(a - h, b + h) + f(a - h, b - h)) / (4 * h * h)
    return f0, fa, fb, faa, fab, fbb


def test_lines_meet_recovers_a_known_point() -> None:
    rng = np.random.default_rng(0)
    point = np.array([0.01, -0.02, 0.03])
    directions = rng.normal(size=(3, 3))
    anchors = point + rng.uniform(0.02, 0.1, (3, 1)) * directions
    np.testing.assert_allclose(lines_meet(anchors, directions), point, atol=1e-15)
    with pytest.raises(GeometryError, match="parallel"):
        lines_meet(anchors, np.tile(directions[:1], (3, 1)))
    # a tie to an anchor keeps parallel lines (a T's bar) determined
    tied = lines_meet(anchors[:2], np.tile(directions[:1], (2, 1)), point, 1e-3)
    assert np.all(np.isfinite(tied))
    with pytest.raises(GeometryError, match="two or more"):
        lines_meet(anchors[:1], directions[:1])


def test_cos_and_weight_jets_match_finite_differences() -> None:
    frame = axis_frame(np.array([0.2, -0.3, 1.0]))
    d = np.array([0.6, 0.0, 0.8])
    a, b = np.array(0.3), np.array(-0.2)

    def cos(a_, b_):
        w = frame[2] + a_ * frame[0] + b_ * frame[1]
        return float(w @ d / np.linalg.norm(w))

    # h = 1e-4: the truncation error ~h^2 f''' ~ 1e-8 dominates the rounding ~1e-16 / h^2
    expected = _fd_jet(cos, 0.3, -0.2, 1e-4)
    np.testing.assert_allclose(cos_jet(frame, d, a, b), expected, rtol=0, atol=1e-6)
    # the weight at a point inside the blend (between cos_bot and cos_top)
    c0 = cos(0.3, -0.2)
    lo, hi = c0 + 0.05, c0 - 0.05

    def weight(a_, b_):
        return float(step_jet((lo - cos(a_, b_)) / (lo - hi))[0])

    got = weight_jet(cos_jet(frame, d, a, b), lo, hi)
    # the step over a 0.1 wide interval has k-th derivatives ~10^k: the truncation error
    # h^2 f^(4) / 12 of the second differences is ~1e-5 of their value
    np.testing.assert_allclose(got, _fd_jet(weight, 0.3, -0.2, 1e-4), rtol=1e-5, atol=1e-8)


def test_every_leaf_and_junction_is_charted(y_atlas) -> None:
    _, ba = y_atlas
    names = [c.name for c in ba.atlas.charts]
    assert [n for n in names if n.startswith("tube")] == ["tube-0", "tube-1", "tube-2"]
    assert len([n for n in names if n.startswith("cap")]) == 3  # one per leaf
    assert len([n for n in names if n.startswith("junction-0")]) == 6
    assert not ba.refused
    # the node where the branch axes meet is near the true junction (the origin): well
    # within a branch radius (10-16 mm); the decomposition's estimate was 6 mm off
    assert np.linalg.norm(ba.junctions[0].centre) < 2e-3
    # hysteresis below every overlap band (the atlas's switching needs enter + leave < W)
    width = min(ba.overlaps.values())
    assert ba.atlas.enter_margin + ba.atlas.leave_margin < width


def test_junction_jet_matches_finite_differences_in_the_blend(y_atlas) -> None:
    _, ba = y_atlas
    plan = ba.junctions[0]
    end = plan.ends[0]
    theta = 0.5 * (end.theta_bot + end.theta_top)  # inside the blend: spline, tube and W
    direction = math.cos(theta) * end.axis + math.sin(theta) * end.ray.frame[1]
    chart = max(plan.charts, key=lambda c: float(c.frame[2] @ direction))
    a0, b0 = (float(x) for x in chart.inverse(plan.centre + direction))

    def point(a, b):
        return chart.embedding_derivatives(a, b).x

    jet = chart.embedding_derivatives(a0, b0)
    fd = _fd_jet(point, a0, b0, 1e-4)
    # h = 1e-4 (gnomonic): first differences err by ~h^2 |X'''| ~ 1e-8 m; the splines are
    # C^2 only (X''' jumps at their knots), so second differences err by up to ~h |jump| /
    # |X''| ~ 1e-5 relative (rounding ~1e-17 / h^2 ~ 1e-9 m is below both)
    for k, got in enumerate(jet):
        scale = 5e-8 if k < 3 else 1e-5 * float(np.abs(fd[k]).max())
        np.testing.assert_allclose(got, fd[k], rtol=0, atol=scale)


def test_junction_equals_the_tube_in_the_overlap(y_atlas) -> None:
    """Where both are trusted (theta_min..theta_bot) the junction face is the tube itself:
    the point, normal and curvature agree to the ray solve's rounding."""
    _, ba = y_atlas
    plan = ba.junctions[0]
    for end in plan.ends:
        tube = ba.tubes[end.branch]
        theta = end.theta_min + 0.5 * (end.theta_bot - end.theta_min)
        for phi in np.linspace(0.0, 2 * math.pi, 7, endpoint=False):
            d = math.cos(theta) * end.axis + math.sin(theta) * (
                math.cos(phi) * end.ray.frame[0] + math.sin(phi) * end.ray.frame[1]
            )
            chart = max(plan.charts, key=lambda c: float(c.frame[2] @ d))
            a, b = chart.inverse(plan.centre + d)
            x = chart.embedding_derivatives(a, b).x
            u, v = tube.inverse(x)
            assert np.linalg.norm(tube.embedding_derivatives(u, v).x - x) < 1e-12
            # both charts hold it: it is in the overlap band
            assert float(chart.margin(a, b)) > 0.0 and float(tube.margin(u, v)) > 0.0


def test_junction_faces_agree_on_shared_directions(y_atlas) -> None:
    _, ba = y_atlas
    charts = ba.junctions[0].charts
    rng = np.random.default_rng(3)
    checked = 0
    for d in rng.normal(size=(400, 3)):
        d /= np.linalg.norm(d)
        holders = [c for c in charts if float(c.margin(*c.inverse(c.centre + d))) > 0.0]
        if len(holders) < 2:
            continue
        points = [c.embedding_derivatives(*c.inverse(c.centre + d)).x for c in holders]
        assert np.ptp(np.array(points), axis=0).max() < 1e-12
        checked += 1
    assert checked > 20


@pytest.mark.parametrize("name", ["y", pytest.param("t", marks=pytest.mark.slow)])
def test_closed_atlas_meets_the_issue_targets(name, y_atlas) -> None:
    """>= 98 % of the true area within 1 mm of a chart; mean < 0.3 mm, p95 < 1 mm (the
    issue's targets; 0.5 mm noise, 20k points). Measured: y 100 % / 0.055 / 0.18 mm."""
    obj, ba = y_atlas if name == "y" else _branched_atlas(name)
    report = atlas_accuracy(ba, obj.truth, n_samples=20_000)
    assert report.coverage >= 0.98, report.coverage
    assert report.mean < 3e-4 and report.p95 < 1e-3, (report.mean, report.p95)
    junction = [row for row in report.charts if row.name.startswith("junction")]
    assert junction and junction[0].p95 < 1e-3


def test_the_saddle_is_found_and_reported(y_atlas) -> None:
    """The crotch between the Y's arms is concave (the exact surface's most concave
    curvature there is -490 1/m: a sphere above 2 mm cannot roll through it); the junction
    chart finds a concave region there and the largest admissible sphere radius."""
    obj, ba = y_atlas
    curvature = ba.curvature[0]
    assert curvature.min_curvature < -200.0 and curvature.concave_area > 0.0
    assert ba.max_sphere_radius == pytest.approx(-1.0 / curvature.min_curvature)
    plan = ba.junctions[0]
    # the most concave place lies on the true surface's concave part: in the crease
    # between two limbs, within the blend's reach (6 mm) of both
    limbs = obj.truth.shape.limbs
    distances = sorted(float(limb.distance(curvature.where[None])[0]) for limb in limbs)
    assert distances[1] < 6e-3
    # a sphere a little larger than admitted is singular somewhere there, a smaller one not
    assert curvature.singular_area(plan, 1.2 * ba.max_sphere_radius) > 0.0
    assert curvature.singular_area(plan, 0.9 * ba.max_sphere_radius) == 0.0


def test_bad_margins_are_refused(y_atlas) -> None:
    _, ba = y_atlas
    with pytest.raises(AtlasError, match="leave_fraction"):
        atlas_from_branches(ba.fit, enter_fraction=0.2, leave_fraction=0.3)


def test_a_junction_needs_two_tubes_and_room_for_its_blend(y_atlas) -> None:
    _, ba = y_atlas
    tube = ba.fit.tubes[0].surface
    points = ba.fit.cloud[:100]
    with pytest.raises(AtlasError, match="1 fitted tube"):
        plan_junction(0, [(0, 0, tube)], points, np.zeros(3))
    # a node far beyond the tube's end sees its end section almost along the axis: no
    # room for a blend, refused naming the angles
    plan = ba.junctions[0]
    end = plan.ends[0]
    far = plan.centre - 0.5 * end.axis
    with pytest.raises(AtlasError, match="no room for a blend"):
        plan_end(end.branch, end.side, end.tube, far, 8.0, 6.0)
