"""On-disk cache of fitted surfaces, keyed by a hash of the input and the options.

The cache directory is, in order: the ``cache_dir`` argument, the environment variable
``ROLLING_ENV_CACHE_DIR``, or the user cache directory (``$XDG_CACHE_HOME/rolling_env``,
``~/.cache/rolling_env`` on Linux, ``~/Library/Caches/rolling_env`` on macOS,
``%LOCALAPPDATA%\\rolling_env\\Cache`` on Windows). Entries are ``<sha256>.npz`` files
written atomically; delete the directory to clear the cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rolling_env.errors import GeometryError
from rolling_env.geometry.fit import fit_options, fit_surface
from rolling_env.geometry.fitted_surface import FORMAT_VERSION, FittedSurface
from rolling_env.geometry.io import LOAD_OPTIONS, is_builtin, load_points
from rolling_env.geometry.objects import builtin_object

ALGORITHM_VERSION = "geometry-2"
"""Bumped whenever the pipeline's output changes, so stale cache entries are not reused."""

CACHE_ENV_VAR = "ROLLING_ENV_CACHE_DIR"


def default_cache_dir() -> Path:
    """The user cache directory of rolling_env (see the module docstring)."""
    override = os.environ.get(CACHE_ENV_VAR)
    if override:
        return Path(override).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
        return base / "rolling_env" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "rolling_env"
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "rolling_env"


def cache_key(kind: str, content: bytes, options: dict[str, Any]) -> str:
    """SHA-256 over the input's bytes, the options and the algorithm/format versions."""
    digest = hashlib.sha256()
    header = {"kind": kind, "algorithm": ALGORITHM_VERSION, "format": FORMAT_VERSION}
    digest.update(json.dumps(header, sort_keys=True).encode())
    digest.update(json.dumps(options, sort_keys=True, default=repr).encode())
    digest.update(content)
    return digest.hexdigest()


def resolve_surface(
    obj: str | os.PathLike[str] | FittedSurface | ArrayLike,
    cache_dir: str | os.PathLike[str] | None = None,
    use_cache: bool = True,
    **options: Any,
) -> FittedSurface:
    """A :class:`FittedSurface` for a built-in name, a file, a point array or a surface.

    Fits go through the on-disk cache: the first call fits and stores, later calls with
    the same input and options load the stored surface in milliseconds.

    :param obj: ``"carrot"``, ``"banana"``, ``"egg"``, a path accepted by
        :func:`load_points`, an (N, 3) array (metres) or a :class:`FittedSurface`
        (returned unchanged).
    :param cache_dir: cache directory (default: see :func:`default_cache_dir`).
    :param use_cache: read and write the cache (False: always fit, store nothing).
    :param options: loading options (:data:`~rolling_env.geometry.io.LOAD_OPTIONS`) and fit
        options (:data:`~rolling_env.geometry.fit.DEFAULT_OPTIONS`, ``progress``).
    """
    if isinstance(obj, FittedSurface):
        return obj
    load_opts = {k: v for k, v in options.items() if k in LOAD_OPTIONS}
    fit_opts = {k: v for k, v in options.items() if k not in LOAD_OPTIONS}
    progress = fit_opts.pop("progress", False)
    keyed_options = {"load": load_opts, "fit": fit_options(**fit_opts)}
    points = None
    if isinstance(obj, str | os.PathLike) and is_builtin(obj):
        name = str(obj).lower()
        # The built-in generator is deterministic: key on its arguments, not its output.
        defaults = {
            k: p.default
            for k, p in inspect.signature(builtin_object).parameters.items()
            if k != "name"
        }
        keyed_options["load"] = {**defaults, **load_opts}
        key = cache_key(f"builtin:{name}", b"", keyed_options)
        source = name
    elif isinstance(obj, str | os.PathLike):
        path = Path(obj)
        if path.is_file():
            content = path.read_bytes()
        else:
            load_points(obj, **load_opts)  # raises the specific error
            raise GeometryError(f"cannot read {str(obj)!r}")  # pragma: no cover
        key = cache_key(f"file{path.suffix.lower()}", content, keyed_options)
        source = str(path)
    else:
        points = np.ascontiguousarray(np.asarray(obj, dtype=np.float64))
        key = cache_key("array", points.tobytes() + str(points.shape).encode(), keyed_options)
        source = "array"

    directory = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    entry = directory / f"{key}.npz"
    if use_cache and entry.is_file():
        try:
            return FittedSurface.load(entry)
        except GeometryError:
            pass  # a stale or corrupt entry is refitted and overwritten
    if points is None:
        points = load_points(obj, **load_opts)  # type: ignore[arg-type]
    surface = fit_surface(points, source=source, progress=progress, **fit_opts)
    if use_cache:
        # A read-only cache directory must not make fitting fail.
        with contextlib.suppress(OSError):
            surface.save(entry)
    return surface
