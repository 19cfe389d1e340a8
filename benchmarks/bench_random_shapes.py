"""Accuracy of the real geometry pipeline on random shapes against their exact ground truth.

Usage (from the repository root)::

    python benchmarks/bench_random_shapes.py                        # seeds 0-63, 10k points
    python benchmarks/bench_random_shapes.py --seeds 0 16 --n-points 20000 --out /tmp/r.md

For every seed, :func:`rolling_env.geometry.random_shapes.random_shape` samples a scan-like
cloud (0.5 mm noise, 0.3 % outliers, 3:1 density contrast), :func:`fit_surface` fits it, and
the fitted surface (96 x 96 samples over its valid range) is compared with the exact
surface: mean and 99th-percentile distance, the fraction of the true surface area inside
the valid range, and the skeleton length against the true centreline length. Failures are
listed with their error. Results go to benchmarks/results/random_shapes.md.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rolling_env.errors import GeometryError  # noqa: E402
from rolling_env.geometry import fit_surface  # noqa: E402
from rolling_env.geometry.random_shapes import random_shape  # noqa: E402

MM = 1e-3


def measure(seed: int, n_points: int) -> dict[str, object]:
    """Fit random shape ``seed`` and compare it with its ground truth (millimetres)."""
    obj = random_shape(seed, n_points=n_points)
    p = obj.parameters
    assert p is not None
    row: dict[str, object] = {
        "seed": seed,
        "length_mm": p.length / MM,
        "radius_mm": p.max_radius / MM,
        "bend": "straight" if np.isinf(p.bend_radius) else f"{p.length / p.bend_radius:.2f} rad",
        "ends": "/".join(p.ends),
    }
    start = time.perf_counter()
    try:
        surface = fit_surface(obj.points, source=obj.name)
    except GeometryError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    row["seconds"] = time.perf_counter() - start
    distance = obj.truth.distance(surface.sample(96, 96))
    row["mean_mm"] = float(distance.mean()) / MM
    row["p99_mm"] = float(np.percentile(distance, 99)) / MM
    vertices, triangles = obj.truth.mesh()
    tri = vertices[triangles]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    v = surface.curve.project(tri.mean(axis=1))[0] / surface.alpha
    inside = (v >= surface.v_range[0]) & (v <= surface.v_range[1])
    row["area_covered"] = float(np.sum(area[inside]) / np.sum(area))
    row["length_error"] = surface.skeleton_length / p.length - 1.0
    return row


def report(rows: list[dict[str, object]], command: str, load: str) -> str:
    """Markdown summary and per-seed table."""
    fitted = [r for r in rows if "mean_mm" in r]
    failed = [r for r in rows if "error" in r]

    def stats(key: str, scale: float = 1.0) -> str:
        x = np.array([float(r[key]) for r in fitted]) * scale  # type: ignore[arg-type]
        if x.size == 0:
            return "-"
        return f"{np.median(x):.3g} (min {x.min():.3g}, max {x.max():.3g})"

    lines = [
        "# Random shapes: fitted surface against the exact surface",
        "",
        f"- command: `{command}`",
        f"- date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load before the run: {load}",
        f"- seeds fitted: {len(fitted)} of {len(rows)}; failures: {len(failed)}",
        f"- mean distance (mm), median over seeds: {stats('mean_mm')}",
        f"- 99th-percentile distance (mm): {stats('p99_mm')}",
        f"- true surface area inside the valid range (%): {stats('area_covered', 100.0)}",
        f"- skeleton length error (%): {stats('length_error', 100.0)}",
        f"- fit time (s, on a shared machine): {stats('seconds')}",
        "",
        "| seed | length (mm) | r_max (mm) | bend | ends | mean (mm) | p99 (mm) | area in range "
        "| length error | result |",
        "|---:|---:|---:|---|---|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        if "error" in r:
            cells = ["-", "-", "-", "-", str(r["error"])[:120]]
        else:
            cells = [
                f"{r['mean_mm']:.3f}",
                f"{r['p99_mm']:.3f}",
                f"{100 * float(r['area_covered']):.1f} %",  # type: ignore[arg-type]
                f"{100 * float(r['length_error']):+.2f} %",  # type: ignore[arg-type]
                "fitted",
            ]
        lines.append(
            f"| {r['seed']} | {r['length_mm']:.1f} | {r['radius_mm']:.1f} | {r['bend']} "
            f"| {r['ends']} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs=2, default=(0, 64), metavar=("START", "STOP"))
    parser.add_argument("--n-points", type=int, default=10_000)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/random_shapes.md")
    args = parser.parse_args()
    load = "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())
    rows = []
    for seed in range(*args.seeds):
        rows.append(measure(seed, args.n_points))
        print(rows[-1], flush=True)
    command = "python benchmarks/bench_random_shapes.py " + " ".join(sys.argv[1:])
    args.out.write_text(report(rows, command.strip(), load))
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
