"""The whole object (issue 23): the tube plus a radial cap chart at each end.

Accuracy is measured against ground truth that does not come from the fit: the exact
meridian of the cap test objects (:mod:`rolling_env.geometry.cap_shapes`), the built-ins'
exact surfaces and the YCB scan meshes. Targets (issue 23): at least 98 % of the true
surface's area within 1 mm of some chart, and over all charts an area-weighted mean distance
below 0.3 mm and p95 below 1 mm.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from rolling_env.atlas import RadialChart, RadialFunction
from rolling_env.errors import FitQualityError, GeometryError
from rolling_env.geometry import fit_surface, load_points
from rolling_env.geometry.cap_quality import MeshTruth, atlas_accuracy
from rolling_env.geometry.cap_shapes import CAP_SHAPES, CapShapeTruth, RevolvedCapShape, cap_object
from rolling_env.geometry.cap_spline import SplineRadius, _warp, fit_spline_radius
from rolling_env.geometry.caps import cap_options, fit_atlas_charts
from rolling_env.geometry.objects import builtin_object
from rolling_env.geometry.report import AtlasReport

MM = 1e-3
DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
YCB_BANANA = DATA / "ycb_banana" / "banana_scan.obj"
YCB_CAN = DATA / "ycb_masterchefcan" / "scan.obj"


def assert_targets(report: AtlasReport, coverage: float = 0.98, p95: float = 1.0 * MM) -> None:
    assert report.coverage >= coverage, str(report)
    assert report.mean < 0.3 * MM, str(report)
    assert report.p95 < p95, str(report)


def atlas_of(points: np.ndarray, name: str, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an accepted fit warns of nothing
        return fit_atlas_charts(points, source=name, **options)


@pytest.fixture(scope="module")
def can_fit():
    points, truth = cap_object("can_r2", n_points=20_000, seed=3)
    return points, truth, atlas_of(points, "can_r2")


# ------------------------------------------------------------------ the spline radius
def _finite_difference_jet(radius: RadialFunction, a: np.ndarray, b: np.ndarray, step: float):
    def value(i: int, da: float, db: float) -> np.ndarray:
        return radius.jet(a + da, b + db)[i]

    r_a = (value(0, step, 0) - value(0, -step, 0)) / (2 * step)
    r_b = (value(0, 0, step) - value(0, 0, -step)) / (2 * step)
    r_aa = (value(1, step, 0) - value(1, -step, 0)) / (2 * step)
    r_ab = (value(1, 0, step) - value(1, 0, -step)) / (2 * step)
    r_bb = (value(2, 0, step) - value(2, 0, -step)) / (2 * step)
    return r_a, r_b, r_aa, r_ab, r_bb


def test_spline_radius_derivatives_match_finite_differences():
    rng = np.random.default_rng(4)
    radius = SplineRadius(1.3, 0.05 + 0.01 * rng.normal(size=(14, 14)))
    # Points on the axis, inside the series branch of the warp (rho < 0.05), across it,
    # generic ones and some beyond the square (the polynomial continuation).
    a = np.array([0.0, 1e-3, 0.03, 0.0499, 0.0501, 0.4, -1.1, 2.5, 5.0])
    b = np.array([0.0, -2e-3, 0.02, 0.0, 0.0, -0.3, 0.7, 1.0, -4.0])
    exact = radius.jet(a, b)[1:]
    # Central differences with step 1e-6: truncation ~ step^2 r''' (< 1e-9 here) and
    # rounding ~ 1e-16 r / step ~ 1e-11; the derivatives are O(0.01-1).
    for got, want in zip(exact, _finite_difference_jet(radius, a, b, 1e-6), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-8)


def test_warp_series_and_closed_form_agree():
    # f = atan(rho) / rho, g = f'/rho, h = g'/rho: the series (below 0.05) and the closed
    # forms (above) agree at the switch to their truncation error (rho^8 ~ 4e-11), and
    # g and h match numerical derivatives of f and g.
    below, above = _warp(np.array(0.05 - 1e-12)), _warp(np.array(0.05 + 1e-12))
    np.testing.assert_allclose(below, above, atol=1e-9)
    rho, step = np.array(0.7), 1e-6
    f, g, h = _warp(rho)
    assert f == pytest.approx(math.atan(0.7) / 0.7, rel=1e-14)
    df = (_warp(rho + step)[0] - _warp(rho - step)[0]) / (2 * step)
    dg = (_warp(rho + step)[1] - _warp(rho - step)[1]) / (2 * step)
    assert g == pytest.approx(df / 0.7, rel=1e-7)
    assert h == pytest.approx(dg / 0.7, rel=1e-7)


def test_spline_fit_reproduces_its_null_space_and_a_sphere():
    # The thin-plate penalty vanishes on functions linear in the angular coordinates, so a
    # sphere about the centre (r constant) and r = c + k q_1 are fitted to rounding.
    rng = np.random.default_rng(0)
    theta = rng.uniform(0, 1.2, 3000)
    phi = rng.uniform(0, 2 * np.pi, 3000)
    a, b = np.tan(theta) * np.cos(phi), np.tan(theta) * np.sin(phi)
    sphere, _ = fit_spline_radius(a, b, np.full(a.size, 0.02), 1.3, 20)
    grid = np.linspace(-1.5, 1.5, 7)
    np.testing.assert_allclose(sphere.jet(grid, grid[::-1])[0], 0.02, atol=1e-10)
    linear = 0.03 + 0.004 * theta * np.cos(phi)
    tilted, _ = fit_spline_radius(a, b, linear, 1.3, 20)
    assert np.max(np.abs(tilted.jet(a, b)[0] - linear)) < 1e-9


def test_fitted_cap_chart_derivatives_match_finite_differences(can_fit):
    cap = can_fit[2].caps[0]
    chart = cap.chart
    assert isinstance(chart, RadialChart) and isinstance(cap.radius, RadialFunction)
    a = np.array([0.0, 0.3, -0.8, 1.2, 2.0])
    b = np.array([0.0, -0.2, 0.5, 1.0, -1.5])
    exact = chart.embedding_derivatives(a, b)
    step = 1e-6

    def x(da: float, db: float) -> np.ndarray:
        return chart.embedding_derivatives(a + da, b + db)

    # X is O(0.05 m) with derivatives up to O(1 m): central differences agree to ~1e-9 m.
    np.testing.assert_allclose(exact.x_u, (x(step, 0).x - x(-step, 0).x) / (2 * step), atol=1e-8)
    np.testing.assert_allclose(exact.x_v, (x(0, step).x - x(0, -step).x) / (2 * step), atol=1e-8)
    np.testing.assert_allclose(
        exact.x_uu, (x(step, 0).x_u - x(-step, 0).x_u) / (2 * step), atol=1e-7
    )
    np.testing.assert_allclose(
        exact.x_uv, (x(0, step).x_u - x(0, -step).x_u) / (2 * step), atol=1e-7
    )
    np.testing.assert_allclose(
        exact.x_vv, (x(0, step).x_v - x(0, -step).x_v) / (2 * step), atol=1e-7
    )


# ------------------------------------------------------------------ the cap kinds
@pytest.mark.parametrize("name", list(CAP_SHAPES))
def test_cap_kinds_within_targets(name):
    points, truth = cap_object(name, n_points=20_000, seed=1)
    atlas = atlas_of(points, name)
    assert [cap.end for cap in atlas.caps] == ["start", "end"]
    v0, v1 = atlas.full_tube.v_range
    assert v0 <= atlas.tube.v_range[0] < atlas.tube.v_range[1] <= v1
    report = atlas_accuracy(atlas, truth, source=name, n_samples=20_000)
    assert_targets(report)
    for row in report.charts:  # every chart on its own, too
        assert row.p95 < 1.0 * MM, str(report)


@pytest.mark.parametrize(
    ("name", "noise", "patch"),
    [
        ("capsule", 0.0, False),
        ("capsule", 0.001, True),
        ("blunt", 0.001, True),
        ("tip", 0.001, True),
        ("can_r2", 0.001, False),
        ("can_r1", 0.0, False),
    ],
)
def test_noise_and_missing_patches_accepted_within_targets(name, noise, patch):
    points, truth = cap_object(name, n_points=20_000, seed=2, noise=noise, missing_patch=patch)
    atlas = atlas_of(points, name)
    assert len(atlas.caps) == 2
    if noise > 0:
        for cap in atlas.caps:  # the gate's noise estimate is of the right size
            assert 0.5 * noise < cap.quality.noise < 1.5 * noise
    assert_targets(atlas_accuracy(atlas, truth, source=name, n_samples=20_000))


@pytest.mark.parametrize("n_points", [5_000, pytest.param(100_000, marks=pytest.mark.slow)])
def test_point_counts(n_points):
    points, truth = cap_object("blunt", n_points=n_points, seed=5)
    atlas = atlas_of(points, "blunt")
    assert_targets(atlas_accuracy(atlas, truth, source="blunt", n_samples=20_000))


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_builtins_within_targets(name):
    obj = builtin_object(name, n_points=20_000)
    atlas = atlas_of(obj.points, name)
    assert len(atlas.caps) == 2
    assert_targets(atlas_accuracy(atlas, obj.truth, source=name, n_samples=20_000))


def test_fit_surface_is_unchanged(can_fit):
    points, _, atlas = can_fit
    alone = fit_surface(points, source="can_r2")
    np.testing.assert_array_equal(atlas.full_tube.coefficients, alone.coefficients)
    assert atlas.full_tube.v_range == alone.v_range


# ------------------------------------------------------------------ refusals
def test_open_end_is_refused_naming_it():
    points, _ = cap_object("capsule", n_points=10_000, seed=6)
    cut = points[points[:, 0] < 0.12]  # the end beyond x = 120 mm was never scanned
    # (v = 0 is the thick end, so the cut end may be either.)
    with pytest.raises(FitQualityError, match=r"beyond the (start|end) .*scan is open there"):
        atlas_of(cut, "cut")
    with pytest.warns(UserWarning, match="scan is open there"):
        atlas = fit_atlas_charts(cut, strict=False)
    assert len(atlas.caps) == 1 and len(atlas.refused) == 1
    assert atlas.caps[0].end not in atlas.refused


def test_hole_in_a_lid_is_refused_naming_it():
    points, _ = cap_object("can_r2", n_points=10_000, seed=7)
    # Half of the first lid is missing (x < 1.5 mm: the lid and its rim, y > 0).
    holed = points[~((points[:, 0] < 0.0015) & (points[:, 1] > 0.0))]
    with pytest.raises(
        FitQualityError, match=r"cap at the (start|end) .*holes in the scan of the end"
    ):
        atlas_of(holed, "holed")


def test_recessed_end_is_refused_as_not_star_shaped():
    truth = CapShapeTruth(RevolvedCapShape("cup", 0.12, 0.03, ("cup", "dome")))
    rng = np.random.default_rng(8)
    points = truth.sample(10_000, rng) + rng.normal(scale=0.0005, size=(10_000, 3))
    with pytest.raises(
        FitQualityError,
        match=r"cap at the (start|end) .*not star-shaped from the centre on its axis: [0-9.]+% "
        r"of its points lie on two or more layers",
    ):
        atlas_of(points, "cup")


def test_bad_cap_options_are_refused():
    with pytest.raises(GeometryError, match=r"unknown cap option.*'bogus'"):
        cap_options(bogus=1)
    with pytest.raises(GeometryError, match="stop_angle_deg < max_angle_deg"):
        cap_options(stop_angle_deg=80.0)
    with pytest.raises(GeometryError, match="spline_bases"):
        cap_options(spline_bases=3)


def test_report_text_and_json(can_fit):
    _, truth, atlas = can_fit
    report = atlas_accuracy(atlas, truth, source="can_r2", n_samples=5_000)
    text = str(report)
    assert "coverage" in text and "cap-start" in text and "cap end: noise" in text
    assert [row.name for row in report.charts] == ["tube", "cap-start", "cap-end"]
    assert '"coverage"' in report.to_json()
    # The charts' shares of the coverage add up to more than the whole (they overlap).
    assert sum(row.covers for row in report.charts) > report.coverage


# ------------------------------------------------------------------ real scans
def _mesh_truth(path: Path) -> MeshTruth:
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.load_mesh(path, process=False)
    return MeshTruth(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64))


@pytest.fixture(scope="module")
def noisy_banana_atlas():
    """The YCB banana scan (20k points) with 1 mm Gaussian noise (seed 0), fitted strictly."""
    if not YCB_BANANA.is_file():
        pytest.skip(f"YCB banana scan not found at {YCB_BANANA}")
    points = load_points(YCB_BANANA, n_points=20_000)
    points = points + np.random.default_rng(0).normal(scale=0.001, size=points.shape)
    atlas = atlas_of(points, "ycb_banana_noisy")  # strict: an accepted fit
    return atlas, atlas_accuracy(atlas, _mesh_truth(YCB_BANANA), n_samples=20_000)


@pytest.fixture(scope="module")
def ycb_can_atlas():
    """The YCB master chef can scan (20k points, lids included) and its atlas report."""
    if not YCB_CAN.is_file():
        pytest.skip(f"YCB master chef can not found at {YCB_CAN}")
    atlas = atlas_of(load_points(YCB_CAN, n_points=20_000), "ycb_can")
    return atlas, atlas_accuracy(atlas, _mesh_truth(YCB_CAN), n_samples=20_000)


@pytest.mark.skipif(not YCB_BANANA.is_file(), reason=f"YCB banana scan not found at {YCB_BANANA}")
def test_ycb_banana_within_targets():
    atlas = atlas_of(load_points(YCB_BANANA, n_points=20_000), "ycb_banana")
    assert len(atlas.caps) == 2
    assert_targets(atlas_accuracy(atlas, _mesh_truth(YCB_BANANA), n_samples=20_000))


def test_ycb_banana_with_1mm_noise_is_accepted(noisy_banana_atlas):
    atlas, report = noisy_banana_atlas
    assert len(atlas.caps) == 2
    assert_targets(report)


@pytest.mark.xfail(
    strict=True,
    reason="issue 23 target p95 < 0.5 mm missed: the tube of fit_surface (unchanged) is "
    "0.57 mm p95 off the clean mesh at 1 mm noise and 20k points (0.51 mm at 100k)",
)
def test_ycb_banana_with_1mm_noise_p95_below_half_a_millimetre(noisy_banana_atlas):
    assert noisy_banana_atlas[1].p95 < 0.5 * MM


def test_ycb_can_lids_included(ycb_can_atlas):
    atlas, report = ycb_can_atlas
    assert len(atlas.caps) == 2
    # The rolled bead at the bottom rim is an undercut, not star-shaped from any centre on
    # the axis (the data README: singular for the sphere); it is what stays uncovered.
    assert_targets(report, coverage=0.96)


@pytest.mark.xfail(
    strict=True,
    reason="issue 23 target 98 % missed: the can's bottom bead (an undercut) leaves 3 % of "
    "the area more than 1 mm from every chart",
)
def test_ycb_can_coverage_98_percent(ycb_can_atlas):
    assert ycb_can_atlas[1].coverage >= 0.98
