"""Benchmark of the fitted whole-object atlas (issue 23): build time, coverage, accuracy.

Usage (from the repository root)::

    python benchmarks/bench_atlas_fit.py --out benchmarks/results/atlas_fit.md --data ../shared/data

For the built-in carrot, banana and egg (20,000 points, the built-ins' 0.5 mm scan noise)
and, where ``--data`` holds them, the shared YCB banana and master chef can scans (20,000
points sampled from the mesh) and the YCB banana with 1 mm Gaussian noise:

- **time**: :func:`~rolling_env.geometry.caps.fit_atlas_charts` (tube, caps) and
  :func:`~rolling_env.geometry.fitted_atlas.atlas_from_fit`, wall clock and CPU; and
  :func:`~rolling_env.geometry.atlas_cache.resolve_atlas` of a built-in on a fresh cache
  (the shipped atlas) and again (the cached one). ``--timing-only`` prints the fit rows only,
  so that an older checkout can be timed with the same code (``PYTHONPATH=<old tree>``);
- **accuracy**: :func:`~rolling_env.geometry.cap_quality.atlas_accuracy` of the atlas's
  charts (the tube over its trusted range, the blended caps over their cones:
  :func:`~rolling_env.geometry.fitted_atlas.blended_fit`) against the ground truth (the
  built-ins' exact surface, the scan mesh; the clean mesh for the noisy scan): coverage
  (the true surface's area within 1 mm of a chart), area-weighted mean and p95, per chart;
- **the carrot's thin end**: principal curvatures of the blended cap, of its spline alone
  and of the tube along the same rays, against the exact carrot's (finite differences of
  its parametric surface at the closest point; an independent check), ring by ring.
"""

from __future__ import annotations

import argparse
import datetime as dt
import itertools
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from bench_blend import _principal  # principal curvatures of a chart (one definition)
from machine import cpu_model  # benchmarks/ is the script's folder

MM = 1e-3
ROOT = Path(__file__).resolve().parents[1]
TARGET_COVERAGE, TARGET_MEAN, TARGET_P95, TARGET_NOISY_P95 = 0.98, 0.3 * MM, 1.0 * MM, 0.5 * MM


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"


def _scan(path: Path, noise: float = 0.0):
    import trimesh

    from rolling_env.geometry import load_points
    from rolling_env.geometry.cap_quality import MeshTruth

    mesh = trimesh.load_mesh(path, process=False)
    points = load_points(path, n_points=20_000)
    if noise:
        points = points + np.random.default_rng(0).normal(scale=noise, size=points.shape)
    return points, MeshTruth(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64))


def objects(data: Path | None, builtins_only: bool = False):
    """(label, points, truth) of every benchmarked input."""
    from rolling_env.geometry.objects import builtin_object

    for name in ("carrot", "banana", "egg"):
        obj = builtin_object(name, n_points=20_000)
        yield f"built-in {name}", obj.points, obj.truth
    if builtins_only or data is None:
        return
    scans = {
        "YCB banana": data / "ycb_banana" / "banana_scan.obj",
        "YCB master chef can": data / "ycb_masterchefcan" / "scan.obj",
    }
    for label, path in scans.items():
        if path.is_file():
            yield label, *_scan(path)
    if scans["YCB banana"].is_file():
        yield "YCB banana + 1 mm noise", *_scan(scans["YCB banana"], noise=1e-3)


def build(points: np.ndarray):
    """The fit and atlas of ``points``, with timings and the warnings the fit gave."""
    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.fitted_atlas import atlas_from_fit

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cpu, wall = time.process_time(), time.perf_counter()
        fit = fit_atlas_charts(points, strict=False)
        fitted = time.perf_counter()
        atlas = atlas_from_fit(fit)
        times = {
            "tube": fit.timings["tube"],
            "caps": fit.timings["caps"],
            "atlas": time.perf_counter() - fitted,
            "total": time.perf_counter() - wall,
            "cpu": time.process_time() - cpu,
        }
    return fit, atlas, times, [str(w.message) for w in caught]


def timing_row(label: str, times: dict[str, float]) -> str:
    return (
        f"| {label} | {times['tube']:.2f} | {times['caps']:.2f} | {times['atlas']:.2f} | "
        f"{times['total']:.2f} | {times['cpu']:.2f} |"
    )


