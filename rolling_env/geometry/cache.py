"""On-disk cache of fitted surfaces, keyed by a hash of the fitted points and the options.

The cache directory is, in order: the ``cache_dir`` argument, the environment variable
``ROLLING_ENV_CACHE_DIR``, or the user cache directory of :mod:`platformdirs`
(``$XDG_CACHE_HOME/rolling_env``, ``~/.cache/rolling_env`` on Linux,
``~/Library/Caches/rolling_env`` on macOS, ``%LOCALAPPDATA%\\rolling_env\\Cache`` on
Windows). Entries are ``<sha256>.npz`` files written atomically; delete the directory to
clear the cache.

The key is the SHA-256 of the points that are fitted (after loading, so a built-in name,
its file, and the array of :func:`load_points` all share one entry), the complete fit
options and :data:`ALGORITHM_VERSION`. An entry that cannot be read, fails the checks of
:meth:`FittedSurface.load`, or whose content does not match the SHA-256 stored in it when it
was written (or has none) is refitted and replaced, with a :class:`CacheWarning` naming
the file; a directory that cannot be written gives one :class:`CacheWarning` per process
and fitting goes on without storing. Without an entry, the surfaces shipped with the package
(the built-in objects and the default random bank: :mod:`rolling_env.geometry.shipped`)
are used, and stored in the cache, before anything is fitted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import platformdirs
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import GeometryError, SurfaceFileError
from rolling_env.geometry.cleaning import as_points
from rolling_env.geometry.fit import fit_options, fit_surface
from rolling_env.geometry.fitted_surface import FORMAT_VERSION, FittedSurface
from rolling_env.geometry.io import LOAD_OPTIONS, load_points, named_points
from rolling_env.geometry.names import display_name, object_name
from rolling_env.geometry.shipped import shipped_surface

ALGORITHM_VERSION = "geometry-3"  # 3: end caps, quality gate, units (issue 12)
"""Version of the fitting code, part of every cache key: bump it whenever the pipeline's
output changes, so entries written by older fitting code are refitted, not reused."""

CACHE_ENV_VAR = "ROLLING_ENV_CACHE_DIR"


class CacheWarning(UserWarning):
    """A cache entry was unusable and is refitted, or the cache directory is not writable."""


_UNWRITABLE_WARNED: set[str] = set()
"""Cache directories already reported as not writable in this process (warned once)."""


def default_cache_dir() -> Path:
    """The user cache directory of rolling_env (see the module docstring)."""
    override = os.environ.get(CACHE_ENV_VAR)
    if override:
        return Path(override).expanduser()
    return platformdirs.user_cache_path("rolling_env", appauthor=False)


def cache_key(points: NDArray[np.float64], options: dict[str, Any]) -> str:
    """SHA-256 over the points' shape and bytes, the fit options and the code versions.

    :param points: the (N, 3) float64 C-contiguous cloud that is fitted (metres).
    :param options: the complete fit options (:func:`~rolling_env.geometry.fit.fit_options`).
    """
    digest = hashlib.sha256()
    header = {"algorithm": ALGORITHM_VERSION, "format": FORMAT_VERSION, "shape": points.shape}
    digest.update(json.dumps(header, sort_keys=True).encode())
    digest.update(json.dumps(options, sort_keys=True, default=repr).encode())
    digest.update(points.tobytes())
    return digest.hexdigest()


def input_points(
    obj: str | os.PathLike[str] | ArrayLike, **load_options: Any
) -> tuple[NDArray[np.float64], str]:
    """The cloud to fit for an ``object`` argument, and its label for the fit report.

    Built-in names win over same-named files (see :mod:`rolling_env.geometry.names`).

    :param obj: a built-in name, ``"random-<seed>"``, a path accepted by :func:`load_points`
        or an (N, 3) array.
    :param load_options: :data:`~rolling_env.geometry.io.LOAD_OPTIONS`.
    :return: points (N, 3) float64 C-contiguous (metres) and ``"carrot"``, ``"random-3"``,
        the path or ``"array"``.
    """
    named = object_name(obj)
    if named is not None:  # "carrot", "random-3": the one name reading of every layer
        points, label = named_points(named, load_options), str(display_name(obj))
    elif isinstance(obj, str | os.PathLike):
        points, label = load_points(obj, **load_options), os.fspath(obj)
    else:
        points, label = np.asarray(obj, dtype=np.float64), "array"
    return np.ascontiguousarray(points, dtype=np.float64), label


def resolve_surface(
    obj: str | os.PathLike[str] | FittedSurface | ArrayLike,
    cache_dir: str | os.PathLike[str] | None = None,
    use_cache: bool = True,
    **options: Any,
) -> FittedSurface:
    """A :class:`FittedSurface` for a built-in name, a file, a point array or a surface.

    Fits go through the on-disk cache: the first call fits and stores, later calls with
    the same points and options load the stored surface in milliseconds, whichever way
    the points were given (``"carrot"``, ``rolling-env fit carrot``, ``gym.make(...,
    object="carrot")`` or ``load_points("carrot")`` all hit one entry).

    :param obj: ``"carrot"``, ``"banana"``, ``"egg"`` (these names win over a same-named
        file in the working directory: write ``./carrot`` for the file), a path accepted by
        :func:`load_points`, an (N, 3) array (metres) or a :class:`FittedSurface`
        (returned unchanged).
    :param cache_dir: cache directory (default: see :func:`default_cache_dir`).
    :param use_cache: read and write the cache (False: always fit, store nothing).
    :param options: loading options (:data:`~rolling_env.geometry.io.LOAD_OPTIONS`) and fit
        options (:data:`~rolling_env.geometry.fit.DEFAULT_OPTIONS`, ``progress``).
    :raises GeometryError: (subclasses) for an unusable input or option; never for a bad
        cache entry, which is refitted with a :class:`CacheWarning`.
    """
    if isinstance(obj, FittedSurface):
        return obj
    load_opts = {k: v for k, v in options.items() if k in LOAD_OPTIONS}
    fit_opts = {k: v for k, v in options.items() if k not in LOAD_OPTIONS}
    progress = fit_opts.pop("progress", False)
    label = fit_opts.pop("source", None)
    complete_options = fit_options(**fit_opts)  # bad options fail before any loading
    if not isinstance(obj, str | os.PathLike):  # a clear error for a malformed array
        obj = as_points(obj, nonfinite=complete_options["nonfinite"])
    points, source = input_points(obj, **load_opts)
    source = source if label is None else str(label)
    if not use_cache:
        return fit_surface(points, source=source, progress=progress, **fit_opts)

    directory = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    entry = directory / f"{cache_key(points, complete_options)}.npz"
    if entry.is_file():
        try:
            surface = FittedSurface.load(entry)
            if not surface.content_verified:  # an entry must prove it is what was stored
                raise SurfaceFileError(
                    f"{str(entry)!r} has no content digest (written by an older version, or "
                    "altered), so its content cannot be verified"
                )
        except GeometryError as exc:
            cause = str(exc) if str(entry) in str(exc) else f"{str(entry)!r}: {exc}"
            warnings.warn(
                f"refitting {source}: unusable cache entry {cause}", CacheWarning, stacklevel=2
            )
        else:
            surface.report = dataclasses.replace(surface.report, source=source)
            return surface
    fitted = shipped_surface(points, complete_options)  # package data: no fit needed
    if fitted is None:
        fitted = fit_surface(points, source=source, progress=progress, **fit_opts)
    else:
        fitted.report = dataclasses.replace(fitted.report, source=source)
    _store(fitted, entry)
    return fitted


STALE_TEMPORARY_SECONDS = 3600.0
"""Age after which a temporary file of :meth:`FittedSurface.save` counts as abandoned."""


def _store(surface: FittedSurface, entry: Path) -> None:
    """Save ``surface`` at ``entry``; a directory that cannot be written warns once.

    Also removes temporary files that a killed process left (older than
    :data:`STALE_TEMPORARY_SECONDS`; younger ones may belong to a save in progress).
    """
    try:
        surface.save(entry)
        cutoff = time.time() - STALE_TEMPORARY_SECONDS
        for leftover in entry.parent.glob(".*.npz.*.tmp"):
            with contextlib.suppress(OSError):
                if leftover.stat().st_mtime < cutoff:
                    leftover.unlink()
    except OSError as exc:
        directory = str(entry.parent)
        if directory not in _UNWRITABLE_WARNED:
            _UNWRITABLE_WARNED.add(directory)
            warnings.warn(
                f"cannot write the surface cache in {directory!r} ({exc}); surfaces are fitted "
                f"afresh in every process until it is writable (or set {CACHE_ENV_VAR} to a "
                "writable directory)",
                CacheWarning,
                stacklevel=3,
            )
