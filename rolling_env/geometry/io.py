"""Loading point clouds: built-in objects or files (meshes, point clouds and .npy).

Coordinates are returned in metres (``units``). Meshes are sampled to points by area
(seeded, :func:`~rolling_env.geometry.objects.sample_mesh`). Files are read by libraries
of the ``[io]`` extra, imported lazily: trimesh (.ply, .obj, .stl, .off, .gltf, .glb and
the text clouds .xyz, .xyzn, .xyzrgb, .pts) and pypcd4 (.pcd); .npy needs only numpy, and
.fbx, which only open3d reads, needs the ``[open3d]`` extra. Truncated or corrupt files
raise :class:`PointCloudFileError` naming the file, also where a reader would return short
data silently (a truncated ASCII .ply or .pcd).
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Iterable
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env._optional import require, require_open3d
from rolling_env.errors import (
    GeometryError,
    PointCloudFileError,
    UnitsWarning,
    UnknownObjectError,
)
from rolling_env.geometry.cleaning import (
    MAX_EXTENT,
    UNIT_FACTORS,
    likely_units,
    robust_extent,
)
from rolling_env.geometry.names import NAMES_HELP, object_name
from rolling_env.geometry.objects import builtin_object, sample_mesh

FloatArray = NDArray[np.float64]

POINT_SUFFIXES = (".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts", ".npy")
MESH_SUFFIXES = (".obj", ".stl", ".off", ".gltf", ".glb", ".fbx")
SUFFIXES = (".ply", *POINT_SUFFIXES, *MESH_SUFFIXES)
"""Every readable suffix: see the module docstring for the library that reads each."""

DEFAULT_MESH_POINTS = 20_000
"""Points sampled from a mesh by default: the fit's accuracy saturates near 20k points
(benchmarks/results/geometry.md) while its time still grows with the count."""

BUILTIN_OPTIONS = (
    "seed",
    "n_points",
    "noise",
    "outlier_fraction",
    "density_contrast",
    "missing_patch",
)
FILE_OPTIONS = ("n_points", "seed", "mesh_sampling", "units")
LOAD_OPTIONS = tuple(sorted(set(BUILTIN_OPTIONS) | set(FILE_OPTIONS)))
"""Keyword options understood by :func:`load_points` (the others belong to fitting)."""


class PointArray(np.ndarray):
    """An (N, 3) float array that also says how its units were read (``units_note``)."""

    units_note: str = ""


def load_points(source: str | os.PathLike[str] | Any, **options: Any) -> FloatArray:
    """Points (N, 3) in metres from a built-in object name, a random shape, a file or an array.

    :param source: ``"carrot"``, ``"banana"``, ``"egg"``, ``"random-<seed>"`` (the scan of
        random shape ``seed``, :func:`~rolling_env.geometry.random_shapes.random_shape`;
        options :data:`RANDOM_OPTIONS`), a path with one of :data:`SUFFIXES`, or an (N, 3)
        array (option ``units`` only; non-finite rows dropped).
    :param options: for built-ins, the arguments of
        :func:`~rolling_env.geometry.objects.builtin_object` (``seed``, ``n_points``,
        ``noise``, ``outlier_fraction``, ``density_contrast``, ``missing_patch``); for
        meshes, ``n_points`` (default :data:`DEFAULT_MESH_POINTS`), ``seed`` (default 0)
        and ``mesh_sampling`` (``"surface"``, the default: area-weighted samples, so the
        density does not follow the mesh's triangle sizes; or ``"vertices"``); for every
        file, ``units``: ``"m"``, ``"cm"``, ``"mm"``, ``"in"`` or ``"auto"`` (default):
        a cloud 20 to 2000 units across is taken as millimetres, 2 to 20 as centimetres
        (no hand-held object is 20 m long), converted with a :class:`UnitsWarning`; the
        returned array's ``units_note`` says what was done and the fit report records it.
    :raises UnknownObjectError: a name that is neither a built-in nor a file.
    :raises PointCloudFileError: missing, unreadable, truncated or corrupt file,
        unsupported suffix, or no points in it.
    """
    named = object_name(source)
    if named is not None:
        return named_points(named, options)
    if not isinstance(source, str | os.PathLike):
        _check_options(options, ("units",), "an array")
        return _array_to_metres(source, options.get("units", "auto"))
    _check_options(options, FILE_OPTIONS, "a file")
    units = _checked_units(options.pop("units", "auto"))
    path = Path(source)
    suffix = path.suffix.lower()
    if not path.exists():
        if not suffix and isinstance(source, str):
            raise UnknownObjectError(f"{source!r} is neither {NAMES_HELP} nor an existing file")
        raise PointCloudFileError(f"point-cloud file {str(path)!r} does not exist")
    if not path.is_file():
        raise PointCloudFileError(f"{str(path)!r} is not a file")
    if suffix not in SUFFIXES:
        raise PointCloudFileError(
            f"unsupported file type {suffix or '(none)'!r} for {str(path)!r}; "
            f"supported: {', '.join(SUFFIXES)}"
        )
    try:
        with open(path, "rb") as handle:
            head = handle.read(4096)
    except OSError as exc:
        raise PointCloudFileError(f"{str(path)!r} cannot be read: {exc.strerror or exc}") from exc
    if not head:
        raise PointCloudFileError(f"{str(path)!r} is empty (0 bytes)")
    points = _load_npy(path) if suffix == ".npy" else _load_file(path, suffix, **options)
    if points.shape[0] == 0:
        raise PointCloudFileError(
            f"{str(path)!r} holds no points (the reader found none: the file is empty, "
            f"corrupt or not a valid {suffix} file)"
        )
    finite = np.all(np.isfinite(points), axis=1)
    points = np.ascontiguousarray(points[finite])
    if points.shape[0] == 0:
        raise PointCloudFileError(f"{str(path)!r} holds no finite point coordinates")
    return _to_metres(points, units, path)


RANDOM_OPTIONS = ("n_points", "noise", "outlier_fraction", "density_contrast", "missing_patch")
"""Options of a random shape's scan (its seed is in its name)."""


def named_points(named: tuple[str, str | int], options: dict[str, Any]) -> FloatArray:
    """The cloud of a name read by :func:`~rolling_env.geometry.names.object_name`.

    :param named: ``("builtin", name)`` or ``("random", seed)``.
    :param options: :data:`BUILTIN_OPTIONS` or :data:`RANDOM_OPTIONS`.
    """
    kind, value = named
    if kind == "builtin":
        _check_options(options, BUILTIN_OPTIONS, "a built-in object")
        return builtin_object(str(value), **options).points
    from rolling_env.geometry.random_shapes import random_shape  # imports the cache: lazy

    _check_options(options, RANDOM_OPTIONS, "a random shape (its seed is in its name)")
    return random_shape(int(value), **options).points


def _checked_units(units: Any) -> str:
    if units not in (*UNIT_FACTORS, "auto"):
        raise GeometryError(
            f"units must be one of {', '.join(map(repr, (*UNIT_FACTORS, 'auto')))}, got {units!r}"
        )
    return str(units)


def _array_to_metres(source: Any, units: Any) -> FloatArray:
    """An (N, 3) array given in ``units`` as metres (``"auto"``: see :func:`load_points`)."""
    from rolling_env.geometry.cleaning import as_points

    units = _checked_units(units)
    points = as_points(source, nonfinite="drop")
    return _to_metres(points, units, Path("the array"))


def _to_metres(points: FloatArray, units: str, path: Path) -> FloatArray:
    """Divide by the unit's factor; ``"auto"`` picks mm or cm from the size (see above)."""
    extent = float(np.max(np.ptp(points, axis=0)))
    note = f"coordinates read as {units}"
    if units == "auto":
        units, note = "m", "coordinates taken as metres (units='auto')"
        detected, stray = likely_units(extent), ""
        if detected is None and extent > MAX_EXTENT:  # a few stray points far away?
            robust = robust_extent(points)
            detected = likely_units(robust)
            if detected is not None:
                stray = (
                    f" (a few stray points make it {extent:.4g} units across; the central "
                    "99.8 % of the points decide)"
                )
                extent = robust
        if detected is not None:
            units = detected
            note = (
                f"{path.name} is {extent:.4g} units across{stray}, too large for a hand-held "
                f"object in metres: read as {units} (divided by {UNIT_FACTORS[units]:g}, "
                f"{extent / UNIT_FACTORS[units] * 1e3:.1f} mm across); pass units='m' to "
                "keep metres"
            )
            warnings.warn(note, UnitsWarning, stacklevel=3)
    result = (points / UNIT_FACTORS[units]).view(PointArray)
    result.units_note = note
    return result


def _check_options(options: dict[str, Any], allowed: tuple[str, ...], what: str) -> None:
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise GeometryError(
            f"unknown option(s) {', '.join(map(repr, unknown))} for loading {what}; "
            f"valid: {', '.join(allowed)}"
        )


def _load_npy(path: Path) -> FloatArray:
    try:
        array = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise PointCloudFileError(f"{str(path)!r} is not a readable .npy array: {exc}") from exc
    if isinstance(array, np.lib.npyio.NpzFile):
        names = ", ".join(array.files)
        array.close()
        raise PointCloudFileError(
            f"{str(path)!r} is a .npz archive (arrays: {names}), not a .npy array: save the "
            "(N, 3) array with np.save, or load the archive and pass the array"
        )
    if array.ndim != 2 or array.shape[1] < 3 or not np.issubdtype(array.dtype, np.number):
        raise PointCloudFileError(
            f"{str(path)!r} holds an array of shape {array.shape} and dtype {array.dtype}; "
            "expected numbers of shape (N, 3)"
        )
    return np.asarray(array[:, :3], dtype=np.float64)


def _load_file(
    path: Path,
    suffix: str,
    n_points: int = DEFAULT_MESH_POINTS,
    seed: int = 0,
    mesh_sampling: str = "surface",
) -> FloatArray:
    """Points of a file other than .npy: a mesh sampled by area, or a cloud's points (N, 3)."""
    if mesh_sampling not in ("surface", "vertices"):
        raise GeometryError(f"mesh_sampling must be 'surface' or 'vertices', got {mesh_sampling!r}")
    if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 1:
        raise GeometryError(f"n_points must be a positive integer, got {n_points!r}")
    if suffix == ".pcd":
        return _read_pcd(path)
    vertices, triangles = _read_open3d(path) if suffix == ".fbx" else _read_trimesh(path, suffix)
    if triangles.shape[0] == 0:
        if suffix in MESH_SUFFIXES and vertices.shape[0] == 0:
            raise PointCloudFileError(f"{str(path)!r} holds no mesh or points")
        return vertices  # a cloud, or a mesh file with vertices only
    if mesh_sampling == "vertices":
        return vertices
    bad = ~np.all(np.isfinite(vertices), axis=1)
    if np.any(bad):
        # Faces on NaN/inf vertices have no area to sample from: skip them.
        triangles = triangles[~np.any(bad[triangles], axis=1)]
        if triangles.shape[0] == 0:
            raise PointCloudFileError(
                f"{str(path)!r}: every face uses a vertex with NaN/inf coordinates"
            )
        warnings.warn(
            f"{path.name}: {int(bad.sum())} mesh vertices have NaN/inf coordinates;"
            " the faces using them are skipped",
            UserWarning,
            stacklevel=4,
        )
    return sample_mesh(vertices, triangles, n_points, np.random.default_rng(seed))


_XYZ_LIKE = (".xyz", ".xyzn", ".xyzrgb", ".pts")
"""Text clouds, one point a row (x y z first); trimesh's xyz reader takes them all."""


def _read_trimesh(path: Path, suffix: str) -> tuple[FloatArray, NDArray[np.int64]]:
    """Vertices (V, 3) and triangles (F, 3) (F = 0 for a cloud) of a file trimesh reads.

    Every mesh of a scene (.glb, .gltf, .obj with several objects) is placed by its scene
    transform and concatenated. ``process=False`` keeps the file's vertices as written (no
    merging or dropping), as ``mesh_sampling="vertices"`` promises.
    """
    trimesh = require("trimesh", f"reading {suffix} files")
    source: Path | BytesIO = path
    if suffix == ".pts":
        # open3d's and many scanners' .pts: an optional first line with the point count.
        first, _, rest = path.read_bytes().partition(b"\n")
        source = BytesIO(rest if len(first.split()) == 1 else first + b"\n" + rest)
    file_type = "xyz" if suffix in _XYZ_LIKE else suffix[1:]
    try:
        scene = trimesh.load_scene(source, file_type=file_type, process=False)
    except Exception as exc:  # trimesh's parsers raise ValueError, IndexError, KeyError, ...
        raise _unreadable(path, suffix, exc) from exc
    if suffix == ".ply":
        _check_ply_counts(path, scene.geometry.values())
    parts = scene.dump()  # copies moved by their scene transforms
    meshes = [part for part in parts if len(getattr(part, "faces", ())) > 0]
    if meshes:
        mesh = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
        return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    clouds = [np.asarray(part.vertices, np.float64).reshape(-1, 3) for part in parts]
    points = np.concatenate(clouds) if clouds else np.zeros((0, 3))
    return points, np.zeros((0, 3), np.int64)


def _check_ply_counts(path: Path, geometries: Iterable[Any]) -> None:
    """Refuse a PLY whose elements hold fewer rows than its header declares.

    trimesh refuses a binary PLY of the wrong length itself, but reads a truncated ASCII one
    silently short; its ``_ply_raw`` metadata keeps the declared ``length`` and the ``data``
    read (a structured array, or for ASCII a dict of columns).
    """
    for geometry in geometries:
        for name, element in geometry.metadata.get("_ply_raw", {}).items():
            data = element.get("data")
            if data is None:
                continue
            read = len(data) if isinstance(data, np.ndarray) else len(next(iter(data.values())))
            if read < element["length"]:
                raise PointCloudFileError(
                    f"{str(path)!r} is truncated: its header declares {_ply_declared(path)} "
                    f"but the file holds only {read} {name} rows"
                )


def _ply_declared(path: Path) -> str:
    """What a PLY header declares, e.g. ``"3000 vertex, 5996 face"``, for messages."""
    with open(path, "rb") as handle:
        head = handle.read(4096)
    found = re.findall(rb"^element\s+(\S+)\s+(\d+)", head, flags=re.MULTILINE)
    return ", ".join(f"{int(count)} {name.decode(errors='replace')}" for name, count in found)


def _unreadable(path: Path, suffix: str, exc: Exception) -> PointCloudFileError:
    """The error for a file its reader refused, naming the file and the reader's reason."""
    if suffix == ".ply" and "unexpected length" in str(exc):  # trimesh's binary size check
        return PointCloudFileError(
            f"{str(path)!r} is truncated or corrupt: its header declares "
            f"{_ply_declared(path)}, and the binary data after it has another length"
        )
    return PointCloudFileError(
        f"{str(path)!r} is not a readable {suffix[1:].upper()} file "
        f"({type(exc).__name__}: {exc}): the file is corrupt or of another format"
    )


def _read_pcd(path: Path) -> FloatArray:
    """The x, y, z fields of a PCL .pcd file (ascii, binary or binary_compressed), via pypcd4."""
    pypcd4 = require("pypcd4", "reading .pcd files")
    try:
        cloud = pypcd4.PointCloud.from_path(path)
        points = np.asarray(cloud.numpy(("x", "y", "z")), dtype=np.float64)
    except Exception as exc:  # pypcd4 raises ValueError, UnicodeDecodeError, KeyError, ...
        raise _unreadable(path, ".pcd", exc) from exc
    declared = int(cloud.metadata.points)
    if points.shape[0] < declared:  # pypcd4 reads a truncated ASCII .pcd silently short
        raise PointCloudFileError(
            f"{str(path)!r} is truncated: its header declares {declared} points but the file "
            f"holds only {points.shape[0]}"
        )
    return points


def _read_open3d(path: Path) -> tuple[FloatArray, NDArray[np.int64]]:
    """Vertices and triangles of an .fbx mesh: open3d (the [open3d] extra) alone reads FBX."""
    o3d = require_open3d("reading .fbx files (no other supported library reads FBX)")
    verbosity = o3d.utility.get_verbosity_level()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    try:
        mesh = o3d.io.read_triangle_mesh(str(path))
    finally:
        o3d.utility.set_verbosity_level(verbosity)
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.triangles, np.int64)
