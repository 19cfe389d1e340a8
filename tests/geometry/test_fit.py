"""End-to-end accuracy of the fitted surface against exact ground truth (millimetres)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from rolling_env.geometry import FittedSurface, fit_surface, load_points
from rolling_env.geometry.objects import GroundTruth, builtin_object, mesh_distance, sample_shape
from rolling_env.surfaces import FourierSurface

from .conftest import (
    CYLINDER,
    ELLIPTIC_CYLINDER,
    TORUS_SEGMENT,
    YCB_BANANA,
    elliptic_radius,
    surface_mesh,
)

MM = 1e-3


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_builtin_accuracy_well_under_a_millimetre(builtin_fits, name):
    obj, surface = builtin_fits[name]
    distance = obj.truth.distance(surface.sample(96, 96))
    assert distance.mean() < 0.25 * MM
    assert np.percentile(distance, 99) < 1.0 * MM


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_valid_range_covers_the_body(builtin_fits, name):
    obj, surface = builtin_fits[name]
    vertices, triangles = obj.truth.mesh()
    tri = vertices[triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    t, _, _ = surface.curve.project(tri.mean(axis=1))
    v = t / surface.alpha
    inside = (v >= surface.v_range[0]) & (v <= surface.v_range[1])
    assert np.sum(area[inside]) / np.sum(area) > 0.9
    # ... and no part of the body inside the range is left out: truth -> fit distances.
    body = tri.mean(axis=1)[inside][::7]
    fitted = cKDTree(surface.sample(256, 256).reshape(-1, 3))
    assert fitted.query(body)[0].mean() < 0.4 * MM


def test_skeleton_follows_the_true_axis(builtin_fits):
    for name, (obj, surface) in builtin_fits.items():
        axis = cKDTree(obj.truth.axis(2000))
        v = np.linspace(*surface.v_range, 100)
        distance = axis.query(surface.axis_point(v))[0]
        # The banana's section is deliberately off-centre (flattened on the inside).
        assert distance.mean() < (1.0 if name == "banana" else 0.3) * MM, name
        assert surface.skeleton_length == pytest.approx(obj.truth.length, rel=0.06)
        tips = obj.truth.axis(2)
        ends = surface.curve.position(np.array([0.0, surface.curve.length]))
        gaps = np.minimum(
            np.linalg.norm(ends - tips, axis=1), np.linalg.norm(ends - tips[::-1], axis=1)
        )
        assert gaps.max() < 4.0 * MM, name


def test_report_names_the_skeleton_path(builtin_fits):
    assert builtin_fits["carrot"][1].report.skeleton_method == "laplacian-contraction"
    assert builtin_fits["banana"][1].report.skeleton_method == "laplacian-contraction"
    egg = builtin_fits["egg"][1].report
    assert egg.skeleton_method == "principal-axis-fallback"
    assert any("principal axis" in note for note in egg.notes)


def test_fitted_surface_contract(banana_fit):
    _, surface = banana_fit
    assert isinstance(surface, FourierSurface)
    assert surface.coefficients.shape == (4, surface.breaks.size - 1, 2 * 8 + 1)
    assert surface.alpha == pytest.approx(surface.skeleton_length / np.pi)
    v0, v1 = surface.v_range
    assert surface.breaks[0] <= v0 < v1 <= surface.breaks[-1] <= np.pi
    n_chosen = np.array(surface.report.slice_n)
    assert np.all((n_chosen == 0) | ((n_chosen >= 3) & (n_chosen <= 8)))


def test_radius_is_c2_across_breaks(banana_fit):
    _, surface = banana_fit
    inner = surface.breaks[1:-1]
    u = np.linspace(-np.pi, np.pi, 16)[:, None]
    for dv in (0, 1, 2):
        left = surface.radius(u, inner - 1e-9, dv=dv)
        right = surface.radius(u, inner + 1e-9, dv=dv)
        scale = np.max(np.abs(surface.radius(u, inner, dv=dv))) + 1e-12
        assert np.max(np.abs(left - right)) < 1e-5 * scale


def test_derivatives_match_finite_differences(banana_fit):
    _, surface = banana_fit
    rng = np.random.default_rng(0)
    u = rng.uniform(-np.pi, np.pi, 200)
    v = rng.uniform(*surface.v_range, 200)
    h = 1e-5
    _, r_u, r_uu = surface.radius_derivatives(u, v)
    np.testing.assert_allclose(
        r_u, (surface.radius(u + h, v) - surface.radius(u - h, v)) / (2 * h), atol=1e-9
    )
    np.testing.assert_allclose(
        r_uu, (surface.radius(u + h, v, du=1) - surface.radius(u - h, v, du=1)) / (2 * h), atol=1e-8
    )
    np.testing.assert_allclose(
        surface.radius(u, v, dv=1),
        (surface.radius(u, v + h) - surface.radius(u, v - h)) / (2 * h),
        atol=1e-8,
    )
    # Section curvature S2 / S1^1.5 is the curvature of the planar curve R(u) (cos u, sin u).
    x = lambda uu: surface.radius(uu, v) * np.cos(uu)  # noqa: E731
    y = lambda uu: surface.radius(uu, v) * np.sin(uu)  # noqa: E731
    dx, dy = (x(u + h) - x(u - h)) / (2 * h), (y(u + h) - y(u - h)) / (2 * h)
    ddx = (x(u + h) - 2 * x(u) + x(u - h)) / h**2
    ddy = (y(u + h) - 2 * y(u) + y(u - h)) / h**2
    planar = (dx * ddy - dy * ddx) / (dx**2 + dy**2) ** 1.5
    np.testing.assert_allclose(surface.curvature(u, v), planar, rtol=1e-3, atol=1e-2)


def test_normal_is_the_outward_normal_of_point(banana_fit):
    _, surface = banana_fit
    rng = np.random.default_rng(1)
    u = rng.uniform(-np.pi, np.pi, 200)
    v = rng.uniform(*surface.v_range, 200)
    h = 1e-6
    p_u = (surface.point(u + h, v) - surface.point(u - h, v)) / (2 * h)
    p_v = (surface.point(u, v + h) - surface.point(u, v - h)) / (2 * h)
    expected = np.cross(p_u, p_v)
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    normal = surface.normal(u, v)
    assert np.min(np.sum(normal * expected, axis=1)) > 1 - 1e-4
    outward = surface.point(u, v) - surface.axis_point(v)
    assert np.all(np.sum(normal * outward, axis=1) > 0)


def _analytic_fit(shape, n_points=12_000):
    points = sample_shape(
        shape, n_points=n_points, noise=0.0, outlier_fraction=0.0, density_contrast=1.0
    )
    return fit_surface(points, epsilon=1e-4)


def test_circular_cylinder_has_constant_radius():
    surface = _analytic_fit(CYLINDER)
    u = np.linspace(-np.pi, np.pi, 64)[None, :]
    v = np.linspace(*surface.v_range, 40)[:, None]
    np.testing.assert_allclose(surface.radius(u, v), 0.02, atol=0.01 * MM)
    assert np.max(np.abs(surface.radius(u, v, du=1))) < 0.01 * MM
    assert surface.skeleton_length == pytest.approx(0.2, rel=0.01)


def test_elliptic_cylinder_matches_the_polar_radius():
    surface = _analytic_fit(ELLIPTIC_CYLINDER)
    u = np.linspace(-np.pi, np.pi, 64)[None, :]
    v = np.linspace(*surface.v_range, 40)[:, None]
    # u = 0 lies on the major axis (the cloud's second principal direction), either sign.
    exact = elliptic_radius(0.025, 0.015)(0.0, u)
    assert np.max(np.abs(surface.radius(u, v) - exact)) < 0.1 * MM
    assert np.max(np.abs(surface.radius(u, v, du=1) - np.gradient(exact[0], u[0])[None, :])) < 0.01


def test_torus_segment_has_no_phase_jumps():
    surface = _analytic_fit(TORUS_SEGMENT)
    v = np.linspace(*surface.v_range, 200)
    c = surface.fourier_coefficients(v)
    n = surface.n_harmonics
    # The elliptic section keeps its orientation in the rotation-minimising frame, so the
    # phase of the second harmonic is constant along the (curved) skeleton.
    phase = np.arctan2(c[:, 2], c[:, 2 + n])
    assert np.ptp(np.unwrap(phase)) < 0.05
    interior = np.linspace(surface.v_range[0] + 0.1, surface.v_range[1] - 0.1, 60)
    distance = GroundTruth(TORUS_SEGMENT).distance(
        surface.point(np.linspace(-np.pi, np.pi, 48)[None, :], interior[:, None])
    )
    assert distance.mean() < 0.1 * MM
    assert distance.max() < 0.5 * MM


def test_missing_patch_is_bridged_and_reported():
    obj = builtin_object("banana", n_points=8000, missing_patch=True, seed=5)
    surface = fit_surface(obj.points)
    assert obj.truth.distance(surface.sample(64, 64)).mean() < 0.4 * MM
    assert (
        min(
            surface.report.slice_coverage[i]
            for i, ok in enumerate(surface.report.slice_valid)
            if ok
        )
        < 0.95
    )
    assert any("partial sections" in note for note in surface.report.notes)


@pytest.mark.skipif(not YCB_BANANA.is_file(), reason=f"YCB banana scan not found at {YCB_BANANA}")
def test_ycb_banana_scan_under_a_millimetre():
    trimesh = pytest.importorskip("trimesh")

    points = load_points(YCB_BANANA, n_points=10_000)
    points = points + np.random.default_rng(0).normal(scale=0.0005, size=points.shape)
    surface = fit_surface(points, source="ycb")
    mesh = trimesh.load_mesh(YCB_BANANA, process=False)
    distance = mesh_distance(
        surface.sample(96, 96), np.asarray(mesh.vertices), np.asarray(mesh.faces)
    )
    assert surface.report.skeleton_method == "laplacian-contraction"
    assert not surface.report.branches
    assert distance.mean() < 0.5 * MM
    assert 0.19 < surface.skeleton_length < 0.25  # arc length of a 0.196 m-long banana


@pytest.fixture(scope="module")
def small_banana():
    obj = builtin_object("banana", n_points=5000, seed=11)
    return obj.points, fit_surface(obj.points)


@settings(
    max_examples=3,
    deadline=None,
    derandomize=True,
    phases=[Phase.explicit, Phase.generate],  # a shrinking run would refit dozens of times
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    rotation=st.integers(0, 2**31 - 1),
    shift=st.tuples(*[st.floats(-50.0, 50.0)] * 3),
    scale=st.floats(0.2, 5.0),
)
def test_fit_moves_with_rigid_motions_and_scalings(small_banana, rotation, shift, scale):
    points, base = small_banana
    rot = Rotation.random(random_state=rotation)
    moved = scale * rot.apply(points) + np.asarray(shift)
    surface = fit_surface(moved)
    assert surface.skeleton_length == pytest.approx(scale * base.skeleton_length, rel=0.01)
    expected = scale * rot.apply(base.sample(32, 32).reshape(-1, 3)) + np.asarray(shift)
    vertices, triangles = surface_mesh(surface)
    gap = mesh_distance(expected - shift, vertices - shift, triangles)
    assert gap.mean() < 0.05 * MM * scale
    assert np.percentile(gap, 99) < 0.5 * MM * scale


def test_save_load_roundtrip(tmp_path, banana_fit):
    _, surface = banana_fit
    path = surface.save(tmp_path / "banana.npz")
    loaded = FittedSurface.load(path)
    u = np.linspace(-3, 3, 7)[:, None]
    v = np.linspace(*surface.v_range, 9)[None, :]
    np.testing.assert_array_equal(loaded.radius(u, v), surface.radius(u, v))
    np.testing.assert_allclose(loaded.point(u, v), surface.point(u, v), atol=1e-15)
    assert loaded.v_range == surface.v_range
    assert loaded.report.slice_n == surface.report.slice_n
    assert str(loaded.report) == str(surface.report)


def test_valid_run_bridges_short_gaps():
    from rolling_env.geometry.slicing import Slices

    valid = np.array([0, 1, 1, 1, 0, 1, 1, 0, 0, 0, 1, 1], dtype=bool)
    k = valid.size
    slices = Slices(
        np.arange(k, dtype=float), np.zeros((k, 17)), np.zeros(k, int), np.zeros(k),
        np.ones(k), np.zeros(k, int), np.zeros(k), valid, 1.0,
    )  # fmt: skip
    # The end block [5, 6] beyond a gap is too short (< 3 slices): never bridged at the ends.
    assert slices.valid_run() == slice(1, 4)
    assert slices.valid_run(min_end_block=2) == slice(1, 7)
    np.testing.assert_array_equal(slices.valid_in_run(), [1, 2, 3])
    assert slices.valid_run(max_gap=0) == slice(1, 4)
    inner = valid.copy()
    inner[[4, 7, 8, 9]] = [False, True, True, True]  # 1-3, gap 4, 5-8 ... a gap inside
    slices.valid = inner
    assert slices.valid_run() == slice(1, 12)
    np.testing.assert_array_equal(slices.bridged(), [4])


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_no_slice_to_slice_fluctuations(builtin_fits, name):
    # The paper's per-slice fits make R fluctuate along a trajectory (its Fig. 7b). Here R
    # may bend along the skeleton no more than the exact surface does: the RMS of d2R/dt2
    # over the body stays within 25 % of the exact one (interpolating the raw per-slice fits
    # instead gives 5-6 times the exact value on the banana and the egg).
    obj, surface = builtin_fits[name]
    v0, v1 = surface.v_range
    v = np.linspace(v0 + 0.1 * (v1 - v0), v1 - 0.1 * (v1 - v0), 400)
    u = np.linspace(-np.pi, np.pi, 32, endpoint=False)
    fitted = surface.radius(u[None, :], v[:, None], dv=2) / surface.alpha**2
    s, h = v * surface.alpha, 1e-4
    radius = lambda arc: obj.truth.shape.radius(arc[:, None], u[None, :])  # noqa: E731
    exact = (radius(s + h) - 2.0 * radius(s) + radius(s - h)) / h**2
    assert np.sqrt(np.mean(fitted**2)) < 1.25 * np.sqrt(np.mean(exact**2))
