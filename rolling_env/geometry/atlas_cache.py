"""The fitted object's atlas (tube and blended caps) for a name, a file or a cloud, cached.

:func:`resolve_atlas` is to :func:`~.fitted_atlas.atlas_from_fit` what
:func:`~.cache.resolve_surface` is to :func:`~.fit.fit_surface`: it takes a built-in name,
a file path, an (N, 3) array or an :class:`~rolling_env.atlas.Atlas` (returned unchanged),
fits :func:`~.caps.fit_atlas_charts` + :func:`~.fitted_atlas.atlas_from_fit` once, and keeps
the result on disk. It reuses the surface cache's machinery rather than a copy of it:

- the directory (:func:`~.cache.default_cache_dir`), the key (:func:`~.cache.cache_key` of
  the loaded points and the complete options: fit, cap and atlas options, ``strict`` and
  :data:`ATLAS_VERSION`; the file is ``atlas-<key>.npz``);
- the file: the atlas's tube, a :class:`~.fitted_surface.FittedSurface` saved atomically
  with its content digest (:meth:`~.fitted_surface.FittedSurface.save`, through the
  cache's ``_store``), with the caps' defining numbers attached (:data:`ATTACHED`:
  centre, frame, spline, blend angles, cone, margins). Loading rebuilds every chart from
  exactly those numbers with the constructors :func:`~.fitted_atlas.atlas_from_fit` uses
  (:func:`~.fitted_atlas.blended_cap_chart`), so a cached atlas is the same atlas (tested
  bitwise on chart points and derivatives);
- a bad entry (unreadable, altered, missing arrays) is refitted with a
  :class:`~.cache.CacheWarning`; an unwritable directory warns once.

Without an entry, the atlases of the built-in objects shipped with the package
(``rolling_env/geometry/data/atlases/``, written by :func:`ship_atlases`, matched by
:func:`~.shipped.find_entry` as the v1 surfaces are) are used, and stored in the cache,
before anything is fitted. A fit prints one line on stderr first (:func:`note_fitting`), as
the compiled kernels do (:mod:`rolling_env._compile_note`): it takes a few seconds on an
idle core (benchmarks/results/atlas_fit.md), far longer on a loaded machine.
"""

from __future__ import annotations

import inspect
import io
import json
import math
import os
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.atlas import Atlas, Chart, TubeChart
from rolling_env.errors import GeometryError, SurfaceFileError
from rolling_env.geometry.blended_cap import BlendedCapChart, BlendedRadius, RayTable
from rolling_env.geometry.cache import (
    ALGORITHM_VERSION,
    CacheWarning,
    _store,
    cache_key,
    default_cache_dir,
    input_points,
)
from rolling_env.geometry.cap_spline import SplineRadius
from rolling_env.geometry.caps import CAP_OPTIONS, cap_options, fit_atlas_charts
from rolling_env.geometry.cleaning import as_points
from rolling_env.geometry.fit import DEFAULT_OPTIONS, fit_options
from rolling_env.geometry.fitted_atlas import atlas_from_fit, blended_cap_chart
from rolling_env.geometry.fitted_surface import (
    DIGEST_MEMBER,
    FORMAT_VERSION,
    FittedSurface,
    content_digest,
)
from rolling_env.geometry.io import LOAD_OPTIONS
from rolling_env.geometry.shipped import DATA_DIR, find_entry, fingerprint, options_digest

FloatArray = NDArray[np.float64]

ATLAS_VERSION = "atlas-1"
"""Version of the atlas construction (caps, blend, the stored numbers), part of every key:
bump it whenever :func:`~.caps.fit_atlas_charts` or :func:`~.fitted_atlas.atlas_from_fit`
changes its output (the tube's own :data:`~.cache.ALGORITHM_VERSION` is in the key too)."""

ATTACHED = "atlas"
"""Name of the arrays attached to the stored tube (:meth:`FittedSurface.attach_arrays`)."""

ATLAS_OPTIONS: dict[str, Any] = {
    name: inspect.signature(atlas_from_fit).parameters[name].default
    for name in ("enter_fraction", "leave_fraction", "blend_deg", "cap_max_deg", "refit")
}
"""Options of :func:`~.fitted_atlas.atlas_from_fit` and their defaults (read from its
signature: one definition)."""

SHIPPED_DIR = DATA_DIR / "atlases"
"""Directory of the shipped atlases and their ``manifest.json``."""


def expected_fit_seconds(n_points: int) -> float:
    """Rough wall-clock seconds of a whole atlas fit of ``n_points`` on one idle core:
    about 2.5 s plus 0.1 s per 1000 points (3-5 s at 5k-20k points:
    benchmarks/results/atlas_fit.md); two to six times that on a loaded machine."""
    return 2.5 + 1e-4 * n_points


