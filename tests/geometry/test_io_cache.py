"""File loading, the on-disk cache and resolve_surface, including their faults (issue 16):
corrupt or crafted entries, full or unwritable cache directories, one key per input, and
built-in names against same-named paths."""

from __future__ import annotations

import errno
import json
import os
import sys
import warnings

import numpy as np
import pytest

import rolling_env.geometry.cache as cache_module
from rolling_env.errors import GeometryError, PointCloudFileError, SurfaceFileError
from rolling_env.geometry import FittedSurface, load_points, resolve_surface
from rolling_env.geometry.cache import CACHE_ENV_VAR, CacheWarning, default_cache_dir
from rolling_env.geometry.objects import builtin_object, sample_mesh

trimesh = pytest.importorskip("trimesh")  # the [io] extra: trimesh and pypcd4

SMALL = {"n_points": 3000}


def write_cloud(path, points):
    """``points`` as a point-cloud file of ``path``'s suffix, written by the [io] libraries."""
    if path.suffix == ".pcd":
        from pypcd4 import PointCloud

        PointCloud.from_xyz_points(points).save(path)
    elif path.suffix == ".pts":  # a first line with the count, as open3d and scanners write
        np.savetxt(path, points, header=str(len(points)), comments="")
    else:
        trimesh.PointCloud(points).export(path, file_type=path.suffix[1:])


def write_mesh(path, vertices, triangles):
    trimesh.Trimesh(vertices, triangles, process=False).export(path)


