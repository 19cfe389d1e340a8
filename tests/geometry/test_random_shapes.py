"""Random elongated shapes (issue 14): determinism, the documented distribution, exact
ground truth, and fits through the real pipeline against that truth (millimetres)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rolling_env.errors import GeometryError
from rolling_env.geometry import fit_surface
from rolling_env.geometry.objects import GroundTruth
from rolling_env.geometry.random_shapes import (
    DEFAULT_DISTRIBUTION,
    ShapeDistribution,
    ShapeParameters,
    draw_shape,
    random_shape,
    random_surface,
)

MM = 1e-3


def test_the_same_seed_gives_the_same_shape():
    first, again = random_shape(7, n_points=2000), random_shape(7, n_points=2000)
    np.testing.assert_array_equal(first.points, again.points)
    assert first.parameters == again.parameters and first.name == "random-7"
    other = random_shape(8, n_points=2000)
    assert other.parameters != first.parameters
    # The shape does not depend on how it is scanned.
    denser = random_shape(7, n_points=5000, noise=0.0)
    assert denser.parameters == first.parameters
    assert not np.array_equal(denser.points[:2000], first.points)


def test_draws_stay_in_the_documented_distribution():
    dist = DEFAULT_DISTRIBUTION
    draws = [draw_shape(np.random.default_rng(seed)) for seed in range(400)]
    lengths = np.array([p.length for p in draws])
    radii = np.array([p.max_radius for p in draws])
    assert np.all((lengths >= dist.length[0]) & (lengths <= dist.length[1]))
    assert np.all((radii >= dist.max_radius[0]) & (radii <= dist.max_radius[1]))
    assert np.all(radii <= dist.aspect[1] * lengths + 1e-12)  # at least ~2.3x longer than thick
    bent = np.array([np.isfinite(p.bend_radius) for p in draws])
    assert abs(1.0 - bent.mean() - dist.straight_probability) < 0.08  # 400 draws: sd 0.023
    for p in draws:
        if np.isfinite(p.bend_radius):
            assert p.bend_radius >= dist.min_bend_to_radius * p.max_radius * (1 - 1e-12)
            assert p.length / p.bend_radius <= dist.bend_angle[1] + 1e-12
        assert sum(p.amplitudes) <= dist.max_harmonic_sum + 1e-12
        assert sum(p.cap_fractions) <= 0.8 + 1e-12
    pointed = np.array([p.ends for p in draws]) == "pointed"
    assert abs(pointed.mean() - dist.pointed_probability) < 0.06  # 800 ends: sd 0.018


def test_radius_closes_both_ends_and_is_positive_between():
    for seed in range(50):
        p = draw_shape(np.random.default_rng(seed))
        theta = np.linspace(-np.pi, np.pi, 73)
        assert np.all(p.radius(np.zeros_like(theta), theta) == 0.0)
        assert np.all(p.radius(np.full_like(theta, p.length), theta) == 0.0)
        s = np.linspace(1e-4, p.length - 1e-4, 201)[:, None]
        r = p.radius(s, theta[None, :])
        assert r.min() > 0.0
        # The largest radius is r_max up to the section factor's range.
        assert r.max() <= p.max_radius * (1.0 + sum(p.amplitudes)) * (1 + 1e-12)


def _plain(ends: tuple[str, str], caps: tuple[float, float]) -> ShapeParameters:
    """A straight, untapered, round 0.1 m x 10 mm shape with the given ends."""
    return ShapeParameters(0.1, 0.01, np.inf, 0.0, 0.0, ends, caps, (), (), ())


def test_a_blunt_end_is_a_hemisphere_and_a_pointed_end_a_cone_tip():
    # Blunt cap of length r: r(s)^2 + (s - r)^2 = r^2, the sphere of radius r at s = r.
    blunt = _plain(("blunt", "blunt"), (0.1, 0.1))  # cap length 0.1 * 0.1 m = r_max
    s = np.linspace(0.0, 0.01, 50)
    np.testing.assert_allclose(blunt.radius(s, 0.0) ** 2 + (s - 0.01) ** 2, 0.01**2, atol=1e-15)
    # Pointed cap of length c: r = r_max (1 - (1 - s/c)^2), slope 2 r_max / c at the tip,
    # and it meets the body with zero slope (C^1).
    pointed = _plain(("pointed", "pointed"), (0.25, 0.25))
    c, h = 0.025, 1e-7
    assert (pointed.radius(h, 0.0) - pointed.radius(0.0, 0.0)) / h == pytest.approx(
        2 * 0.01 / c, rel=1e-4
    )
    slope_at_join = (pointed.radius(c + h, 0.0) - pointed.radius(c - h, 0.0)) / (2 * h)
    assert abs(slope_at_join) < 1e-6


def test_samples_lie_on_the_ground_truth_surface():
    obj = random_shape(3, n_points=2000, noise=0.0, outlier_fraction=0.0)
    assert isinstance(obj.truth, GroundTruth)
    # The exact surface samples against the truth's 400 x 256 mesh (a few micrometres).
    assert obj.truth.distance(obj.points).max() < 0.02 * MM
    noisy = random_shape(3, n_points=2000, noise=0.0005, outlier_fraction=0.0)
    distance = noisy.truth.distance(noisy.points)
    assert 0.25 * MM < np.sqrt(np.mean(distance**2)) < 0.75 * MM  # isotropic 0.5 mm noise
    extent = np.ptp(obj.points, axis=0)
    assert 0.05 < extent.max() < 0.23 and extent.min() > 0.01  # a hand-held object


def test_invalid_distribution_and_seed_are_named():
    with pytest.raises(GeometryError, match=r"ShapeDistribution.length .* got \(0.2, 0.1\)"):
        ShapeDistribution(length=(0.2, 0.1))
    with pytest.raises(GeometryError, match="max_harmonic_sum"):
        dataclasses.replace(DEFAULT_DISTRIBUTION, max_harmonic_sum=0.9)
    with pytest.raises(GeometryError, match="seed must be a non-negative integer, got -1"):
        random_shape(-1)


# Seeds covering the end types: 5 pointed-pointed straight, 12 blunt-pointed bent,
# 15 blunt-blunt bent.
@pytest.mark.parametrize("seed", [5, 12, 15])
def test_fits_match_their_ground_truth(seed):
    obj = random_shape(seed, n_points=10_000)
    surface = fit_surface(obj.points, source=obj.name)
    distance = obj.truth.distance(surface.sample(96, 96))
    assert distance.mean() < 0.3 * MM
    assert np.percentile(distance, 99) < 1.0 * MM
    assert surface.skeleton_length == pytest.approx(obj.parameters.length, rel=0.06)
    # The valid range covers the body, and no part of it is left out (truth -> fit).
    vertices, triangles = obj.truth.mesh()
    tri = vertices[triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    v = surface.curve.project(tri.mean(axis=1))[0] / surface.alpha
    inside = (v >= surface.v_range[0]) & (v <= surface.v_range[1])
    assert np.sum(area[inside]) / np.sum(area) > 0.85
    fitted = cKDTree(surface.sample(256, 256).reshape(-1, 3))
    assert fitted.query(tri.mean(axis=1)[inside][::7])[0].mean() < 0.4 * MM


def test_random_surface_goes_through_the_cache(tmp_path, monkeypatch):
    import rolling_env.geometry.cache as cache_module

    first = random_surface(12, cache_dir=tmp_path, n_points=3000)
    assert first.report.source == "random-12" and len(list(tmp_path.glob("*.npz"))) == 1

    def refuse(*args, **kwargs):
        raise AssertionError("the second call must load the cached fit")

    monkeypatch.setattr(cache_module, "fit_surface", refuse)
    again = random_surface(12, cache_dir=tmp_path, n_points=3000)
    np.testing.assert_array_equal(again.coefficients, first.coefficients)