def resolve_rows() -> list[str]:
    """resolve_atlas of each built-in: first use (shipped data) and the cached load."""
    from rolling_env.geometry.atlas_cache import resolve_atlas

    rows = []
    with tempfile.TemporaryDirectory() as directory:
        for name in ("carrot", "banana", "egg"):
            start = time.perf_counter()
            resolve_atlas(name, cache_dir=directory)
            first = time.perf_counter() - start
            start = time.perf_counter()
            resolve_atlas(name, cache_dir=directory)
            rows.append(f"| {name} | {first:.2f} | {time.perf_counter() - start:.3f} |")
    return rows


def accuracy_row(label: str, fit, atlas, messages: list[str], truth) -> str:
    from rolling_env.geometry.cap_quality import atlas_accuracy
    from rolling_env.geometry.fitted_atlas import blended_fit, plan_atlas

    tube, plans = plan_atlas(fit)
    report = atlas_accuracy(blended_fit(fit, tube, plans), truth)
    charts = {row.name: row for row in report.charts}

    def cell(name: str) -> str:
        row = charts.get(name)
        return "refused" if row is None else f"{row.mean / MM:.3f} / {row.p95 / MM:.3f}"

    target = TARGET_NOISY_P95 if "noise" in label else TARGET_P95
    met = report.coverage >= TARGET_COVERAGE and report.mean < TARGET_MEAN and report.p95 < target
    refused = "; ".join(f"{end}: {why[:80]}" for end, why in fit.refused.items())
    gate = [m for m in messages if "not trustworthy" in m and "cap at" not in m]
    accepted = "yes" if not fit.refused and not gate else f"no ({refused or gate[0][:80]})"
    return (
        f"| {label} | {report.coverage:.1%} | {report.mean / MM:.3f} | {report.p95 / MM:.3f} | "
        f"{cell('tube')} | {cell('cap-start')} | {cell('cap-end')} | "
        f"{report.uncovered_p95 / MM:.2f} | {accepted} | {'yes' if met else 'NO'} |"
    )