@pytest.fixture(scope="module")
def egg():
    return builtin_object("egg", n_points=3000, outlier_fraction=0.0)


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".xyz", ".pts", ".npy"])
def test_point_cloud_files_roundtrip(tmp_path, egg, suffix):
    path = tmp_path / f"egg{suffix}"
    if suffix == ".npy":
        np.save(path, egg.points)
    else:
        write_cloud(path, egg.points)
    loaded = load_points(path)
    # pypcd4 writes float32 (~3e-9 m at 0.05 m); the text formats keep ~1e-10 m.
    np.testing.assert_allclose(loaded, egg.points, atol=1e-6)


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".xyz", ".pts", ".obj", ".stl", ".off"])
def test_files_written_by_open3d_read_alike(tmp_path, egg, suffix):
    """Files of another writer (open3d: binary .pcd, ASCII .ply, .pts with a count line)."""
    from rolling_env._optional import available, require_open3d

    if not available("open3d"):  # not installed, or (no libusb-1.0-0) not importable
        pytest.skip("open3d (the [open3d] extra) cannot be imported")
    o3d = require_open3d("writing files in a test")
    path = tmp_path / f"egg{suffix}"
    if suffix in (".obj", ".stl", ".off"):
        vertices, triangles = egg.truth.mesh()
        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(triangles)
        )
        mesh.compute_triangle_normals()
        assert o3d.io.write_triangle_mesh(str(path), mesh)
        points = load_points(path, n_points=2000, seed=1)
        assert egg.truth.distance(points).max() < 1e-5  # on the mesh (float32 .stl: ~1e-9)
        return
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(egg.points))
    assert o3d.io.write_point_cloud(str(path), cloud, write_ascii=suffix != ".pcd")
    np.testing.assert_allclose(load_points(path), egg.points, atol=1e-6)  # float32 .pcd


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply"])
def test_meshes_are_sampled_on_their_surface(tmp_path, egg, suffix):
    vertices, triangles = egg.truth.mesh()
    path = tmp_path / f"egg{suffix}"
    write_mesh(path, vertices, triangles)
    points = load_points(path, n_points=2000, seed=1)
    assert points.shape == (2000, 3)
    # sample_mesh's own draws on the mesh as written (no exact distance without open3d): the
    # format's rounding (float32 .stl and .ply, 8 digits .obj: ~1e-9 m) moves the odd draw that
    # sits on a face boundary of the area weights to a neighbouring face.
    expected = sample_mesh(vertices, triangles, 2000, np.random.default_rng(1))
    assert np.mean(np.all(np.abs(points - expected) < 1e-8, axis=1)) > 0.99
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


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the XDG layout is Linux's")
def test_default_cache_dir_follows_xdg_on_linux(tmp_path, monkeypatch):
    monkeypatch.delenv(CACHE_ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "rolling_env"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "rolling_env"


def test_cache_dir_from_environment_and_corrupt_entries(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_ENV_VAR, str(tmp_path / "env-cache"))
    assert default_cache_dir() == tmp_path / "env-cache"
    surface = resolve_surface("egg", **SMALL)
    (entry,) = (tmp_path / "env-cache").glob("*.npz")
    entry.write_bytes(b"corrupt")
    with pytest.warns(CacheWarning, match="unusable cache entry"):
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
    assert len(list((tmp_path / "c").glob("*.npz"))) == 1  # the same points: one entry
    monkeypatch.setattr(cache_module, "fit_surface", None)
    resolve_surface(path, cache_dir=tmp_path / "c")  # cached: fit_surface is not called


# --------------------------------------------------------------- faults (issue 16)


@pytest.fixture(scope="module")
def stored_egg(tmp_path_factory):
    """A small egg fit and the bytes of its cache entry (fitted once for the module)."""
    directory = tmp_path_factory.mktemp("egg-cache")
    surface = resolve_surface("egg", cache_dir=directory, **SMALL)
    (entry,) = directory.glob("*.npz")
    return surface, entry.name, entry.read_bytes()


def _members(raw: bytes, tmp_path) -> dict[str, np.ndarray]:
    scratch = tmp_path / "scratch.npz"
    scratch.write_bytes(raw)
    with np.load(scratch) as data:
        return {k: data[k] for k in data.files}


def _crafted(members: dict[str, np.ndarray], change: str) -> dict[str, np.ndarray]:
    """``members`` with one inconsistency of kind ``change``."""
    members = dict(members)
    report = json.loads(str(members["report"]))
    if change == "negated coefficients":
        members["coefficients"] = -members["coefficients"]
    elif change == "coefficients x 1000":
        members["coefficients"] = 1000.0 * members["coefficients"]
    elif change == "nan coefficient":
        members["coefficients"] = members["coefficients"].copy()
        members["coefficients"][1, 2, 0] = np.nan
    elif change == "radius crosses zero":
        members["coefficients"] = members["coefficients"].copy()
        members["coefficients"][3, :, 1] = 3.0 * members["coefficients"][3, :, 0]
    elif change == "alpha x 2":
        members["alpha"] = 2.0 * members["alpha"]
    elif change == "report: unexpected key":
        report["colour"] = "orange"
    elif change == "report: string for a number":
        report["n_used"] = "many"
    elif change == "report: list for a dict":
        report["n_removed"] = [1, 2]
    elif change == "report: not JSON":
        members["report"] = np.array("{not json")
    elif change == "report: short per-slice list":
        report["slice_n"] = report["slice_n"][:-1]
    elif change == "extra member":
        members["payload"] = np.zeros(3)
    elif change == "missing member":
        del members["curve_normals"]
    elif change == "curve positions as text":
        members["curve_positions"] = np.array(["x"] * 3)
    else:  # pragma: no cover
        raise AssertionError(change)
    if change.startswith("report:") and change != "report: not JSON":
        members["report"] = np.array(json.dumps(report))
    return members


CORRUPTIONS = ["truncated", "0-byte", "flipped byte", "not a zip"]
INCONSISTENCIES = [
    "negated coefficients",
    "coefficients x 1000",
    "nan coefficient",
    "radius crosses zero",
    "alpha x 2",
    "report: unexpected key",
    "report: string for a number",
    "report: list for a dict",
    "report: not JSON",
    "report: short per-slice list",
    "extra member",
    "missing member",
    "curve positions as text",
]


@pytest.mark.parametrize("fault", CORRUPTIONS + INCONSISTENCIES)
def test_a_bad_cache_entry_is_refitted_with_a_warning_naming_the_file(
    tmp_path, monkeypatch, stored_egg, fault
):
    surface, name, raw = stored_egg
    entry = tmp_path / name
    if fault == "truncated":
        entry.write_bytes(raw[: len(raw) // 2])
    elif fault == "0-byte":
        entry.write_bytes(b"")
    elif fault == "flipped byte":
        flipped = bytearray(raw)
        flipped[raw.find(surface.coefficients.tobytes()[:32]) + 5] ^= 0x01  # inside the data
        entry.write_bytes(bytes(flipped))
    elif fault == "not a zip":
        entry.write_bytes(os.urandom(2000))
    else:
        np.savez(entry, **_crafted(_members(raw, tmp_path), fault))
    with pytest.raises(SurfaceFileError, match=str(entry)):
        FittedSurface.load(entry)
    fits = []

    def counting_fit(points, **options):
        fits.append(options)
        return surface

    monkeypatch.setattr(cache_module, "fit_surface", counting_fit)
    with pytest.warns(CacheWarning, match="unusable cache entry") as caught:
        again = resolve_surface("egg", cache_dir=tmp_path, **SMALL)
    assert str(entry) in str(caught[0].message)
    assert len(fits) == 1 and again is surface
    # The refit replaced the entry: it loads again, equal to the fit, without a warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reloaded = resolve_surface("egg", cache_dir=tmp_path, **SMALL)
    np.testing.assert_array_equal(reloaded.coefficients, surface.coefficients)
    assert len(fits) == 1
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "scratch.npz") == [name]


def test_every_flipped_byte_is_caught_or_harmless(tmp_path, stored_egg):
    """One byte flipped anywhere (about 200 places): refused, or the very same surface."""
    surface, _, raw = stored_egg
    entry = tmp_path / "entry.npz"
    refused = 0
    for offset in np.linspace(0, len(raw) - 1, 200).astype(int):
        flipped = bytearray(raw)
        flipped[offset] ^= 0xFF
        entry.write_bytes(bytes(flipped))
        try:
            loaded = FittedSurface.load(entry)
        except SurfaceFileError:
            refused += 1
            continue
        np.testing.assert_array_equal(loaded.coefficients, surface.coefficients)
        np.testing.assert_array_equal(loaded.curve.positions, surface.curve.positions)
        # JSON form: the report holds NaN (slices without an error estimate), and NaN != NaN
        assert loaded.report.to_json() == surface.report.to_json(), offset
    assert refused >= 190  # only zip metadata (times, flags) may be flipped harmlessly


def test_bad_arrays_and_options_are_named_before_any_fit(tmp_path, monkeypatch):
    from rolling_env.errors import GeometryError, PointCloudError

    _refuse_fitting(monkeypatch)
    with pytest.raises(PointCloudError, match="cannot be converted to a float array"):
        resolve_surface([["a", "b", "c"]], cache_dir=tmp_path)
    with pytest.raises(PointCloudError, match=r"shape \(N, 3\), got \(4, 2\)"):
        resolve_surface(np.zeros((4, 2)), cache_dir=tmp_path)
    with pytest.raises(GeometryError, match=r"unknown fit option.*'n_slice'"):
        resolve_surface("egg", cache_dir=tmp_path, n_slice=10)
    assert list(tmp_path.iterdir()) == []


def test_a_clean_entry_loads_without_warning_and_keeps_every_report_field(tmp_path, stored_egg):
    surface, name, raw = stored_egg
    (tmp_path / name).write_bytes(raw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = FittedSurface.load(tmp_path / name)
    assert loaded.report.to_json() == surface.report.to_json()  # NaN-safe comparison


def _disk_full_savez(calls):
    real_savez = np.savez

    def savez(file, *args, **kwargs):
        calls.append(file)
        file.write(b"PK\x03\x04 partial")  # some bytes reach the disk, then it is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    return savez, real_savez


def test_full_disk_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch, stored_egg):
    surface, name, raw = stored_egg
    entry = tmp_path / name
    entry.write_bytes(raw)
    calls: list = []
    savez, _ = _disk_full_savez(calls)
    monkeypatch.setattr(np, "savez", savez)
    with pytest.raises(OSError, match="No space left") as caught:
        surface.save(entry)
    assert caught.value.errno == errno.ENOSPC and calls
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no *.tmp* left behind
    assert entry.read_bytes() == raw  # the previous entry is intact


def test_temporaries_of_killed_saves_are_cleaned_up(tmp_path, monkeypatch, stored_egg):
    surface, name, _ = stored_egg
    old, fresh = tmp_path / f".{name}.abc123.tmp", tmp_path / f".{name}.def456.tmp"
    old.write_bytes(b"PK partial")
    fresh.write_bytes(b"PK partial")
    hours_ago = os.stat(old).st_mtime - 2 * 3600
    os.utime(old, (hours_ago, hours_ago))
    monkeypatch.setattr(cache_module, "fit_surface", lambda points, **options: surface)
    resolve_surface("egg", cache_dir=tmp_path, **SMALL)
    assert not old.exists()
    assert fresh.exists()  # may belong to a save in progress in another process
    assert (tmp_path / name).is_file()


def test_full_cache_dir_warns_once_and_still_fits(tmp_path, monkeypatch, stored_egg):
    surface, _, _ = stored_egg
    calls: list = []
    savez, _ = _disk_full_savez(calls)
    monkeypatch.setattr(np, "savez", savez)
    monkeypatch.setattr(cache_module, "fit_surface", lambda points, **options: surface)
    monkeypatch.setattr(cache_module, "_UNWRITABLE_WARNED", set())
    cache = tmp_path / "full"
    with pytest.warns(CacheWarning, match="cannot write the surface cache") as caught:
        assert resolve_surface("egg", cache_dir=cache, **SMALL) is surface
        assert resolve_surface("banana", cache_dir=cache, **SMALL) is surface
    assert len(caught) == 1 and str(cache) in str(caught[0].message)
    assert "No space left" in str(caught[0].message)
    assert len(calls) == 2 and list(cache.iterdir()) == []


def test_unwritable_cache_dir_warns_once_then_works_without_caching(
    tmp_path, monkeypatch, stored_egg
):
    """A cache directory that cannot be created (its parent is a file; root ignores chmod)."""
    surface, _, _ = stored_egg
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("x")
    monkeypatch.setattr(cache_module, "_UNWRITABLE_WARNED", set())
    fits = []
    monkeypatch.setattr(
        cache_module, "fit_surface", lambda points, **options: fits.append(1) or surface
    )
    with pytest.warns(CacheWarning, match="cannot write") as caught:
        for _ in range(3):
            assert resolve_surface("egg", cache_dir=blocker / "cache", **SMALL) is surface
    assert len(caught) == 1 and str(blocker / "cache") in str(caught[0].message)
    assert len(fits) == 3
    assert blocker.read_text() == "x"


@pytest.fixture(scope="module")
def default_egg_cache(tmp_path_factory):
    """A cache holding the egg as ``rolling-env fit egg`` stores it (default options)."""
    from rolling_env.__main__ import main

    directory = tmp_path_factory.mktemp("cli-cache")
    assert main(["fit", "egg", "--json", "--cache-dir", str(directory)]) == 0
    return directory


def _refuse_fitting(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("this entry point must reuse the cached fit")

    monkeypatch.setattr(cache_module, "fit_surface", refuse)


def test_one_cache_entry_whichever_entry_point(tmp_path, monkeypatch, default_egg_cache, egg):
    """CLI ``fit``, ``gym.make``, ``resolve_surface`` and ``load_points`` + the cache share keys."""
    gym = pytest.importorskip("gymnasium")
    import rolling_env.envs.config as env_core
    from rolling_env.__main__ import main

    cloud = tmp_path / "egg.ply"
    write_cloud(cloud, egg.points)
    cache = tmp_path / "cache"
    # The CLI passes --n-points and --seed for files; gym.make passes nothing.
    assert main(["fit", str(cloud), "--json", "--cache-dir", str(cache)]) == 0
    capture = list(cache.glob("*.npz"))
    assert len(capture) == 1

    _refuse_fitting(monkeypatch)
    monkeypatch.setattr(env_core, "_SURFACES", {})
    resolve_surface(cloud, cache_dir=cache)
    resolve_surface(str(cloud), cache_dir=cache)
    resolve_surface(load_points(cloud), cache_dir=cache)
    monkeypatch.setenv(CACHE_ENV_VAR, str(cache))
    gym.make("RollingContact-v0", object=str(cloud)).close()
    assert list(cache.glob("*.npz")) == capture

    # Built-in: `rolling-env fit egg` stored it; the other entry points reuse it.
    monkeypatch.setenv(CACHE_ENV_VAR, str(default_egg_cache))
    gym.make("RollingContact-Egg-v0").close()
    resolve_surface("Egg")
    from_points = resolve_surface(load_points("egg"))
    assert from_points.report.source == "array"  # the label follows the caller
    assert len(list(default_egg_cache.glob("*.npz"))) == 1


@pytest.mark.parametrize("kind", ["file", "folder"])
def test_builtin_names_win_over_same_named_paths(tmp_path, monkeypatch, stored_egg, kind):
    """A file or folder named ``carrot`` in the working directory does not hide the built-in."""
    gym = pytest.importorskip("gymnasium")
    import rolling_env.envs.config as env_core
    from rolling_env.__main__ import main

    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    if kind == "file":
        (work / "carrot").write_bytes(b"\x00garbage")
    else:
        (work / "carrot").mkdir()
        (work / "carrot" / "scan.npy").write_bytes(b"")
    before = sorted((str(p), p.stat().st_size) for p in work.rglob("*"))
    monkeypatch.chdir(work)
    monkeypatch.setenv(CACHE_ENV_VAR, str(cache))
    monkeypatch.setattr(env_core, "_SURFACES", {})
    fitted = []
    surface, _, _ = stored_egg  # stands in for the carrot's fit, to keep the test fast

    def recording_fit(points, **options):
        fitted.append((points, options["source"]))
        return surface

    monkeypatch.setattr(cache_module, "fit_surface", recording_fit)
    # the carrot is fitted here, not taken from the package data (which would hide the points)
    monkeypatch.setattr(cache_module, "shipped_surface", lambda points, options: None)
    resolve_surface("carrot")
    (points, source), *others = fitted
    np.testing.assert_array_equal(points, builtin_object("carrot").points)
    assert source == "carrot" and not others
    # gym.make, the CLI and another letter case reuse that entry: the same built-in points.
    env = gym.make("RollingContact-v0", object="carrot")
    assert env.unwrapped.config.object_name == "carrot"
    env.close()
    assert main(["fit", "carrot", "--json"]) == 0
    assert resolve_surface("Carrot").report.source == "carrot"
    assert len(fitted) == 1 and len(list(cache.glob("*.npz"))) == 1
    # The explicit path means the path, with an error that names it.
    expected = "not a file" if kind == "folder" else "unsupported file type"
    for explicit in ("./carrot", str(work / "carrot")):
        with pytest.raises(PointCloudFileError, match=expected) as caught:
            resolve_surface(explicit)
        assert "carrot" in str(caught.value)  # io.py shows the path normalised
    assert sorted((str(p), p.stat().st_size) for p in work.rglob("*")) == before


# ------------------------------------------ issue 25: content digests, one name reader
@pytest.mark.fault
def test_an_altered_cache_entry_is_refitted_with_a_warning(tmp_path, monkeypatch, stored_egg):
    """Coefficients x 1.3 pass every physical check (a plausible, bigger egg), but not the
    SHA-256 of the content stored with the entry; an entry without one is refitted too."""
    surface, name, raw = stored_egg
    entry = tmp_path / name
    members = _members(raw, tmp_path)
    assert FittedSurface.load(_write(tmp_path / "as-stored.npz", members)).content_verified
    fits = []

    def counting_fit(points, **options):
        fits.append(options)
        return surface

    monkeypatch.setattr(cache_module, "fit_surface", counting_fit)
    altered = {**members, "coefficients": 1.3 * members["coefficients"]}
    with pytest.raises(SurfaceFileError, match="does not match the SHA-256"):
        FittedSurface.load(_write(entry, altered))
    with pytest.warns(CacheWarning, match=r"unusable cache entry.*does not match the SHA-256"):
        assert resolve_surface("egg", cache_dir=tmp_path, **SMALL) is surface
    legacy = {k: v for k, v in members.items() if "integrity" not in k}
    old = FittedSurface.load(_write(entry, legacy))  # an older file loads, unverified
    assert not old.content_verified
    np.testing.assert_array_equal(old.coefficients, surface.coefficients)
    with pytest.warns(CacheWarning, match=r"unusable cache entry.*no content digest"):
        resolve_surface("egg", cache_dir=tmp_path, **SMALL)
    assert len(fits) == 2
    with warnings.catch_warnings():  # the refit entry verifies again
        warnings.simplefilter("error")
        resolve_surface("egg", cache_dir=tmp_path, **SMALL)
    assert len(fits) == 2


def _write(path, members):
    np.savez(path, **members)
    return path


@pytest.mark.fault
def test_random_names_resolve_the_same_everywhere(tmp_path, monkeypatch):
    """``random-3`` is the env's random shape 3 in load_points, resolve_surface and the
    cache (one entry); a non-ASCII digit is no random-shape name."""
    from rolling_env.errors import UnknownObjectError
    from rolling_env.geometry.names import display_name, object_name
    from rolling_env.geometry.random_shapes import random_shape, random_surface

    np.testing.assert_array_equal(load_points("random-3"), random_shape(3).points)
    assert object_name("Random-03") == ("random", 3) and display_name("Random-03") == "random-3"
    surface = resolve_surface("random-3", cache_dir=tmp_path)
    assert surface.report.source == "random-3"

    def refuse(*args, **kwargs):
        raise AssertionError("random-3 must hit the entry its name wrote")

    monkeypatch.setattr(cache_module, "fit_surface", refuse)
    again = random_surface(3, cache_dir=tmp_path)  # how the envs fit random shape 3
    np.testing.assert_array_equal(again.coefficients, surface.coefficients)
    for name in ("random-\u0663", "random-\uff13"):  # Arabic-Indic and full-width 3
        assert object_name(name) is None
        with pytest.raises(UnknownObjectError, match=r"'random-<seed>' \(seed in ASCII digits\)"):
            load_points(name)
    with pytest.raises(GeometryError, match=r"unknown option\(s\) 'seed'.*random shape"):
        load_points("random-3", seed=1)  # its seed is its name
