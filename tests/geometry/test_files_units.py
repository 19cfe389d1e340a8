"""Units, file formats and corrupt files: named errors that name the file (issues 12, 16)."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

from rolling_env.errors import (
    DegenerateCloudError,
    GeometryError,
    PointCloudError,
    PointCloudFileError,
    UnitsWarning,
)
from rolling_env.geometry import fit_surface, load_points
from rolling_env.geometry.fit import fit_options
from rolling_env.geometry.objects import builtin_object

o3d = pytest.importorskip("open3d")


@pytest.fixture(scope="module")
def egg():
    return builtin_object("egg", n_points=3000, outlier_fraction=0.0)


@pytest.mark.parametrize(("factor", "unit"), [(1000.0, "mm"), (100.0, "cm")])
def test_auto_units_convert_with_a_note(tmp_path, egg, factor, unit):
    path = tmp_path / "egg.npy"
    np.save(path, egg.points * factor)
    with pytest.warns(UnitsWarning, match=rf"read as {unit}"):
        points = load_points(path)
    np.testing.assert_allclose(points, egg.points, rtol=1e-12, atol=1e-12)
    assert f"read as {unit}" in points.units_note
    np.testing.assert_allclose(load_points(path, units=unit), egg.points, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        metres = load_points(tmp_path / "egg.npy", units="m")
    assert np.ptp(metres[:, 0]) > 1.0


def test_units_note_reaches_the_fit_report(tmp_path):
    obj = builtin_object("banana", n_points=5000)
    path = tmp_path / "banana_mm.npy"
    np.save(path, obj.points * 1000.0)
    with pytest.warns(UnitsWarning):
        points = load_points(path)
    surface = fit_surface(points)
    assert "read as mm" in surface.report.units
    assert any("read as mm" in note for note in surface.report.notes)
    assert "units:" in str(surface.report)


def test_size_error_suggests_the_conversion(egg):
    with pytest.raises(DegenerateCloudError, match=r"must be in metres; it looks like mm.*1000"):
        fit_surface(egg.points * 1000.0)
    with pytest.raises(GeometryError, match="units must be one of"):
        load_points("egg.npy", units="furlong")


def test_off_and_vertices_only_meshes(tmp_path, egg):
    vertices, triangles = egg.truth.mesh()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles)
    )
    path = tmp_path / "egg.off"
    assert o3d.io.write_triangle_mesh(str(path), mesh)
    points = load_points(path, n_points=2000)
    assert points.shape == (2000, 3)
    assert egg.truth.distance(points).max() < 1e-5
    cloud = tmp_path / "cloud.ply"
    o3d.io.write_point_cloud(
        str(cloud), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(egg.points))
    )
    assert load_points(cloud).shape == egg.points.shape


def test_truncated_binary_ply_names_the_file(tmp_path, egg):
    path = tmp_path / "egg.ply"
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(egg.points))
    assert o3d.io.write_point_cloud(str(path), cloud, write_ascii=False)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(PointCloudFileError, match=r"egg\.ply' is truncated: .*3000 vertex"):
        load_points(path)
    ascii_path = tmp_path / "ascii.ply"
    assert o3d.io.write_point_cloud(str(ascii_path), cloud, write_ascii=True)
    lines = ascii_path.read_bytes().splitlines(keepends=True)
    ascii_path.write_bytes(b"".join(lines[: len(lines) // 2]))
    with pytest.raises(PointCloudFileError, match=r"ascii\.ply' is truncated"):
        load_points(ascii_path)


def test_random_bytes_and_odd_npy_files(tmp_path, egg):
    noise = tmp_path / "noise.ply"
    noise.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(PointCloudFileError, match=r"noise\.ply' is not a readable PLY file"):
        load_points(noise)
    archive = tmp_path / "archive.npy"
    with open(archive, "wb") as handle:
        np.savez(handle, points=egg.points)
    with pytest.raises(PointCloudFileError, match=r"is a \.npz archive \(arrays: points\)"):
        load_points(archive)
    empty = tmp_path / "empty.npy"
    empty.write_bytes(b"")
    with pytest.raises(PointCloudFileError, match=r"empty\.npy' is empty \(0 bytes\)"):
        load_points(empty)


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root reads anything")
def test_unreadable_file(tmp_path, egg):
    path = tmp_path / "locked.npy"
    np.save(path, egg.points)
    path.chmod(0)
    try:
        with pytest.raises(PointCloudFileError, match=r"locked\.npy' cannot be read"):
            load_points(path)
    finally:
        path.chmod(0o600)


def test_nan_mesh_vertex_is_skipped_with_a_warning(tmp_path, egg):
    vertices, triangles = egg.truth.mesh()
    vertices = vertices.copy()
    vertices[10] = np.nan
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles)
    )
    path = tmp_path / "nan.obj"
    assert o3d.io.write_triangle_mesh(str(path), mesh)
    with pytest.warns(UserWarning, match="NaN/inf"):
        points = load_points(path, n_points=1000)
    assert np.all(np.isfinite(points)) and points.shape == (1000, 3)


@pytest.mark.parametrize(
    ("option", "value", "pattern"),
    [
        ("n_slices", 3, r"'n_slices' must be an integer in \[8, 1000\], got 3"),
        ("n_slices", 10**6, r"'n_slices' must be an integer in \[8, 1000\]"),
        ("min_coverage", 1.5, r"'min_coverage' must be a number in \[0, 1\], got 1.5"),
        ("epsilon", float("nan"), "'epsilon' must be a number"),
        ("skeleton_samples", 5, r"'skeleton_samples' must be an integer in \[200, 20000\]"),
        ("refine_iterations", -1, r"'refine_iterations' must be an integer in \[0, 10\]"),
        ("strict", "yes", "'strict' must be True or False"),
        ("outlier_neighbours", True, "'outlier_neighbours' must be an integer"),
        ("voxel_size", -1.0, r"'voxel_size' must be a number in \[1e-06, 1\]"),
        ("min_lateral_coverage", np.float64(2.0), r"got 2\.0\b"),
    ],
)
def test_fit_options_out_of_range(option, value, pattern):
    with pytest.raises(GeometryError, match=pattern):
        fit_options(**{option: value})


def test_too_few_points_says_what_to_do():
    with pytest.raises(PointCloudError, match="at least 200 are needed: use a denser scan"):
        fit_surface(builtin_object("egg", n_points=150, outlier_fraction=0.0).points)


# ------------------------------------------------------------- issue 25: robust units
def test_a_stray_point_does_not_hide_the_units(tmp_path, egg):
    """An egg in mm plus one point at 1e5: the central 99.8 % decide the units (mm), and
    the size error then names the stray points instead of taking the cloud as metres."""
    stray = np.vstack([egg.points * 1000.0, [[1e5, 0.0, 0.0]]])
    path = tmp_path / "egg_mm.npy"
    np.save(path, stray)
    with pytest.warns(UnitsWarning, match=r"a few stray points .*read as mm"):
        points = load_points(path)
    np.testing.assert_allclose(points[:-1], egg.points, rtol=1e-12, atol=1e-12)
    with pytest.raises(DegenerateCloudError, match=r"100 m across.*central 99.8 % of the points"):
        fit_surface(points)
    with pytest.raises(DegenerateCloudError, match=r"1e\+05 m across.*looks like mm"):
        fit_surface(stray)  # metres as given: the robust size (~58 units) is a mm egg


def test_arrays_take_units_and_the_hint_follows_the_auto_rule(egg):
    carrot_cm = builtin_object("carrot", n_points=3000).points * 100.0
    with pytest.raises(DegenerateCloudError, match=r"it looks like cm.*units='cm'"):
        fit_surface(carrot_cm)  # 20 cm across in cm: not "mm" (a 2 cm carrot)
    np.testing.assert_allclose(load_points(carrot_cm, units="cm"), carrot_cm / 100.0)
    np.testing.assert_allclose(load_points(egg.points * 1000.0, units="mm"), egg.points)
    with pytest.warns(UnitsWarning, match="read as mm"):
        load_points(egg.points * 1000.0)  # units="auto" on an array as on a file
    with pytest.raises(GeometryError, match="units must be one of"):
        load_points(egg.points, units="furlong")
    with pytest.raises(PointCloudError, match=r"shape \(N, 3\)"):
        load_points(np.zeros((4, 2)), units="mm")
    with pytest.raises(GeometryError, match=r"unknown option\(s\) 'seed'"):
        load_points(egg.points, seed=1)