def note_fitting(source: str, n_points: int, directory: Path | None) -> None:
    """Print one line on stderr before a fit (every fit takes seconds, :func:`expected_fit_seconds`,
    so that the wait is not a silent hang; a cached or shipped atlas prints nothing).

    :param directory: the cache directory the result goes to (None: not cached).
    """
    seconds = expected_fit_seconds(n_points)
    where = f"once: cached in {directory}" if directory is not None else "not cached"
    print(
        f"rolling_env: fitting the whole-object atlas of {source} ({n_points} points; about "
        f"{seconds:.0f} s of one idle core, longer under load; {where})",
        file=sys.stderr,
        flush=True,
    )


def split_options(options: dict[str, Any]) -> tuple[dict[str, Any], ...]:
    """``options`` split into load, fit, cap and atlas options (each a dict).

    :raises GeometryError: a name that none of them knows (listing the valid names).
    """
    groups: tuple[dict[str, Any], ...] = ({}, {}, {}, {})
    known = (
        set(LOAD_OPTIONS),
        set(DEFAULT_OPTIONS) | {"progress", "source"},
        set(CAP_OPTIONS),
        set(ATLAS_OPTIONS),
    )
    unknown = []
    for name, value in options.items():
        for group, names in zip(groups, known, strict=True):
            if name in names:
                group[name] = value
                break
        else:
            unknown.append(name)
    if unknown:
        valid = sorted(set().union(*known))
        raise GeometryError(
            f"unknown atlas option(s) {', '.join(map(repr, sorted(unknown)))}; valid options: "
            f"{', '.join(valid)}"
        )
    return groups


def atlas_options(**options: Any) -> dict[str, Any]:
    """:data:`ATLAS_OPTIONS` updated with ``options`` (checked by :func:`atlas_from_fit`
    itself when it runs; here only the names and numeric types)."""
    merged = {**ATLAS_OPTIONS, **options}
    for name, value in merged.items():
        default = ATLAS_OPTIONS[name]
        if isinstance(default, bool):
            ok = isinstance(value, bool | np.bool_)
        else:
            ok = isinstance(value, int | float | np.number) and not isinstance(value, bool)
            ok = ok and math.isfinite(float(value))
        if not ok:
            raise GeometryError(f"atlas option {name!r} must be like {default!r}, got {value!r}")
    return {
        k: (bool(v) if isinstance(ATLAS_OPTIONS[k], bool) else float(v)) for k, v in merged.items()
    }


def complete_options(
    strict: bool, fit: dict[str, Any], cap: dict[str, Any], atlas: dict[str, Any]
) -> dict[str, Any]:
    """Everything an atlas depends on besides the points (the key's options)."""
    return {
        "atlas_version": ATLAS_VERSION,
        "fit": fit_options(**{k: v for k, v in fit.items() if k not in ("progress", "source")}),
        "cap": cap_options(**cap),
        "atlas": atlas_options(**atlas),
        "strict": bool(strict),
    }


# ---------------------------------------------------------------------- storing an atlas
def atlas_arrays(atlas: Atlas) -> tuple[FittedSurface, dict[str, np.ndarray]]:
    """The tube and the arrays that define ``atlas`` (an :func:`atlas_from_fit` result).

    :raises GeometryError: an atlas of other charts (not a fitted tube + blended caps).
    """
    tube, *caps = atlas.charts
    if not (isinstance(tube, TubeChart) and isinstance(tube.surface, FittedSurface)):
        raise GeometryError("only a fitted atlas (a fitted tube first) can be stored")
    arrays: dict[str, np.ndarray] = {
        "trusted": np.array(tube.trusted, dtype=float),
        "margins": np.array([atlas.enter_margin, atlas.leave_margin, atlas.tolerance]),
        "caps": np.array([cap.name for cap in caps], dtype=str),
    }
    for i, cap in enumerate(caps):
        if not (
            isinstance(cap, BlendedCapChart)
            and isinstance(cap.radius.spline, SplineRadius)
            and cap.radius.tube is tube.surface
        ):
            raise GeometryError(f"chart {cap.name!r} is not a blended cap over the atlas's tube")
        radius, spline = cap.radius, cap.radius.spline
        assert isinstance(spline, SplineRadius)  # checked above; for the type checker
        arrays[f"cap{i}_centre"] = radius.centre
        arrays[f"cap{i}_frame"] = radius.frame
        arrays[f"cap{i}_spline"] = spline.coefficients
        arrays[f"cap{i}_angles"] = np.array(
            [
                spline.half_width,
                radius.theta_a,
                radius.theta_b,
                radius.theta_domain,
                cap.max_angle,
                *radius.v_range,
            ]
        )
        table = radius.table
        arrays[f"cap{i}_table"] = np.stack([table.u, table.v, table.s])
        arrays[f"cap{i}_table_grid"] = np.array([table.theta0, table.d_theta, table.n_phi])
    return tube.surface, arrays


