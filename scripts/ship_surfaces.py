"""Write the fitted surfaces shipped as package data (rolling_env/geometry/data/).

Fits the built-in objects and the default random bank (``random_objects`` = 64 shapes from
``random_seed`` = 0, skipping the seeds the quality gate rejects, as
:func:`rolling_env.envs.config.random_bank` does) through the real pipeline, without the
cache, and writes each surface (compressed .npz, no geodesic table) with a
``manifest.json`` keyed by the pipeline versions, the fit options and a fingerprint of the
input cloud (:mod:`rolling_env.geometry.shipped`). Run it after any change to the fitting
pipeline, the built-in objects or the random shapes (tests/geometry/test_shipped.py fails
until then)::

    python scripts/ship_surfaces.py            # about 4 minutes on one core
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rolling_env.catalog import BUILTIN_OBJECTS, random_shape_name
from rolling_env.envs.arguments import EnvArguments
from rolling_env.envs.config import RANDOM_SEED_ATTEMPTS
from rolling_env.errors import FitQualityError
from rolling_env.geometry.cache import ALGORITHM_VERSION, input_points
from rolling_env.geometry.cleaning import as_points
from rolling_env.geometry.fit import fit_options, fit_surface
from rolling_env.geometry.fitted_surface import FORMAT_VERSION, FittedSurface
from rolling_env.geometry.random_shapes import random_shape
from rolling_env.geometry.shipped import DATA_DIR, MANIFEST, fingerprint, options_digest


def _write(surface: FittedSurface, path: Path) -> int:
    """``surface`` as a compressed .npz at ``path`` (the members of FittedSurface.save)."""
    with tempfile.TemporaryDirectory() as tmp:
        saved = surface.save(Path(tmp) / "surface.npz")
        with np.load(saved, allow_pickle=False) as archive:
            members = {name: archive[name] for name in archive.files}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **members)
    path.write_bytes(buffer.getvalue())
    return path.stat().st_size


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DATA_DIR)
    parser.add_argument("--random-objects", type=int, default=None)
    args = parser.parse_args(argv)
    defaults = EnvArguments()
    count = defaults.random_objects if args.random_objects is None else args.random_objects
    first_seed = defaults.random_seed
    options = fit_options()
    args.out.mkdir(parents=True, exist_ok=True)
    for old in args.out.glob("*.npz"):
        old.unlink()
    entries, rejected, total = [], [], 0

    def ship(points: np.ndarray, source: str) -> None:
        nonlocal total
        start = time.perf_counter()
        surface = fit_surface(points, source=source)
        size = _write(surface, args.out / f"{source}.npz")
        total += size
        entries.append(
            {
                "file": f"{source}.npz",
                "source": source,
                "options": options_digest(options),
                "n_points": int(points.shape[0]),
                "fingerprint": fingerprint(points).tolist(),
            }
        )
        took = time.perf_counter() - start
        print(f"{source}: {size / 1e3:.0f} kB ({took:.1f} s)", file=sys.stderr)

    for name in BUILTIN_OBJECTS:
        ship(input_points(name)[0], name)
    seed, accepted = first_seed, 0
    while accepted < count and seed < first_seed + RANDOM_SEED_ATTEMPTS * count + 8:
        shape = random_shape(seed)
        try:
            # as resolve_surface prepares an array (random_shapes.random_surface passes one)
            points = input_points(as_points(shape.points, nonfinite=options["nonfinite"]))[0]
            ship(points, random_shape_name(seed))
            accepted += 1
        except FitQualityError as exc:  # recorded: a process skips it without refitting
            rejected.append(
                {
                    "source": random_shape_name(seed),
                    "options": options_digest(options),
                    "n_points": int(points.shape[0]),
                    "fingerprint": fingerprint(points).tolist(),
                    "error": str(exc),
                }
            )
            print(f"{random_shape_name(seed)}: rejected ({type(exc).__name__})", file=sys.stderr)
        seed += 1
    manifest = {
        "algorithm": ALGORITHM_VERSION,
        "format": FORMAT_VERSION,
        "written_by": "scripts/ship_surfaces.py",
        "entries": entries,
        "rejected": rejected,
    }
    (args.out / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"{len(entries)} surfaces, {total / 1e6:.2f} MB", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
