"""Real-scan failure modes (issue 12): caps, the quality gate, refusals naming the cause."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from rolling_env.errors import (
    BranchingError,
    CompactObjectError,
    FitQualityError,
    FitQualityWarning,
    LoopError,
)
from rolling_env.geometry import fit_surface, load_points
from rolling_env.geometry.objects import procedural_object
from rolling_env.geometry.report import FitReport

from .shapes import closed_torus, l_tube, open_cone, open_cone_distance

MM = 1e-3
DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
CAN = DATA / "ycb_masterchefcan" / "scan.obj"
DRILL = DATA / "ycb_powerdrill" / "scan.obj"
BOX = DATA / "ycb_gelatinbox" / "scan.obj"


@pytest.fixture(scope="session")
def flat_ended_fits():
    """Procedural can, bottle and spray can (0.5 mm noise, outliers) and their fits."""
    fits = {}
    for name in ("can", "bottle", "spray_can"):
        points, truth = procedural_object(name, n_points=12_000, seed=1)
        fits[name] = (points, truth, fit_surface(points, source=name))
    return fits


@pytest.mark.parametrize("name", ["can", "bottle", "spray_can"])
def test_flat_ended_objects_fit_within_targets(flat_ended_fits, name):
    _, truth, surface = flat_ended_fits[name]
    distance = truth.distance(surface.sample(96, 96))
    assert distance.mean() < 0.3 * MM
    assert np.percentile(distance, 95) < 1.0 * MM
    report = surface.report
    assert report.quality_passed
    assert report.lateral_coverage >= 0.9
    assert report.error_p95 < 1.0 * MM
    # The skeleton is inside the object over the fitted range and never far outside at the
    # ends (the curve stops at the lids: within 3 noise deviations of them).
    v = np.linspace(*surface.v_range, 200)
    assert np.all(truth.inside(surface.axis_point(v)))
    ends = surface.curve.position(np.array([0.0, surface.curve.length]))
    assert np.all(ends[:, 0] > -2.0 * MM) and np.all(ends[:, 0] < truth.length + 2.0 * MM)
    assert np.all(np.hypot(ends[:, 1], ends[:, 2]) < 2.0 * MM)
    # Lids are detected as caps, not fitted: the fitted range stops at the side wall.
    assert report.cap_fraction > 0.02


def test_report_carries_the_quality_figures(flat_ended_fits):
    report = flat_ended_fits["can"][2].report
    data = json.loads(report.to_json())
    for key in ("residual_mean", "residual_p95", "residual_max", "lateral_coverage"):
        assert key in data and data[key] > 0
    assert len(data["slice_error_p95"]) == len(data["slice_v"])
    text = str(report)
    assert "quality: residual mean" in text and "worst slices" in text
    assert str(FitReport.from_json(report.to_json())) == text


@pytest.mark.skipif(not CAN.is_file(), reason=f"YCB master chef can not found at {CAN}")
def test_ycb_can_side_wall_without_lids():
    trimesh = pytest.importorskip("trimesh")

    from rolling_env.geometry.objects import mesh_distance

    surface = fit_surface(load_points(CAN, n_points=10_000), source="can")
    mesh = trimesh.load_mesh(CAN, process=False)
    distance = mesh_distance(
        surface.sample(96, 96), np.asarray(mesh.vertices), np.asarray(mesh.faces)
    )
    assert distance.mean() < 0.3 * MM
    assert np.percentile(distance, 95) < 1.0 * MM
    assert surface.report.lateral_coverage >= 0.9
    assert 0.13 < surface.skeleton_length < 0.15  # the can is 140 mm tall: no bend into a lid


@pytest.mark.skipif(not DRILL.is_file(), reason=f"YCB power drill not found at {DRILL}")
def test_ycb_drill_refused_as_branched():
    with pytest.raises(BranchingError, match=r"side branch of [0-9.]+ mm.*leaves the main path"):
        fit_surface(load_points(DRILL, n_points=10_000))


@pytest.mark.skipif(not BOX.is_file(), reason=f"YCB gelatin box not found at {BOX}")
def test_ycb_box_refused_as_compact():
    with pytest.raises(CompactObjectError, match=r"not elongated.*aspect ratio"):
        fit_surface(load_points(BOX, n_points=10_000))


def test_procedural_box_refused_as_compact():
    points, _ = procedural_object("box", n_points=10_000)
    with pytest.raises(CompactObjectError, match=r"aspect ratio 0\.9\d.*need >= 1\.15"):
        fit_surface(points)


def test_torus_refused_as_a_loop():
    with pytest.raises(LoopError, match=r"loop of 3\d\d\.\d mm.*cut the loop open"):
        fit_surface(closed_torus(10_000))


def test_open_cone_is_refused_or_right():
    # Issue 16 saw an open cone fitted wrongly (half invalid, 27 % of points > 5 mm off). A
    # funnel is a surface of revolution: it may be fitted, but then it must be right, as
    # measured against the exact cone, and the report must agree with that measurement.
    points = open_cone(10_000)
    try:
        surface = fit_surface(points)
    except (CompactObjectError, FitQualityError):
        return
    distance = open_cone_distance(surface.sample(96, 96).reshape(-1, 3))
    assert distance.mean() < 0.3 * MM
    assert np.percentile(distance, 95) < 1.0 * MM
    assert surface.report.lateral_coverage >= 0.9
    assert surface.report.error_p95 < 1.0 * MM


def test_l_tube_is_gated_with_region_and_cause():
    points = l_tube(12_000)
    with pytest.raises(
        FitQualityError, match=r"worst at v = .*likely cause: the skeleton turns"
    ) as info:
        fit_surface(points)
    assert info.value.quality.error_max > 1.0 * MM
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        surface = fit_surface(points, strict=False)
    assert any(issubclass(w.category, FitQualityWarning) for w in caught)
    assert not surface.report.quality_passed
    assert any("below the thresholds" in note for note in surface.report.notes)


def test_gate_catches_a_wrong_surface(flat_ended_fits):
    # A surface that is right for one object is wrong for another: measured, not assumed.
    from rolling_env.geometry.quality import measure

    points, _, surface = flat_ended_fits["bottle"]
    shifted = points + np.array([0.0, 0.003, 0.0])
    caps = np.zeros(len(shifted), bool)
    quality = measure(surface, shifted, caps, 5e-4, np.array(surface.report.slice_v),
                      np.full(48, 0.03))  # fmt: skip
    assert quality.error_p95 > 2.0 * MM
    assert quality.coverage < 0.8


def test_residual_is_the_distance_along_the_normal(flat_ended_fits):
    # Exact surface points of the bottle moved by 1 mm along the exact normal of the
    # surface of revolution: the first-order residual must read 1 mm on the cylindrical
    # body and on the sloping shoulder alike (the slope correction |grad| at work).
    from rolling_env.geometry.objects import REVOLVED_SHAPES
    from rolling_env.geometry.quality import residuals

    _, _, surface = flat_ended_fits["bottle"]
    profile = REVOLVED_SHAPES["bottle"].profile
    rng = np.random.default_rng(0)
    for lo, hi in ((0.03, 0.12), (0.15, 0.175)):  # body, shoulder
        x = rng.uniform(lo, hi, 500)
        theta = rng.uniform(0, 2 * np.pi, 500)
        slope = (profile(x + 1e-6) - profile(x - 1e-6)) / 2e-6
        r = profile(x)
        radial = np.stack([np.zeros_like(x), np.cos(theta), np.sin(theta)], axis=1)
        normal = np.stack([-slope, np.cos(theta), np.sin(theta)], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        on_surface = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1) + r[:, None] * radial
        _, base = residuals(surface, on_surface)
        _, moved = residuals(surface, on_surface + 1e-3 * normal)
        np.testing.assert_allclose(moved - base, 1e-3, atol=0.03e-3)
        if lo > 0.14:
            assert np.median(np.abs(slope)) > 0.3  # the shoulder really slopes


def test_lids_are_cap_points():
    from rolling_env.geometry.quality import cap_mask, point_normals

    points, truth = procedural_object("can", n_points=8000, noise=0.0002, outlier_fraction=0.0)
    tangent = np.tile([1.0, 0.0, 0.0], (len(points), 1))
    caps = cap_mask(point_normals(points), tangent)
    on_lid = (points[:, 0] < 0.0005) | (points[:, 0] > truth.length - 0.0005)
    on_lid &= np.hypot(points[:, 1], points[:, 2]) < 0.045
    on_wall = (np.abs(points[:, 0] - 0.07) < 0.06) & (np.hypot(points[:, 1], points[:, 2]) > 0.05)
    assert caps[on_lid].mean() > 0.98
    assert caps[on_wall].mean() < 0.01


def test_flat_ended_object_with_a_scan_hole():
    # A 35-degree hole over the middle 60 % of the bottle (one side never seen): bridged,
    # still accurate, and the report shows the unsupported part of the surface.
    points, truth = procedural_object("bottle", n_points=12_000, seed=2, missing_patch=True)
    surface = fit_surface(points)
    distance = truth.distance(surface.sample(64, 64))
    assert distance.mean() < 0.3 * MM
    assert np.percentile(distance, 95) < 1.0 * MM
    assert 0.8 < surface.report.surface_support < 0.95


def test_truth_slice_errors_locate_a_bump_of_the_exact_surface(banana_fit):
    # The ground-truth counterpart of the gate's per-slice error (benchmarks/
    # bench_random_shapes.py judges the gate with it) must put a known error in the right
    # slice and measure its size: the fitted banana against its exact surface, then against
    # the exact surface with a 2 mm radial bump (sd 1.5 mm along the axis) at one slice.
    from rolling_env._optional import available
    from rolling_env.geometry.objects import GroundTruth, TubeShape
    from rolling_env.geometry.quality import truth_slice_errors

    # Exact point-to-mesh distances (without open3d, each mesh is sampled afresh, so far
    # slices would differ by the sampling, not by the bump).
    if not available("open3d"):  # not installed, or (no libusb-1.0-0) not importable
        pytest.skip("exact distances need open3d (the [open3d] extra)")
    obj, surface = banana_fit
    shape = obj.truth.shape
    slice_v = np.array(surface.report.slice_v)
    outside = surface.v_range[1] + 0.05
    positions = np.append(slice_v, outside)  # a slice beyond the fitted range reads NaN
    plain = np.array(truth_slice_errors(surface, obj.truth, positions, n_u=64))
    assert np.all(np.isnan(plain[:, -1]))
    inside = (slice_v >= surface.v_range[0]) & (slice_v <= surface.v_range[1])
    assert np.all(plain[:, :-1][:, inside] < 0.6 * MM)  # a good fit: under the gate's floor

    middle = int(np.flatnonzero(inside)[inside.sum() // 2])
    s = np.linspace(0.0, shape.length, 20_001)
    s0 = s[
        np.argmin(
            np.linalg.norm(shape.centreline(s)[0] - surface.axis_point(slice_v[middle]), axis=1)
        )
    ]
    height, width = 2.0 * MM, 1.5 * MM

    def bumped(ss, theta):
        return shape.radius(ss, theta) + height * np.exp(-0.5 * ((ss - s0) / width) ** 2)

    truth = GroundTruth(TubeShape("bumped", shape.length, shape.bend_radius, bumped))
    bump = np.array(truth_slice_errors(surface, truth, positions, n_u=64))
    # Both directions see the bump at its slice: about its height (the fit's own error and
    # the slope of the bump's flanks make the difference) ...
    assert np.all(bump[:, middle] > 0.8 * height)
    assert np.all(bump[:, middle] < height + plain[:, middle] + 0.1 * MM)
    # ... and slices two or more away (>= 7.7 mm, 5 sd) are unchanged.
    far = np.abs(np.arange(slice_v.size) - middle) >= 2
    np.testing.assert_allclose(bump[:, :-1][:, far], plain[:, :-1][:, far], atol=1e-6)