def rebuild_atlas(surface: FittedSurface, arrays: dict[str, np.ndarray]) -> Atlas:
    """The atlas stored by :func:`store_atlas` (same charts, same numbers).

    :param surface: the stored tube over the fit's whole range; the atlas's tube is the
        same tube over ``arrays["v_range"]`` (the trimmed range, as
        :func:`~.caps.trimmed_tube` builds it).

    :raises SurfaceFileError: missing or malformed arrays.
    """
    path = str(surface.path) if surface.path is not None else "the stored atlas"
    try:
        v_lo, v_hi = (float(x) for x in arrays["v_range"])
        surface = FittedSurface(
            surface.breaks, surface.coefficients, surface.alpha, (v_lo, v_hi),
            surface.curve, surface.report,
        )  # fmt: skip
        names = [str(name) for name in np.atleast_1d(arrays["caps"])]
        lo, hi = (float(x) for x in arrays["trusted"])
        enter, leave, tolerance = (float(x) for x in arrays["margins"])
        charts: list[Chart] = [TubeChart(surface, trusted=(lo, hi))]
        for i, name in enumerate(names):
            half_width, theta_a, theta_b, domain, max_angle, v0, v1 = (
                float(x) for x in arrays[f"cap{i}_angles"]
            )
            spline = SplineRadius(half_width, np.asarray(arrays[f"cap{i}_spline"], dtype=float))
            table = None
            if f"cap{i}_table" in arrays:  # absent from the shipped atlases (kept small)
                theta0, d_theta, n_phi = (float(x) for x in arrays[f"cap{i}_table_grid"])
                u, v, s = np.asarray(arrays[f"cap{i}_table"], dtype=float)
                table = RayTable(theta0, d_theta, int(n_phi), u, v, s)
            radius = BlendedRadius(
                spline, surface, arrays[f"cap{i}_centre"], arrays[f"cap{i}_frame"],
                theta_a, theta_b, domain, (v0, v1), table=table,
            )  # fmt: skip
            charts.append(blended_cap_chart(radius, max_angle, name))
        return Atlas(charts, enter, leave, tolerance)
    except (KeyError, ValueError, TypeError, GeometryError) as exc:
        raise SurfaceFileError(f"{path!r} is not a usable fitted atlas: {exc!r}") from exc


def store_atlas(atlas: Atlas, entry: Path) -> None:
    """Save ``atlas`` at ``entry`` through the surface cache's atomic writer (warns once if
    the directory cannot be written)."""
    surface, arrays = atlas_arrays(atlas)
    arrays["v_range"] = np.array(surface.v_range, dtype=float)
    # saved over the fit's whole range (as its report says); the atlas's tube is trimmed
    full_range = (float(surface.report.v_range[0]), float(surface.report.v_range[1]))
    stored = FittedSurface(
        surface.breaks, surface.coefficients, surface.alpha, full_range,
        surface.curve, surface.report,
    )  # fmt: skip
    stored.attach_arrays(ATTACHED, arrays)
    _store(stored, entry)


def load_atlas(path: str | os.PathLike[str]) -> Atlas:
    """Read an atlas written by :func:`store_atlas` (its content digest must match).

    :raises SurfaceFileError: an unreadable, altered or incomplete file.
    """
    surface = FittedSurface.load(path)
    if not surface.content_verified:
        raise SurfaceFileError(f"{str(path)!r} has no content digest, so it cannot be verified")
    arrays = surface.attached_arrays(ATTACHED)
    if arrays is None:
        raise SurfaceFileError(f"{str(path)!r} holds a surface, not a fitted atlas")
    return rebuild_atlas(surface, arrays)


# ---------------------------------------------------------------------- shipped atlases
def _shipped_manifest() -> dict[str, Any]:
    path = SHIPPED_DIR / "manifest.json"
    if not path.is_file():
        return {"algorithm": None, "format": None, "entries": []}
    result: dict[str, Any] = json.loads(path.read_text())
    return result


def shipped_atlas(points: FloatArray, options: dict[str, Any]) -> Atlas | None:
    """The shipped atlas of a cloud and complete options (:func:`complete_options`), or
    None (matched as the shipped surfaces are: :func:`~.shipped.find_entry`)."""
    entry = find_entry(points, options, data=_shipped_manifest())
    if entry is None:
        return None
    try:
        return load_atlas(SHIPPED_DIR / entry["file"])
    except GeometryError as exc:  # a damaged install: fit as without the data, and say so
        warnings.warn(f"fitting {entry['source']}: unusable shipped atlas {exc}", CacheWarning, 3)
        return None


