"""Benchmark of the blended caps (issue 23): the fitted object's atlas as one surface.

Usage (from the repository root)::

    python benchmarks/bench_blend.py --out benchmarks/results/blended_caps.md

For the cap test objects (:mod:`rolling_env.geometry.cap_shapes`, seed 1) and the built-in
carrot and egg at 20,000 points and 0.5 mm noise (the inputs of bench_caps.py): the
atlas of :func:`~rolling_env.geometry.fitted_atlas.atlas_from_fit` against the fitted
charts of :func:`~rolling_env.geometry.caps.fit_atlas_charts` -- accuracy against the
ground truth (area-weighted mean and p95 over all charts, and per cap), the spline-tube
mismatch the blend removes (fitted and refitted spline), the largest ``|cap - tube|``
beyond the blend, the largest change of a principal curvature by the blend, the overlap
band and margins, and the time to build the atlas.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from machine import cpu_model  # benchmarks/ is the script's folder

MM = 1e-3


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"


def _objects():
    from rolling_env.geometry.cap_shapes import CAP_SHAPES, cap_object
    from rolling_env.geometry.objects import builtin_object

    for name, shape in CAP_SHAPES.items():
        points, truth = cap_object(name, n_points=20_000, seed=1)
        yield f"{name} ({'/'.join(shape.ends)})", points, truth
    for name in ("carrot", "egg"):
        obj = builtin_object(name, n_points=20_000)
        yield f"built-in {name}", obj.points, obj.truth


def _principal(chart, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Principal curvatures (..., 2) of a chart (1/m, positive where convex): the
    eigenvalues of the exact model's shape operator (one definition)."""
    from rolling_env.kinematics.exact import contact_geometry

    k = contact_geometry(chart, a, b).shape
    matrix = np.stack(
        [np.stack([k[..., 0], k[..., 1]], -1), np.stack([k[..., 1], k[..., 2]], -1)], -2
    )
    return np.linalg.eigvalsh(matrix)


def _band(plan):
    theta = np.radians(np.linspace(plan.theta_a_deg, plan.theta_b_deg, 40))
    phi = np.linspace(0.0, 2 * math.pi, 72, endpoint=False)
    return np.tan(theta)[:, None] * np.cos(phi), np.tan(theta)[:, None] * np.sin(phi)


def cap_figures(fit, plan, fitted_chart) -> dict[str, float]:
    """Mismatch, exactness and curvature change of one blended cap."""
    from rolling_env.atlas import RadialChart

    radius = plan.chart.radius
    a, b = _band(plan)
    tube_r = radius.tube_jet(a.ravel(), b.ravel())[0]
    before = fitted_chart.radius.jet(a.ravel(), b.ravel())[0] - tube_r
    after = radius.spline.jet(a.ravel(), b.ravel())[0] - tube_r
    # exactness: tube points seen beyond theta_b, through the cap's chart
    v = np.linspace(*fit.tube.v_range, 800)
    u = np.linspace(-math.pi, math.pi, 48, endpoint=False)
    x = fit.tube.embedding_derivatives(u[None, :], v[:, None]).x.reshape(-1, 3)
    ca, cb = plan.chart.inverse(x)
    theta = np.degrees(np.arctan(np.hypot(ca, cb)))
    held = (theta > plan.theta_b_deg) & (theta < plan.max_angle_deg)
    exact = float(np.abs(plan.chart.embedding_derivatives(ca[held], cb[held]).x - x[held]).max())
    spline_only = RadialChart(
        plan.chart.centre, plan.chart.frame[2], radius.spline, plan.chart.max_angle,
        plan.chart.frame[0],
    )  # fmt: skip
    dk = float(np.abs(_principal(plan.chart, a, b) - _principal(spline_only, a, b)).max())
    return {
        "before_rms": float(np.sqrt(np.mean(before**2))),
        "before_max": float(np.abs(before).max()),
        "after_rms": float(np.sqrt(np.mean(after**2))),
        "after_max": float(np.abs(after).max()),
        "exact": exact,
        "dk": dk,
    }


