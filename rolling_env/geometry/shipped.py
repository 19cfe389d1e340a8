"""Fitted surfaces shipped with the package, so that a fresh install never fits them.

The built-in objects (``carrot``, ``banana``, ``egg``) and the shapes of the default random
bank (``RollingContact-Random-v1``: 64 shapes from seed 0) are deterministic, so their
fitted surfaces are package data (``rolling_env/geometry/data/``, written by
``scripts/ship_surfaces.py``). :func:`~rolling_env.geometry.cache.resolve_surface` looks
here when its cache has no entry, and copies a hit into the cache (where the geodesic table
built later is stored with it).

An entry is used only for the pipeline that produced it, checked three ways:

- the manifest's ``algorithm`` and ``format`` equal the current
  :data:`~rolling_env.geometry.cache.ALGORITHM_VERSION` and
  :data:`~rolling_env.geometry.fitted_surface.FORMAT_VERSION` (a bumped version makes every
  entry stale: the objects are fitted as before, and tests/geometry/test_shipped.py fails
  until the data are regenerated);
- the entry's ``options`` digest equals the digest of the complete fit options asked for;
- the input cloud matches the entry's :func:`fingerprint` (point count exactly, and sample
  points within :data:`FINGERPRINT_ATOL`), so a changed object generator or scan sampler is
  detected, while a CPU whose libm rounds the sampler's last bits differently still hits.

Clouds whose fit the quality gate rejects (a few seeds of the random bank, which skips
them) are listed too, with the gate's message, so that no process refits them to find out.

The fingerprint is not the cache's SHA-256 of the points' bytes on purpose: those bytes can
differ in the last bits between CPUs (vectorised ``sin``/``cos``), and the data must serve
every install.
"""

from __future__ import annotations

import functools
import hashlib
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import FitQualityError, GeometryError
from rolling_env.geometry.fitted_surface import FORMAT_VERSION, FittedSurface

DATA_DIR = Path(__file__).resolve().parent / "data"
"""Directory of the shipped surfaces and their ``manifest.json``."""

MANIFEST = "manifest.json"

FINGERPRINT_POINTS = 32
"""Points of the cloud (evenly spaced in its order) held in a :func:`fingerprint`."""

FINGERPRINT_ATOL = 1e-9
"""Largest difference (metres) of a fingerprint coordinate that still counts as the same
cloud: far above the rounding of the sampler on another CPU (coordinates of ~0.1 m carry
~1e-17 m of rounding, amplified by at most a few hundred operations), far below any real
change of an object or of the scan sampling (the simulated sensor noise alone is 0.5 mm)."""


def fingerprint(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """A small CPU-independent summary of a cloud: its mean and ``FINGERPRINT_POINTS`` points.

    :param points: (N, 3) float64 cloud (metres).
    :return: (FINGERPRINT_POINTS + 1, 3) float64 (metres).
    """
    points = np.asarray(points, dtype=np.float64)
    picks = np.linspace(0, points.shape[0] - 1, FINGERPRINT_POINTS).round().astype(np.int64)
    return np.vstack([points.mean(axis=0), points[picks]])


def options_digest(options: dict[str, Any]) -> str:
    """SHA-256 of the complete fit options (as the cache key serialises them)."""
    return hashlib.sha256(json.dumps(options, sort_keys=True, default=repr).encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def manifest() -> dict[str, Any]:
    """The shipped manifest (``{"algorithm", "format", "entries": [...]}``); empty if none."""
    path = DATA_DIR / MANIFEST
    if not path.is_file():
        return {"algorithm": None, "format": None, "entries": []}
    result: dict[str, Any] = json.loads(path.read_text())
    return result


def is_current(data: dict[str, Any]) -> bool:
    """Whether a manifest was written by the current pipeline (versions equal)."""
    from rolling_env.geometry.cache import ALGORITHM_VERSION

    return bool(data.get("algorithm") == ALGORITHM_VERSION and data.get("format") == FORMAT_VERSION)


def find_entry(
    points: NDArray[np.float64],
    options: dict[str, Any],
    kind: str = "entries",
    data: dict[str, Any] | None = None,
) -> dict[str, Any] | None:
    """The manifest record of a cloud and complete fit options, or None (module docstring).

    :param points: (N, 3) float64 cloud that would be fitted (metres).
    :param options: complete fit options (:func:`~rolling_env.geometry.fit.fit_options`).
    :param kind: ``"entries"`` (shipped surfaces) or ``"rejected"`` (clouds whose fit the
        quality gate rejects, with the error's message).
    :param data: another manifest of the same layout (default: the shipped surfaces'; the
        shipped atlases have their own, :mod:`.atlas_cache`).
    """
    data = manifest() if data is None else data
    records = data.get(kind) or []
    if not records or not is_current(data):
        return None
    digest = options_digest(options)
    candidates = [
        record
        for record in records
        if record["options"] == digest and record["n_points"] == points.shape[0]
    ]
    if not candidates:
        return None
    mark = fingerprint(points)
    for record in candidates:
        stored = np.asarray(record["fingerprint"], dtype=np.float64)
        if stored.shape == mark.shape and np.all(np.abs(stored - mark) <= FINGERPRINT_ATOL):
            return record
    return None


def shipped_surface(points: NDArray[np.float64], options: dict[str, Any]) -> FittedSurface | None:
    """The shipped surface of a cloud and complete fit options, or None if none matches.

    The returned surface has ``path`` None (it is not a cache entry: the caller stores it),
    so nothing is ever written into the package directory.

    :raises FitQualityError: the cloud is one whose fit the quality gate rejects (a random
        shape skipped by the bank), with the gate's message (``quality`` and ``surface``
        are None: refit with ``use_cache=False`` to inspect them).
    """
    rejected = find_entry(points, options, "rejected")
    if rejected is not None:
        raise FitQualityError(rejected["error"])
    entry = find_entry(points, options)
    if entry is None:
        return None
    try:
        surface = FittedSurface.load(DATA_DIR / entry["file"])
    except GeometryError as exc:  # a damaged install: fit as without the data, and say so
        from rolling_env.geometry.cache import CacheWarning

        warnings.warn(f"fitting {entry['source']}: unusable shipped surface {exc}", CacheWarning, 3)
        return None
    surface.path = None
    return surface