def carrot_tip_rows(fit) -> list[str]:
    """Ring by ring over each cap of the carrot: the most concave principal curvature of the
    blended cap and of the truth, and the largest curvature error of the blended cap, its
    spline alone and the tube along the same rays (1/m)."""
    from rolling_env.atlas import RadialChart
    from rolling_env.geometry.cap_quality import (
        closest_shape_parameters,
        shape_principal_curvatures,
    )
    from rolling_env.geometry.fitted_atlas import plan_atlas
    from rolling_env.geometry.objects import SHAPES

    shape = SHAPES["carrot"]
    _, plans = plan_atlas(fit)
    rows = []
    for plan in plans:
        chart, radius = plan.chart, plan.chart.radius
        spline = RadialChart(
            chart.centre, chart.frame[2], radius.spline, chart.max_angle, chart.frame[0]
        )
        edges = [0.5, 10, 20, 30, 40, 50, plan.theta_a_deg, plan.theta_b_deg, plan.max_angle_deg]
        for lo, hi in itertools.pairwise(edges):
            theta = np.radians(np.linspace(lo, hi, 9))[:, None]
            phi = np.linspace(0.0, 2 * math.pi, 48, endpoint=False)[None, :]
            a, b = (np.tan(theta) * np.cos(phi)).ravel(), (np.tan(theta) * np.sin(phi)).ravel()
            k_atlas, k_spline = _principal(chart, a, b), _principal(spline, a, b)
            x = chart.embedding_derivatives(a, b).x
            s, t = closest_shape_parameters(shape, x)
            k_true = shape_principal_curvatures(shape, s, t)
            u, v, _ = radius.tube_ray(a, b)
            on_tube = np.isfinite(u)
            tube = "-"
            if on_tube.any():
                k_tube = _principal(fit.tube, u[on_tube], v[on_tube])
                tube = f"{np.abs(k_tube - k_true[on_tube]).max():.0f}"
            radius_mm = shape.radius(s, t) * 1e3
            rows.append(
                f"| {plan.end} | {lo:.1f}-{hi:.1f} | {s.min() / shape.length:.3f}-"
                f"{s.max() / shape.length:.3f} | {radius_mm.min():.2f}-{radius_mm.max():.2f} | "
                f"{k_true.max():.0f} | {k_true[:, 0].min():.0f} | {k_atlas[:, 0].min():.0f} | "
                f"{np.abs(k_atlas - k_true).max():.0f} | {np.abs(k_spline - k_true).max():.0f} | "
                f"{tube} |"
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--timing-only", action="store_true")
    args = parser.parse_args(argv)
    data = args.data if args.data.is_dir() else None
    load_start = _load()
    started = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    timing, accuracy, tip = [], [], []
    for label, points, truth in objects(data, builtins_only=args.timing_only):
        fit, atlas, times, messages = build(points)
        timing.append(timing_row(label, times))
        print(timing[-1], flush=True)
        if args.timing_only:
            continue
        accuracy.append(accuracy_row(label, fit, atlas, messages, truth))
        print(accuracy[-1], flush=True)
        if label == "built-in carrot":
            tip = carrot_tip_rows(fit)
    if args.timing_only:
        return 0
    resolved = resolve_rows()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    lines = [
        "# The fitted whole-object atlas: build time, coverage, accuracy (issue 23)",
        "",
        "- Command: `python benchmarks/bench_atlas_fit.py --out "
        f"benchmarks/results/atlas_fit.md --data ../shared/data` (branch atlasfit at {commit})",
        f"- Date: {started}; load average at start {load_start}, at end {_load()} (2 cores "
        "shared with other jobs: wall-clock times vary by up to 2x with the load)",
        f"- Machine: {os.cpu_count()} cores ({cpu_model()}), Python {platform.python_version()}",
        "- Inputs: the built-ins at 20,000 points (their scan noise, 0.5 mm); the YCB scans "
        "sampled at 20,000 points from the mesh; the YCB banana with 1 mm Gaussian noise "
        "(seed 0). Fits with `strict=False`, so that a refused cap is reported, not raised.",
        "",
        "## Build time (s)",
        "",
        "`fit_atlas_charts` (tube = `fit_surface`, caps = cap fits and gates), `atlas_from_fit` "
        "(blend, refit, ray tables, overlap), their wall-clock sum and the process CPU time.",
        "",
        "| object | tube | caps | atlas | total | CPU |",
        "|---|---:|---:|---:|---:|---:|",
        *timing,
        "",
        "`resolve_atlas` on a fresh cache directory (the shipped atlas: rebuilds its ray "
        "tables, stores the entry) and again (the cached entry), s:",
        "",
        "| built-in | first use (shipped) | cached |",
        "|---|---:|---:|",
        *resolved,
        "",
        "## Coverage and accuracy of the atlas against the truth",
        "",
        "`atlas_accuracy` of the atlas's charts (the tube over its trusted range, the blended "
        "caps over their cones): coverage = the true surface's area within 1 mm of a chart; "
        "mean / p95 over the charts' area (mm); per chart mean / p95 (mm); the p95 distance "
        "(mm) from the true surface to the nearest chart; *accepted* = no cap refused and no "
        "tube gate warning; *targets*: coverage >= 98 %, mean < 0.3 mm, p95 < 1 mm (noisy "
        "scan: p95 < 0.5 mm from the clean mesh).",
        "",
        "| object | coverage | mean mm | p95 mm | tube | cap-start | cap-end | "
        "truth-to-atlas p95 mm | accepted | targets met |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|---|",
        *accuracy,
        "",
        "## The carrot's caps: curvature against the exact carrot (1/m)",
        "",
        "Rings of the cap's angle from its axis (degrees; the blend's band and the part beyond "
        "it, which is the tube, last): where on the carrot they land (s/L, 1 = the tip) and its "
        "section radius there (mm); the truth's largest and most concave principal curvature; "
        "the atlas's most concave one; the largest error of a principal curvature of the "
        "atlas's cap, of its spline alone and of the tube along the same rays (`-`: the rays "
        "miss the tube). Positive = convex; a 10 mm sphere cannot follow a concave curvature "
        "below -100 1/m.",
        "",
        "| cap | ring deg | s/L | radius mm | truth max | truth min | atlas min | atlas error | "
        "spline error | tube error |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|",
        *tip,
        "",
    ]
    text = "\n".join(lines)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