def ship_atlases(sources: list[str], directory: Path = SHIPPED_DIR) -> list[dict[str, Any]]:
    """Fit the atlases of ``sources`` (built-in names) at the default options, without the
    cache, and write them (compressed) with a ``manifest.json`` into ``directory``.

    :return: the manifest's entries.
    """
    options = complete_options(True, {}, {}, {})
    directory.mkdir(parents=True, exist_ok=True)
    entries = []
    for source in sources:
        points = input_points(source)[0]
        atlas = resolve_atlas(points, use_cache=False, source=source)
        file = f"{source}.npz"
        with tempfile.TemporaryDirectory() as tmp:
            store_atlas(atlas, Path(tmp) / file)
            with np.load(Path(tmp) / file, allow_pickle=False) as archive:
                members = {name: archive[name] for name in archive.files if "_table" not in name}
        # without the guess tables (rebuilt on loading), so recompute the content digest
        members[DIGEST_MEMBER] = np.array(content_digest(members))
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **members)
        (directory / file).write_bytes(buffer.getvalue())
        entries.append(
            {
                "source": source,
                "file": file,
                "n_points": int(points.shape[0]),
                "fingerprint": fingerprint(points).tolist(),
                "options": options_digest(options),
            }
        )
    manifest = {"algorithm": ALGORITHM_VERSION, "format": FORMAT_VERSION, "entries": entries}
    manifest["atlas_version"] = ATLAS_VERSION
    (directory / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return entries


# ---------------------------------------------------------------------- the entry point
def resolve_atlas(
    obj: str | os.PathLike[str] | Atlas | ArrayLike,
    cache_dir: str | os.PathLike[str] | None = None,
    use_cache: bool = True,
    strict: bool = True,
    **options: Any,
) -> Atlas:
    """The fitted :class:`~rolling_env.atlas.Atlas` (tube + blended caps) of an object.

    :param obj: ``"carrot"``, ``"banana"``, ``"egg"`` (names win over a same-named file:
        write ``./carrot`` for the file), a path accepted by
        :func:`~.io.load_points`, an (N, 3) array (metres) or an :class:`Atlas` (returned
        unchanged).
    :param cache_dir: cache directory (default: :func:`~.cache.default_cache_dir`).
    :param use_cache: read and write the cache (False: always fit, store nothing).
    :param strict: as :func:`~.caps.fit_atlas_charts` (False: a refused cap leaves the
        tube's boundary at that end, with a warning).
    :param options: loading options (:data:`~.io.LOAD_OPTIONS`), fit options
        (:data:`~.fit.DEFAULT_OPTIONS`, ``progress``, ``source``), cap options
        (:data:`~.caps.CAP_OPTIONS`) and atlas options (:data:`ATLAS_OPTIONS`), by name.
    :raises GeometryError: (subclasses) an unusable input or option, or a refused fit;
        never for a bad cache entry, which is refitted with a :class:`~.cache.CacheWarning`.
    """
    if isinstance(obj, Atlas):
        return obj
    load_opts, fit_opts, cap_opts, atlas_opts = split_options(options)
    label = fit_opts.pop("source", None)
    complete = complete_options(strict, fit_opts, cap_opts, atlas_opts)
    if not isinstance(obj, str | os.PathLike):  # a clear error for a malformed array
        obj = as_points(obj, nonfinite=complete["fit"]["nonfinite"])
    points, source = input_points(obj, **load_opts)
    source = source if label is None else str(label)
    directory = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    entry = directory / f"atlas-{cache_key(points, complete)}.npz"
    if use_cache and entry.is_file():
        try:
            return load_atlas(entry)
        except GeometryError as exc:
            cause = str(exc) if str(entry) in str(exc) else f"{str(entry)!r}: {exc}"
            warnings.warn(
                f"refitting {source}: unusable cache entry {cause}", CacheWarning, stacklevel=2
            )
    atlas = shipped_atlas(points, complete) if use_cache else None
    if atlas is None:
        note_fitting(source, int(points.shape[0]), directory if use_cache else None)
        fit = fit_atlas_charts(points, strict=strict, cap=cap_opts, source=source, **fit_opts)
        atlas = atlas_from_fit(fit, **atlas_opts)
    if use_cache:
        store_atlas(atlas, entry)
    return atlas


if __name__ == "__main__":  # python -m rolling_env.geometry.atlas_cache: rewrite the shipped data
    from rolling_env.geometry.objects import BUILTIN_NAMES

    for record in ship_atlases(list(BUILTIN_NAMES)):
        print(f"shipped {record['source']}: {record['file']}")
