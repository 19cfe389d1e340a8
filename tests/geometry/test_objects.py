"""Built-in procedural objects: sizes, determinism, artefacts and exact ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.errors import GeometryError, UnknownObjectError
from rolling_env.geometry.objects import SHAPES, builtin_object


@pytest.mark.parametrize(
    ("name", "low", "high"), [("carrot", 0.15, 0.20), ("banana", 0.18, 0.20), ("egg", 0.055, 0.06)]
)
def test_realistic_lengths(name, low, high):
    assert low <= SHAPES[name].length <= high
    obj = builtin_object(name, n_points=3000, noise=0.0, outlier_fraction=0.0)
    # The chord is shorter than the arc for the bent objects, never longer.
    chord = np.ptp(obj.points[:, 0])
    assert 0.8 * low <= chord <= high


def test_deterministic_and_seeded():
    a = builtin_object("banana", seed=3, n_points=2000)
    b = builtin_object("banana", seed=3, n_points=2000)
    c = builtin_object("banana", seed=4, n_points=2000)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_noise_free_samples_lie_on_the_ground_truth(name):
    obj = builtin_object(name, n_points=3000, noise=0.0, outlier_fraction=0.0)
    assert np.max(obj.truth.distance(obj.points)) < 5e-6


def test_noise_outliers_and_missing_patch():
    obj = builtin_object("carrot", n_points=8000, noise=0.0005, outlier_fraction=0.01)
    distance = obj.truth.distance(obj.points)
    inliers = distance[distance < 0.003]
    # |N(0, s^2 I)| projected on the normal is half-normal with mean s * sqrt(2 / pi).
    assert inliers.mean() == pytest.approx(0.0005 * np.sqrt(2 / np.pi), rel=0.1)
    assert np.count_nonzero(distance > 0.005) >= 0.5 * 80
    holed = builtin_object("carrot", n_points=8000, missing_patch=True)
    assert len(holed.points) < 0.97 * len(obj.points)


def test_density_is_uneven():
    obj = builtin_object("egg", n_points=20000, noise=0.0, outlier_fraction=0.0)
    # Split at the bounding-box centre: the centroid itself moves toward the dense side.
    centred = obj.points - 0.5 * (obj.points.min(axis=0) + obj.points.max(axis=0))
    view = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    facing = np.count_nonzero(centred @ view > 0)
    assert facing > 1.4 * (len(centred) - facing)


def test_bad_arguments():
    with pytest.raises(UnknownObjectError, match="pear"):
        builtin_object("pear")
    with pytest.raises(GeometryError, match="noise"):
        builtin_object("egg", noise=-1.0)
    with pytest.raises(GeometryError, match="n_points"):
        builtin_object("egg", n_points=0)


@pytest.mark.parametrize("name", ["bottle", "can", "spray_can", "box"])
def test_procedural_objects_have_exact_ground_truth(name):
    from rolling_env.geometry.objects import procedural_object

    points, truth = procedural_object(name, n_points=4000, noise=0.0, outlier_fraction=0.0)
    assert truth.distance(points).max() < 1e-5
    centre = 0.5 * (truth.axis_end[0] + truth.axis_end[1])
    assert np.all(truth.inside(centre + 0.98 * (points - centre)))
    assert not np.any(truth.inside(centre + 1.02 * (points - centre)))
    noisy, _ = procedural_object(name, n_points=4000, seed=3)
    assert 0.0003 < np.median(truth.distance(noisy)) < 0.0006  # 0.5 mm Gaussian noise


def test_revolved_lateral_area_matches_the_mesh():
    from rolling_env.geometry.objects import REVOLVED_SHAPES

    can = REVOLVED_SHAPES["can"]
    vertices, triangles = can.mesh()
    tri = vertices[triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    lids = 2 * np.pi * float(can.profile(np.array([0.0]))[0]) ** 2
    assert can.lateral_area() == pytest.approx(area.sum() - lids, rel=1e-3)