def rows() -> tuple[list[str], list[str]]:
    from rolling_env.geometry.cap_quality import atlas_accuracy
    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.fitted_atlas import atlas_from_fit, blended_fit, plan_atlas

    accuracy, blend = [], []
    for label, points, truth in _objects():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_atlas_charts(points, strict=False)
        start = time.perf_counter()
        tube, plans = plan_atlas(fit)
        atlas = atlas_from_fit(fit)
        build = (time.perf_counter() - start) / 2  # atlas_from_fit plans again
        old = atlas_accuracy(fit, truth)
        new = atlas_accuracy(blended_fit(fit, tube, plans), truth)

        def p95(report, name: str) -> str:
            row = next((c for c in report.charts if c.name == name), None)
            return "-" if row is None else f"{row.mean / MM:.3f} / {row.p95 / MM:.3f}"

        accuracy.append(
            f"| {label} | {old.mean / MM:.3f} / {old.p95 / MM:.3f} | "
            f"{new.mean / MM:.3f} / {new.p95 / MM:.3f} | {p95(old, 'cap-start')} | "
            f"{p95(new, 'cap-start')} | {p95(old, 'cap-end')} | {p95(new, 'cap-end')} | "
            f"{old.coverage:.1%} | {new.coverage:.1%} |"
        )
        fitted = {cap.end: cap.chart for cap in fit.caps}
        for plan in plans:
            f = cap_figures(fit, plan, fitted[plan.end])
            blend.append(
                f"| {label} | {plan.end} | {plan.theta_a_deg:.1f}-{plan.theta_b_deg:.1f} | "
                f"{plan.max_angle_deg:.1f} | {plan.overlap / MM:.2f} | "
                f"{atlas.enter_margin / MM:.2f} / {atlas.leave_margin / MM:.2f} | "
                f"{f['before_rms'] / MM:.3f} / {f['before_max'] / MM:.3f} | "
                f"{f['after_rms'] / MM:.4f} / {f['after_max'] / MM:.4f} | {f['exact']:.1e} | "
                f"{f['dk']:.1f} | {build:.1f} |"
            )
        print(label, "done", file=sys.stderr)
    return accuracy, blend


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    load_start = _load()
    started = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    accuracy, blend = rows()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    lines = [
        "# Blended caps: the fitted object's atlas as one surface (issue 23)",
        "",
        f"- Command: `python benchmarks/bench_blend.py --out benchmarks/results/blended_caps.md`"
        f" (branch blend at {commit})",
        f"- Date: {started}; load average at start {load_start}, at end {_load()} (2 cores "
        "shared with other jobs)",
        f"- Machine: {os.cpu_count()} cores ({cpu_model()}), Python {platform.python_version()}",
        "- Inputs: as bench_caps.py (20,000 points, 0.5 mm noise, 0.3 % outliers, 3:1 "
        "density; cap test objects seed 1, built-ins seed 0).",
        "- Accuracy: `atlas_accuracy` (area samples of each chart's trusted region against the "
        "truth): *fitted* the charts of `fit_atlas_charts` (caps to 72 degrees), *atlas* those "
        "of `atlas_from_fit` (the tube over its trusted range, blended caps to 80 degrees, "
        "whose outer part is the tube).",
        "",
        "## Accuracy against the ground truth (mean / p95 mm)",
        "",
        "| object | fitted all | atlas all | fitted cap-start | atlas cap-start | "
        "fitted cap-end | atlas cap-end | fitted coverage | atlas coverage |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        *accuracy,
        "",
        "## The blend",
        "",
        "Angles from the cap's axis (degrees): the blend from the spline to the tube, and the "
        "cap's trusted cone; the overlap band (mm, narrowest arc across it); the atlas's "
        "enter / leave margins (mm); the spline-tube radius mismatch over the blend band "
        "(RMS / max mm) of the fitted spline and of the refitted one (the blend's input); "
        "the largest `|X_cap - X_tube|` (m) at tube points beyond the blend; the largest "
        "change of a principal curvature by the blend (1/m, against the refitted spline "
        "alone over the band); the time to build the atlas (s).",
        "",
        "| object | end | blend deg | cone deg | overlap mm | enter / leave mm | fitted "
        "mismatch | refitted mismatch | cap = tube (m) | curvature change 1/m | build s |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *blend,
        "",
    ]
    text = "\n".join(lines)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
