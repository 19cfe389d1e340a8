"""Units, file formats and corrupt files: named errors that name the file (issues 12, 16)."""

from __future__ import annotations

import os
import sys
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
from rolling_env.geometry.objects import builtin_object, sample_mesh

trimesh = pytest.importorskip("trimesh")  # the [io] extra: trimesh and pypcd4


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
    path = tmp_path / "egg.off"
    trimesh.Trimesh(vertices, triangles, process=False).export(path)
    points = load_points(path, n_points=2000)
    assert points.shape == (2000, 3)
    # sample_mesh's draws on the mesh as written (8-digit .off: see the no-open3d test below)
    expected = sample_mesh(vertices, triangles, 2000, np.random.default_rng(0))
    assert np.mean(np.all(np.abs(points - expected) < 1e-8, axis=1)) > 0.99
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(egg.points).export(cloud)
    assert load_points(cloud).shape == egg.points.shape
    only_vertices = tmp_path / "vertices.obj"
    only_vertices.write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in egg.points))
    np.testing.assert_array_equal(load_points(only_vertices), egg.points)  # read as a cloud


def test_truncated_binary_ply_names_the_file(tmp_path, egg):
    path = tmp_path / "egg.ply"
    cloud = trimesh.PointCloud(egg.points)
    cloud.export(path, encoding="binary")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(
        PointCloudFileError, match=r"egg\.ply' is truncated or corrupt: .*3000 vertex"
    ):
        load_points(path)
    ascii_path = tmp_path / "ascii.ply"
    cloud.export(ascii_path, encoding="ascii")
    lines = ascii_path.read_bytes().splitlines(keepends=True)
    ascii_path.write_bytes(b"".join(lines[: len(lines) // 2]))
    with pytest.raises(PointCloudFileError, match=r"ascii\.ply' is truncated: .*3000 vertex"):
        load_points(ascii_path)


def test_truncated_and_corrupt_pcd_names_the_file(tmp_path, egg):
    from pypcd4 import Encoding, PointCloud

    cloud = PointCloud.from_xyz_points(egg.points)
    for encoding in (Encoding.ASCII, Encoding.BINARY):
        path = tmp_path / f"{encoding.value}.pcd"
        cloud.save(path, encoding=encoding)
        if encoding is Encoding.ASCII:
            lines = path.read_bytes().splitlines(keepends=True)
            path.write_bytes(b"".join(lines[: len(lines) // 2]))
        else:
            path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
        with pytest.raises(
            PointCloudFileError, match=rf"{encoding.value}\.pcd' is (truncated|not a readable PCD)"
        ):
            load_points(path)
    noise = tmp_path / "noise.pcd"
    noise.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(PointCloudFileError, match=r"noise\.pcd' is not a readable PCD file"):
        load_points(noise)


def test_fbx_without_open3d_names_the_extra(tmp_path, monkeypatch):
    from rolling_env.errors import MissingDependencyError

    path = tmp_path / "scan.fbx"
    path.write_bytes(b"Kaydara FBX Binary  \x00")
    monkeypatch.setitem(sys.modules, "open3d", None)  # `import open3d` raises ImportError
    with pytest.raises(MissingDependencyError, match=r"\.fbx files.*\[open3d\] extra"):
        load_points(path)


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


def test_every_suffix_but_fbx_reads_without_open3d(tmp_path, monkeypatch, egg):
    """The default install (core + [io]) reads every format but .fbx: open3d is never needed."""
    from pypcd4 import PointCloud

    from rolling_env.geometry.io import SUFFIXES

    monkeypatch.setitem(sys.modules, "open3d", None)  # `import open3d` raises ImportError
    vertices, triangles = egg.truth.mesh()
    mesh = trimesh.Trimesh(vertices, triangles, process=False)
    for suffix in sorted(set(SUFFIXES) - {".fbx"}):
        path = tmp_path / f"egg{suffix}"
        if suffix in (".obj", ".stl", ".off", ".glb", ".gltf"):
            mesh.export(path)
            points = load_points(path, n_points=500)
            assert points.shape == (500, 3), suffix
            # The very samples of the mesh as written (open3d's exact distance is blocked here).
            # The format rounds coordinates (float32 in .stl/.glb, 8 digits in trimesh's .obj
            # and .off: ~1e-9 m), which moves the odd sample whose draw sits on a face boundary
            # of the area weights to a neighbouring face: 99 % of the rows must agree.
            expected = sample_mesh(vertices, triangles, 500, np.random.default_rng(0))
            same = np.all(np.abs(points - expected) < 1e-8, axis=1)
            assert same.mean() > 0.99, (suffix, same.mean())
            continue
        if suffix == ".npy":
            np.save(path, egg.points)
        elif suffix == ".pcd":
            PointCloud.from_xyz_points(egg.points).save(path)
        elif suffix == ".ply":
            trimesh.PointCloud(egg.points).export(path)
        else:  # text clouds: x y z first, then normals or colours as the suffix says
            extra = {".xyzn": 3, ".xyzrgb": 3, ".pts": 1}.get(suffix, 0)
            rows = np.hstack([egg.points, np.zeros((len(egg.points), extra))])
            np.savetxt(path, rows, header=str(len(rows)) if suffix == ".pts" else "", comments="")
        # float32 .ply and .pcd: ~3e-9 m at 0.05 m
        np.testing.assert_allclose(load_points(path), egg.points, atol=1e-6, err_msg=suffix)
    assert sys.modules["open3d"] is None  # nothing replaced the block: open3d was not imported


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
    path = tmp_path / "nan.obj"
    trimesh.Trimesh(vertices, triangles, process=False).export(path)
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
@pytest.mark.fault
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


@pytest.mark.fault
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
