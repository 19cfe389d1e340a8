"""Loading point clouds: built-in objects or files (.ply .pcd .xyz .pts .npy .obj .stl).

All coordinates are metres. Meshes are sampled to points (area-weighted, seeded); files
are read through open3d (imported lazily), except .npy, which needs only numpy.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env._optional import require_open3d
from rolling_env.errors import GeometryError, PointCloudFileError, UnknownObjectError
from rolling_env.geometry.objects import BUILTIN_NAMES, builtin_object, sample_mesh

FloatArray = NDArray[np.float64]

POINT_SUFFIXES = (".pcd", ".xyz", ".pts", ".npy")
MESH_SUFFIXES = (".obj", ".stl")
SUFFIXES = (".ply", *POINT_SUFFIXES, *MESH_SUFFIXES)

BUILTIN_OPTIONS = (
    "seed",
    "n_points",
    "noise",
    "outlier_fraction",
    "density_contrast",
    "missing_patch",
)
FILE_OPTIONS = ("n_points", "seed", "mesh_sampling")
LOAD_OPTIONS = tuple(sorted(set(BUILTIN_OPTIONS) | set(FILE_OPTIONS)))
"""Keyword options understood by :func:`load_points` (the others belong to fitting)."""


def is_builtin(source: Any) -> bool:
    """True if ``source`` names a built-in object (and is not an existing file)."""
    return isinstance(source, str) and source.lower() in BUILTIN_NAMES and not Path(source).exists()


def load_points(source: str | os.PathLike[str], **options: Any) -> FloatArray:
    """Points (N, 3) in metres from a built-in object name or a file.

    :param source: ``"carrot"``, ``"banana"``, ``"egg"`` or a path with one of
        :data:`SUFFIXES`.
    :param options: for built-ins, the arguments of
        :func:`~rolling_env.geometry.objects.builtin_object` (``seed``, ``n_points``,
        ``noise``, ``outlier_fraction``, ``density_contrast``, ``missing_patch``); for
        meshes, ``n_points`` (default 20000), ``seed`` (default 0) and ``mesh_sampling``
        (``"surface"``, the default, or ``"vertices"``).
    :raises UnknownObjectError: a name that is neither a built-in nor a file.
    :raises PointCloudFileError: missing file, unsupported suffix, or no points in it.
    """
    if is_builtin(source):
        _check_options(options, BUILTIN_OPTIONS, "a built-in object")
        return builtin_object(str(source).lower(), **options).points
    _check_options(options, FILE_OPTIONS, "a file")
    path = Path(source)
    suffix = path.suffix.lower()
    if not path.exists():
        if not suffix and isinstance(source, str):
            raise UnknownObjectError(
                f"{source!r} is neither a built-in object ({', '.join(BUILTIN_NAMES)}) "
                "nor an existing file"
            )
        raise PointCloudFileError(f"point-cloud file {str(path)!r} does not exist")
    if not path.is_file():
        raise PointCloudFileError(f"{str(path)!r} is not a file")
    if suffix not in SUFFIXES:
        raise PointCloudFileError(
            f"unsupported file type {suffix or '(none)'!r} for {str(path)!r}; "
            f"supported: {', '.join(SUFFIXES)}"
        )
    points = _load_npy(path) if suffix == ".npy" else _load_open3d(path, suffix, **options)
    if points.shape[0] == 0:
        raise PointCloudFileError(f"{str(path)!r} holds no points")
    finite = np.all(np.isfinite(points), axis=1)
    return np.ascontiguousarray(points[finite])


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
    except (ValueError, OSError) as exc:
        raise PointCloudFileError(f"{str(path)!r} is not a readable .npy array: {exc}") from exc
    if array.ndim != 2 or array.shape[1] < 3 or not np.issubdtype(array.dtype, np.number):
        raise PointCloudFileError(
            f"{str(path)!r} holds an array of shape {array.shape} and dtype {array.dtype}; "
            "expected numbers of shape (N, 3)"
        )
    return np.asarray(array[:, :3], dtype=np.float64)


def _load_open3d(
    path: Path, suffix: str, n_points: int = 20_000, seed: int = 0, mesh_sampling: str = "surface"
) -> FloatArray:
    if mesh_sampling not in ("surface", "vertices"):
        raise GeometryError(f"mesh_sampling must be 'surface' or 'vertices', got {mesh_sampling!r}")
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
