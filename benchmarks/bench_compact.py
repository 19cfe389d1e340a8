"""Benchmark of the compact-body fit (issue 24): a six-chart radial atlas.

Usage (from the repository root)::

    python benchmarks/bench_compact.py --out benchmarks/results/compact.md
    python benchmarks/bench_compact.py --data ../shared/data   # where the YCB scans are

For the procedural compact shapes of :mod:`rolling_env.geometry.compact_shapes` (rounded
boxes with 2 and 5 mm edges, a short can, an ellipsoidal fruit) and the shared YCB gelatin
box: fit time, accuracy against ground truth measured independently of the fit's report
(area samples of the triangulated fit against the exact signed distance or the scan mesh;
coverage: area samples of the true surface within 1 mm of the fit), the largest sphere
radius the fitted surface admits, the fit time at 5k, 20k and 100k points, and the bowl's
refusal.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from machine import cpu_model  # benchmarks/ is the script's folder

ROOT = Path(__file__).resolve().parents[1]
MM = 1e-3
SHAPES = ("box_2mm", "box_5mm", "can", "fruit")


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"


def _timed_fit(points: np.ndarray, **options):
    from rolling_env.geometry.compact import fit_compact

    wall, cpu = time.perf_counter(), time.process_time()
    fit = fit_compact(points, **options)
    return fit, time.perf_counter() - wall, time.process_time() - cpu


def _accuracy(fit, distance_to_truth, truth_points, seed: int = 0):
    from rolling_env.geometry.objects import mesh_distance, sample_mesh

    vertices, faces = fit.mesh(120)
    samples = sample_mesh(vertices, faces, 30_000, np.random.default_rng(seed))
    d = np.abs(distance_to_truth(samples))
    covered = float(np.mean(mesh_distance(truth_points, vertices, faces) <= 1e-3))
    return float(d.mean()), float(np.percentile(d, 95)), float(d.max()), covered


def _row(label: str, fit, wall: float, cpu: float, acc) -> str:
    q = fit.quality
    mean, p95, worst, covered = acc
    rs = "inf" if not np.isfinite(q.max_sphere_radius) else f"{q.max_sphere_radius / MM:.1f}"
    return (
        f"| {label} | {fit.n_points} | {wall:.2f} | {cpu:.2f} | {fit.bases} | "
        f"{mean / MM:.3f} / {p95 / MM:.3f} / {worst / MM:.2f} | {covered:.1%} | "
        f"{q.error_p95 / MM:.3f} | {q.max_graze_deg:.1f} | {rs} |"
    )


HEADER = (
    "| object | points fitted | fit s | CPU s | bases | mean / p95 / max mm | coverage (1 mm) "
    "| own error p95 mm | max graze deg | max R_s mm |\n"
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def _shape_table(n_points: int, noise: float, missing: bool) -> list[str]:
    from rolling_env.geometry.compact_shapes import compact_object

    rows = [HEADER]
    for name in SHAPES:
        sample = compact_object(name, n_points, noise=noise, missing=missing, seed=1)
        fit, wall, cpu = _timed_fit(sample.points)
        truth, _ = sample.shape.sample(30_000, np.random.default_rng(7))
        acc = _accuracy(fit, sample.shape.signed_distance, truth)
        rows.append(_row(name, fit, wall, cpu, acc))
        print(rows[-1], flush=True)
    return rows


def _sizes() -> list[str]:
    from rolling_env.geometry.compact_shapes import compact_object

    rows = [HEADER]
    for n in (5_000, 20_000, 100_000):
        sample = compact_object("box_2mm", n, seed=1)
        fit, wall, cpu = _timed_fit(sample.points)
        truth, _ = sample.shape.sample(30_000, np.random.default_rng(7))
        rows.append(_row(f"box_2mm, {n} points", fit, wall, cpu,
                         _accuracy(fit, sample.shape.signed_distance, truth)))  # fmt: skip
        print(rows[-1], flush=True)
    return rows


def _smoothing() -> list[str]:
    from rolling_env.errors import FitQualityError
    from rolling_env.geometry.compact_shapes import compact_object

    rows = [HEADER]
    for noise in (0.0, 5e-4):
        sample = compact_object("box_2mm", 20_000, noise=noise, seed=1)
        truth, _ = sample.shape.sample(30_000, np.random.default_rng(7))
        for smoothing in (None, 1e-7, 1e-6, 1e-5):
            label = f"box_2mm, noise {noise / MM:.1f} mm, smoothing {smoothing or 'held-out'}"
            try:
                fit, wall, cpu = _timed_fit(sample.points, smoothing=smoothing)
            except FitQualityError as exc:
                rows.append(f"| {label} | refused: {exc} |")
                print(rows[-1], flush=True)
                continue
            rows.append(_row(label, fit, wall, cpu,
                             _accuracy(fit, sample.shape.signed_distance, truth)))  # fmt: skip
            print(rows[-1], flush=True)
    return rows


def _bowl() -> str:
    from rolling_env.errors import RollingEnvError
    from rolling_env.geometry.compact import fit_compact
    from rolling_env.geometry.compact_shapes import compact_object

    try:
        fit_compact(compact_object("bowl", 20_000, seed=1).points)
    except RollingEnvError as exc:
        return f"`{type(exc).__name__}`: {exc}"
    return "NOT REFUSED"


def _gelatin(data: Path) -> list[str]:
    from rolling_env.geometry.io import _read_trimesh
    from rolling_env.geometry.objects import mesh_distance, sample_mesh

    path = data / "ycb_gelatinbox" / "scan.obj"
    if not path.is_file():
        return [f"Skipped: {path} not found."]
    vertices, faces = _read_trimesh(path, ".obj")
    rows = [HEADER]
    rng = np.random.default_rng(0)
    truth = sample_mesh(vertices, faces, 30_000, np.random.default_rng(7))

    def to_mesh(p: np.ndarray) -> np.ndarray:
        return mesh_distance(p, vertices, faces)

    for label, points in (
        ("gelatin box, 20k area samples of the scan mesh",
         sample_mesh(vertices, faces, 20_000, rng)),
        ("gelatin box, 20k samples + 1 mm noise",
         sample_mesh(vertices, faces, 20_000, rng) + rng.normal(scale=1e-3, size=(20_000, 3))),
        ("gelatin box, the mesh's vertices", vertices),
    ):  # fmt: skip
        fit, wall, cpu = _timed_fit(points)
        rows.append(_row(label, fit, wall, cpu, _accuracy(fit, to_mesh, truth)))
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    args = parser.parse_args()
    load_start = _load()
    started = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    sections = [
        ("Accuracy, 20,000 points, no noise", _shape_table(20_000, 0.0, False)),
        ("1 mm noise, 20,000 points", _shape_table(20_000, 1e-3, False)),
        ("1 mm noise and two missing patches (a face, an edge), 20,000 points",
         _shape_table(20_000, 1e-3, True)),
        ("Fit time and accuracy by cloud size (box, 2 mm edges, no noise)", _sizes()),
        ("Smoothing against the largest sphere (box, 2 mm edges, 20,000 points)",
         _smoothing()),
        ("Shared YCB gelatin box (measured against the scan mesh)", _gelatin(args.data)),
    ]  # fmt: skip
    bowl = _bowl()
    lines = [
        "# Compact bodies: a six-chart radial atlas (issue 24)",
        "",
        f"- Command: `python {' '.join(sys.argv)}` (commit {commit})",
        f"- Date: {started}; load average at start {load_start}, at end {_load()} (2 cores "
        "shared with other jobs: wall-clock times vary by up to 2x with the load; `CPU s` "
        "is the process CPU time)",
        f"- Machine: {os.cpu_count()} cores ({cpu_model()}), Python {platform.python_version()}",
        "- Inputs: `rolling_env.geometry.compact_shapes` (seed 1): boxes of 72 x 67 x 89 mm "
        "with 2 and 5 mm edges, a can of 70 mm diameter and height with 3 mm rims, an "
        "ellipsoid of semi-axes 42, 38, 33 mm; exact area samples, Gaussian noise as stated.",
        "- Accuracy (independent of the fit's own report): 30k area samples of the fit's "
        "triangulation (120 x 120 per face) against the exact signed distance (the scan "
        "mesh for the gelatin box); coverage: 30k area samples of the true surface within "
        "1 mm of the triangulation (open3d point-to-mesh distance). `own error p95` is the "
        "fit's report (neighbour-averaged residual, noise removed); `max graze` the largest "
        "angle between a ray from the centre and the fitted normal; `max R_s` the largest "
        "sphere radius with 1 + R_s k > 0 everywhere on the fitted surface (noise leaves "
        "concave ripples: a sphere larger than this meets a singular contact).",
        "",
    ]
    for title, rows in sections:
        lines += [f"## {title}", "", *rows, ""]
    lines += ["## Refusal: the bowl (not star-shaped)", "", bowl, ""]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main()
