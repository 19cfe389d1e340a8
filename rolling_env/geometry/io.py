"""Loading point clouds: built-in objects or files (any format open3d reads, and .npy).

Coordinates are returned in metres (``units``). Meshes are sampled to points by area
(seeded); files are read through open3d (imported lazily), except .npy, which needs only
numpy. Truncated or corrupt files raise :class:`PointCloudFileError` naming the file:
open3d itself only prints to stderr and returns zeros or nothing.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env._optional import require_open3d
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
from rolling_env.geometry.names import NAMES_HELP, builtin_name, object_name
from rolling_env.geometry.objects import builtin_object, sample_mesh

FloatArray = NDArray[np.float64]

POINT_SUFFIXES = (".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts", ".npy")
MESH_SUFFIXES = (".obj", ".stl", ".off", ".gltf", ".glb", ".fbx")
SUFFIXES = (".ply", *POINT_SUFFIXES, *MESH_SUFFIXES)
"""Every format open3d reads (meshes and point clouds), and numpy's .npy."""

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


def is_builtin(source: Any) -> bool:
    """True if ``source`` is exactly a built-in name; ``./carrot`` or a ``Path`` is a path.

    Built-in names win over same-named files in the working directory
    (:func:`rolling_env.geometry.names.builtin_name`).
    """
    return builtin_name(source) is not None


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
    if suffix == ".ply":
        _check_ply(path, head)
    points = _load_npy(path) if suffix == ".npy" else _load_open3d(path, suffix, **options)
    if points.shape[0] == 0:
        raise PointCloudFileError(
            f"{str(path)!r} holds no points (open3d read nothing: the file is empty, corrupt "
            f"or not a valid {suffix} file)"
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


_PLY_SIZES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
    "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
    "double": 8, "float64": 8,
}  # fmt: skip


def _check_ply(path: Path, head: bytes) -> None:
    """Refuse a PLY file whose header is missing or whose body is shorter than declared.

    open3d reads a truncated binary PLY with only a message on stderr, returning the
    declared number of points with zeros (or stale memory) in the missing rows.
    """
    if not head.startswith(b"ply"):
        raise PointCloudFileError(
            f"{str(path)!r} is not a readable PLY file (it does not start with 'ply'): the "
            "file is corrupt or of another format"
        )
    end = head.find(b"end_header")
    if end < 0:
        raise PointCloudFileError(f"{str(path)!r} has no complete PLY header ('end_header')")
    body_start = head.index(b"\n", end) + 1 if b"\n" in head[end:] else len(head)
    header = head[:end].decode("ascii", errors="replace").splitlines()
    fmt = next((line.split()[1] for line in header if line.startswith("format")), "ascii")
    elements: list[tuple[str, int, int, bool]] = []  # name, count, fixed bytes, has lists
    for line in header:
        words = line.split()
        if words[:1] == ["element"] and len(words) >= 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), 0, False))
        elif words[:1] == ["property"] and elements:
            name, count, size, lists = elements[-1]
            if len(words) >= 5 and words[1] == "list":
                # A list holds its count and at least three indices (a triangle).
                size += _PLY_SIZES.get(words[2], 1) + 3 * _PLY_SIZES.get(words[3], 4)
                lists = True
            else:
                size += _PLY_SIZES.get(words[1], 4) if len(words) >= 2 else 0
            elements[-1] = (name, count, size, lists)
    body = path.stat().st_size - body_start
    declared = ", ".join(f"{count} {name}" for name, count, _, _ in elements)
    if fmt.startswith("binary"):
        needed = sum(count * size for _, count, size, _ in elements)
        if body < needed:
            raise PointCloudFileError(
                f"{str(path)!r} is truncated: its header declares {declared} ({needed} "
                f"bytes at least) but the file holds only {body} bytes after the header"
            )
    else:
        with open(path, "rb") as handle:
            handle.seek(body_start)
            lines = sum(1 for line in handle if line.strip())
        needed = sum(count for _, count, _, _ in elements)
        if lines < needed:
            raise PointCloudFileError(
                f"{str(path)!r} is truncated: its header declares {declared} ({needed} "
                f"lines) but the file holds only {lines} data lines"
            )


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


def _load_open3d(
    path: Path,
    suffix: str,
    n_points: int = DEFAULT_MESH_POINTS,
    seed: int = 0,
    mesh_sampling: str = "surface",
) -> FloatArray:
    if mesh_sampling not in ("surface", "vertices"):
        raise GeometryError(f"mesh_sampling must be 'surface' or 'vertices', got {mesh_sampling!r}")
    if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 1:
        raise GeometryError(f"n_points must be a positive integer, got {n_points!r}")
    o3d = require_open3d(f"reading {suffix} files")
    verbosity = o3d.utility.get_verbosity_level()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    try:
        if suffix in MESH_SUFFIXES or suffix == ".ply":
            mesh = o3d.io.read_triangle_mesh(str(path))
            vertices = np.asarray(mesh.vertices, dtype=np.float64)
            triangles = np.asarray(mesh.triangles, dtype=np.int64)
            if triangles.shape[0] > 0:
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
            if suffix in MESH_SUFFIXES:
                if vertices.shape[0] == 0:
                    raise PointCloudFileError(f"{str(path)!r} holds no mesh or points")
                return vertices
        fmt = {".xyz": "xyz", ".pts": "pts"}.get(suffix, "auto")
        cloud = o3d.io.read_point_cloud(str(path), format=fmt)
        return np.asarray(cloud.points, dtype=np.float64)
    finally:
        o3d.utility.set_verbosity_level(verbosity)
