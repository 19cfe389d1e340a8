"""File loading, the on-disk cache and resolve_surface."""

from __future__ import annotations

import numpy as np
import pytest

import rolling_env.geometry.cache as cache_module
from rolling_env.geometry import FittedSurface, load_points, resolve_surface
from rolling_env.geometry.cache import CACHE_ENV_VAR, default_cache_dir
from rolling_env.geometry.objects import builtin_object

o3d = pytest.importorskip("open3d")

SMALL = {"n_points": 3000}


@pytest.fixture(scope="module")
def egg():
    return builtin_object("egg", n_points=3000, outlier_fraction=0.0)


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".xyz", ".pts", ".npy"])
def test_point_cloud_files_roundtrip(tmp_path, egg, suffix):
    path = tmp_path / f"egg{suffix}"
    if suffix == ".npy":
        np.save(path, egg.points)
    else:
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(egg.points))
        assert o3d.io.write_point_cloud(str(path), cloud, write_ascii=suffix != ".pcd")
    loaded = load_points(path)
    np.testing.assert_allclose(loaded, egg.points, atol=1e-6)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply"])
def test_meshes_are_sampled_on_their_surface(tmp_path, egg, suffix):
    vertices, triangles = egg.truth.mesh()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles)
    )
    if suffix == ".stl":
        mesh.compute_triangle_normals()
    path = tmp_path / f"egg{suffix}"
    assert o3d.io.write_triangle_mesh(str(path), mesh)
    points = load_points(path, n_points=2000, seed=1)
    assert points.shape == (2000, 3)
    assert egg.truth.distance(points).max() < 1e-5
    np.testing.assert_array_equal(points, load_points(path, n_points=2000, seed=1))
    assert load_points(path, mesh_sampling="vertices").shape[0] >= 0.5 * len(vertices)


def test_builtin_names_load():
    points = load_points("Carrot", n_points=1000, noise=0.0, outlier_fraction=0.0)
    assert points.shape == (1000, 3)


def test_resolve_surface_uses_the_cache(tmp_path, monkeypatch):
    first = resolve_surface("egg", cache_dir=tmp_path, **SMALL)
    assert len(list(tmp_path.glob("*.npz"))) == 1

    def refuse(*args, **kwargs):
        raise AssertionError("the second call must not fit")

    monkeypatch.setattr(cache_module, "fit_surface", refuse)
    second = resolve_surface("egg", cache_dir=tmp_path, **SMALL)
    np.testing.assert_array_equal(second.coefficients, first.coefficients)
    assert isinstance(second, FittedSurface)
    assert resolve_surface(second) is second
    # Different options are a different entry.
    with pytest.raises(AssertionError, match="must not fit"):
        resolve_surface("egg", cache_dir=tmp_path, n_points=3000, n_slices=40)


def test_cache_dir_from_environment_and_corrupt_entries(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV_VAR, str(tmp_path / "env-cache"))
    assert default_cache_dir() == tmp_path / "env-cache"
    surface = resolve_surface("egg", **SMALL)
    (entry,) = (tmp_path / "env-cache").glob("*.npz")
    entry.write_bytes(b"corrupt")
    again = resolve_surface("egg", **SMALL)  # refitted and rewritten
    np.testing.assert_allclose(again.coefficients, surface.coefficients)
    assert FittedSurface.load(entry).v_range == surface.v_range


def test_resolve_files_and_arrays(tmp_path, egg, monkeypatch):
    path = tmp_path / "egg.npy"
    np.save(path, egg.points)
    from_file = resolve_surface(path, cache_dir=tmp_path / "c")
    from_array = resolve_surface(egg.points, cache_dir=tmp_path / "c")
    np.testing.assert_allclose(from_file.coefficients, from_array.coefficients)
    assert from_file.report.source == str(path)
    assert len(list((tmp_path / "c").glob("*.npz"))) == 2
    monkeypatch.setattr(cache_module, "fit_surface", None)
    resolve_surface(path, cache_dir=tmp_path / "c")  # cached: fit_surface is not called
