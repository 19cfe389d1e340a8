"""Laplacian-contraction skeleton: one clean path, pose and scale invariance, tips reached."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rolling_env.geometry.cleaning import clean_points
from rolling_env.geometry.curve import build_curve
from rolling_env.geometry.objects import builtin_object
from rolling_env.geometry.skeleton import (
    PATH_CONTRACTION,
    PATH_PRINCIPAL_AXIS,
    extract_skeleton,
    farthest_point_sampling,
)

MM = 1e-3


@pytest.fixture(scope="module")
def clouds():
    """Uniformly random (scan-like) samples with noise and outliers, cleaned."""
    return {
        name: (obj, clean_points(obj.points)[0])
        for name, obj in (
            (n, builtin_object(n, n_points=6000, seed=2)) for n in ("carrot", "banana", "egg")
        )
    }


@pytest.mark.parametrize("name", ["carrot", "banana"])
def test_single_clean_path_near_the_axis(clouds, name):
    obj, cloud = clouds[name]
    skeleton = extract_skeleton(cloud)
    assert skeleton.method == PATH_CONTRACTION
    assert skeleton.branches == []
    axis = cKDTree(obj.truth.axis(2000))
    distance = axis.query(skeleton.path)[0]
    # pc-skeletor 1.0.0 on such clouds: 7-18 mm (issue 3).
    assert distance.mean() < 3.0 * MM
    assert distance.max() < 5.0 * MM
    # Consecutive path vertices are close: no long spurious edges.
    steps = np.linalg.norm(np.diff(skeleton.path, axis=0), axis=1)
    assert steps.max() < 0.1 * obj.truth.length


@pytest.mark.parametrize("name", ["carrot", "banana", "egg"])
def test_curve_reaches_both_tips(clouds, name):
    obj, cloud = clouds[name]
    curve = build_curve(extract_skeleton(cloud).path, cloud)
    tips = obj.truth.axis(2)
    ends = curve.position(np.array([0.0, curve.length]))
    gaps = np.minimum(
        np.linalg.norm(ends - tips, axis=1), np.linalg.norm(ends - tips[::-1], axis=1)
    )
    assert gaps.max() < 3.0 * MM  # pc-skeletor stops ~10 mm short of the tips


def test_egg_falls_back_to_the_principal_axis(clouds):
    _, cloud = clouds["egg"]
    skeleton = extract_skeleton(cloud)
    assert skeleton.method == PATH_PRINCIPAL_AXIS
    assert "principal axis" in skeleton.notes[0]
    direction = skeleton.path[-1] - skeleton.path[0]
    assert abs(direction[0]) / np.linalg.norm(direction) > 0.999  # the egg's long axis is x


def test_skeleton_is_invariant_to_translation_and_scale(clouds):
    _, cloud = clouds["banana"]
    base = extract_skeleton(cloud).path
    offset = np.array([1000.0, -500.0, 20.0])  # far from the origin: nothing is deleted
    shifted = extract_skeleton(cloud + offset).path - offset
    np.testing.assert_allclose(shifted, base, atol=1e-6)
    scaled = extract_skeleton(cloud * 7.0).path / 7.0
    np.testing.assert_allclose(scaled, base, atol=1e-6)


def test_farthest_point_sampling_is_even():
    rng = np.random.default_rng(0)
    points = rng.uniform(size=(5000, 3))
    chosen = points[farthest_point_sampling(points, 200)]
    spacing = cKDTree(chosen).query(chosen, k=2)[0][:, 1]
    assert spacing.min() > 0.5 * np.median(spacing)
