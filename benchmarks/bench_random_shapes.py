"""Random shapes through the env's own fit path and quality gate, against exact ground truth.

Usage (from the repository root)::

    python benchmarks/bench_random_shapes.py                  # seeds 0-72: the default bank
    python benchmarks/bench_random_shapes.py --seeds 0 16 --n-points 10000 --out /tmp/r.md

Every seed is fitted exactly as the env's bank fits it (``object="random"``,
:func:`rolling_env.envs.config.random_bank`): :func:`random_surface` (the scan of
:func:`random_shape`, 20,000 points by default, through ``resolve_surface``, its cache and
the fit quality gate). The gate's verdict is recorded: accepted, or rejected
(:class:`FitQualityError`) with its short reason. Each fit, accepted or rejected (the
error's ``surface``: the one ``strict=False`` returns, with a warning), is compared with
the exact surface: mean and 99th-percentile distance over a 96 x 96 grid, the fraction of
the true area inside the valid range, the skeleton length against the true centreline,
and per slice the true p95 error (:func:`truth_slice_errors`: the larger of the
fitted -> exact and exact -> fitted p95 over the slice's part of the surface) against the
gate's limit there. For a rejection, the true error at the slice the gate names says
whether it is justified (the fit really misses the exact shape by more than the limit) or
a false positive. Results go to benchmarks/results/random_shapes.md.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rolling_env.errors import FitQualityError, GeometryError  # noqa: E402
from rolling_env.geometry import quality as gate  # noqa: E402
from rolling_env.geometry.cleaning import clean_points  # noqa: E402
from rolling_env.geometry.quality import (  # noqa: E402
    SLICE_ERROR_FLOOR,
    cap_mask,
    local_limits,
    point_normals,
    truth_slice_errors,
)
from rolling_env.geometry.random_shapes import random_shape, random_surface  # noqa: E402

MM = 1e-3
BANK_SEEDS = (0, 73)
"""Seeds the default bank draws from (64 shapes from random_seed=0, rejected seeds skipped)."""

REASONS = (
    ("misses the points", "per-slice error"),
    ("of the side surface is fitted", "lateral coverage"),
    ("has no input points near it", "surface support"),
)


def short_reason(message: str) -> str:
    """The gate's failed checks, as short names (``"per-slice error"`` ...)."""
    found = [name for key, name in REASONS if key in message]
    return ", ".join(found) if found else message[:80]


def slice_radius(surface) -> np.ndarray:
    """Mean fitted radius (K,) at the slice positions (metres), clipped to ``v_range``."""
    v = np.clip(np.asarray(surface.report.slice_v), *surface.v_range)
    u = np.linspace(-np.pi, np.pi, 64, endpoint=False)
    return surface.radius(u[None, :], v[:, None]).mean(axis=1)


def slice_limits(surface, quality: Any) -> np.ndarray:
    """The gate's per-slice limit (K,): the rejected fit's own, else recomputed the same way
    (:func:`local_limits`) from the fitted surface's mean radius at the slices."""
    if quality is not None:
        return np.asarray(quality.slice_limit, dtype=np.float64)
    opts = surface.report.options
    return local_limits(
        slice_radius(surface),
        opts["max_relative_error_p95"],
        opts["max_error_p95"],
        SLICE_ERROR_FLOOR,
    )


def gate_figure(surface, points: np.ndarray, index: int) -> float:
    """The gate's per-slice figure (:func:`measure`, metres) at slice ``index`` of
    ``surface`` for another cloud of its shape (cleaned as the fit cleans; cap points by
    their normals against the fitted skeleton's tangent)."""
    opts = surface.report.options
    cloud, _ = clean_points(
        points,
        outlier_neighbours=opts["outlier_neighbours"],
        outlier_std_ratio=opts["outlier_std_ratio"],
    )
    tangents = surface.curve.frame(surface.curve.project(cloud)[0])[0]
    caps = cap_mask(point_normals(cloud), tangents)
    quality = gate.measure(
        surface,
        cloud,
        caps,
        surface.report.noise,
        np.asarray(surface.report.slice_v),
        slice_radius(surface),
        relative_p95=opts["max_relative_error_p95"],
        max_p95=opts["max_error_p95"],
    )
    return float(quality.slice_error_p95[index])


def fit_like_the_bank(seed: int, sampling: dict[str, Any]) -> tuple[Any, Any, dict[str, Any]]:
    """``random_surface(seed, **sampling)``: the surface, the gate's ``Quality`` if it
    rejected the fit (else None) and the verdict fields; surface None for other errors."""
    start = time.perf_counter()
    try:
        surface = random_surface(seed, **sampling)
    except FitQualityError as exc:
        fields = {"gate": "rejected", "reason": short_reason(str(exc)), "message": str(exc)}
        surface, quality = exc.surface, exc.quality
    except GeometryError as exc:
        return None, None, {"gate": "error", "message": f"{type(exc).__name__}: {exc}"}
    else:
        fields, quality = {"gate": "accepted"}, None
    fields["seconds"] = time.perf_counter() - start  # a cache hit for accepted, cached fits
    return surface, quality, fields


def slice_truth(surface, quality: Any, truth) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Per-slice true p95 error (K,) and gate limit (K,) (metres), and the worst slice."""
    slice_v = np.asarray(surface.report.slice_v)
    true = np.fmax(*truth_slice_errors(surface, truth, slice_v))
    limit = slice_limits(surface, quality)
    ratio = true / limit
    worst = int(np.nanargmax(ratio))
    return (
        true,
        limit,
        {
            "true_worst": (worst, float(true[worst]) / MM, float(limit[worst]) / MM),
            "true_over": int(np.count_nonzero(np.nan_to_num(ratio) > 1.0)),
            "position": float((slice_v[worst] - surface.v_range[0]) / np.ptp(surface.v_range)),
        },
    )


def measure(seed: int, sampling: dict[str, Any], compare_points: int) -> dict[str, Any]:
    """Fit random shape ``seed`` as the bank does and compare it with its ground truth.

    :param compare_points: for a rejected seed, also fit a scan of this many points (0:
        not) and record its gate verdict and worst true error against the limit.
    """
    obj = random_shape(seed, **sampling)
    p = obj.parameters
    assert p is not None
    row: dict[str, Any] = {
        "seed": seed,
        "length_mm": p.length / MM,
        "radius_mm": p.max_radius / MM,
        "bend": "straight" if np.isinf(p.bend_radius) else f"{p.length / p.bend_radius:.2f} rad",
        "ends": "/".join(p.ends),
    }
    surface, quality, fields = fit_like_the_bank(seed, sampling)
    row.update(fields)
    if surface is None:
        return row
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
    true, limit, worst = slice_truth(surface, quality, obj.truth)
    row.update(worst)
    if quality is not None and quality.worst:
        flagged = int(quality.worst[0])  # the slice the gate's message names
        slice_v = np.asarray(surface.report.slice_v)
        row["flagged"] = {
            "slice": flagged,
            "v": float(slice_v[flagged]),
            "t_mm": float(slice_v[flagged] * surface.alpha) / MM,
            "length_mm": surface.skeleton_length / MM,
            "end": "start" if slice_v[flagged] < np.mean(surface.v_range) else "end",
            "gate_mm": float(quality.slice_error_p95[flagged]) / MM,
            "true_mm": float(true[flagged]) / MM,
            "limit_mm": float(limit[flagged]) / MM,
            # The same figure re-measured on the scan, and on the same samples without
            # sensor noise and outliers: what the noise adds at the flagged place.
            "again_mm": gate_figure(surface, obj.points, flagged) / MM,
            "noise_free_mm": gate_figure(
                surface,
                random_shape(seed, **{**sampling, "noise": 0.0, "outlier_fraction": 0.0}).points,
                flagged,
            )
            / MM,
        }
    if quality is not None and compare_points:
        other, other_quality, other_fields = fit_like_the_bank(seed, {"n_points": compare_points})
        row["compare"] = {"n_points": compare_points, "gate": other_fields["gate"]}
        if other is not None:
            scan = random_shape(seed, n_points=compare_points)  # the same shape and truth
            row["compare"].update(slice_truth(other, other_quality, scan.truth)[2])
    return row


def verdict(row: dict[str, Any]) -> str:
    """Whether the gate's verdict agrees with the truth (per-slice error vs the limit)."""
    if row["gate"] == "error":
        return "-"
    really_off = row["true_over"] > 0
    if row["gate"] == "accepted":
        return "missed: truly over the limit" if really_off else "right"
    flagged = row.get("flagged")
    if flagged is None:
        return "truly off somewhere" if really_off else "false positive"
    if flagged["true_mm"] > flagged["limit_mm"]:
        return "justified"
    return "justified elsewhere" if really_off else "false positive"


def report(rows: list[dict[str, Any]], command: str, load: str, sampling: str) -> str:
    """Markdown summary and per-seed table."""
    fitted = [r for r in rows if "mean_mm" in r]
    accepted = [r for r in rows if r["gate"] == "accepted"]
    rejected = [r for r in rows if r["gate"] == "rejected"]
    errors = [r for r in rows if r["gate"] == "error"]

    def stats(group: list[dict[str, Any]], key: str, scale: float = 1.0) -> str:
        x = np.array([float(r[key]) for r in group]) * scale
        if x.size == 0:
            return "-"
        return f"{np.median(x):.3g} (min {x.min():.3g}, max {x.max():.3g})"

    verdicts = [verdict(r) for r in rejected]
    missed = [r for r in accepted if verdict(r) != "right"]
    seeds = [r["seed"] for r in rows]
    lines = [
        "# Random shapes: the env's fits and quality gate against the exact surface",
        "",
        f"- command: `{command}`",
        f"- date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load before the run: {load}",
        f"- seeds {min(seeds)}-{max(seeds)}, each fitted as the env's bank fits it: "
        f"`random_surface(seed{sampling})` (resolve_surface, its cache, the quality gate)",
        f"- gate: accepted {len(accepted)} of {len(rows)}; rejected {len(rejected)} (seeds "
        f"{', '.join(str(r['seed']) for r in rejected) or 'none'}); other fit errors "
        f"{len(errors)}",
        f"- rejections against the truth: {verdicts.count('justified')} justified (the "
        "rejected fit's true p95 error at the slice the gate names exceeds the gate's limit "
        f"there), {verdicts.count('justified elsewhere')} justified elsewhere, "
        f"{verdicts.count('false positive')} false positives",
        f"- accepted fits truly over the limit in some slice (missed by the gate): "
        f"{len(missed)}"
        + (f" (seeds {', '.join(str(r['seed']) for r in missed)})" if missed else ""),
        "",
        "Ground-truth figures (millimetres; accepted fits / rejected fits, median (min, max)):",
        "",
        f"- mean distance: {stats(accepted, 'mean_mm')} / {stats(rejected, 'mean_mm')}",
        f"- 99th-percentile distance: {stats(accepted, 'p99_mm')} / {stats(rejected, 'p99_mm')}",
        f"- true surface area inside the valid range (%): "
        f"{stats(accepted, 'area_covered', 100.0)} / {stats(rejected, 'area_covered', 100.0)}",
        f"- skeleton length error (%): {stats(accepted, 'length_error', 100.0)} / "
        f"{stats(rejected, 'length_error', 100.0)}",
        f"- fit or cache load time (s, shared machine): {stats(fitted, 'seconds')}",
        "",
        "## Rejected seeds: the gate's figure and the true error at the slice it names",
        "",
        "`gate p95` is the gate's noise-averaged residual of the scan points there, `true p95` "
        "the larger of the fitted -> exact and exact -> fitted p95 distances over the same "
        "part of the surface (no noise), `limit` the gate's limit there (3 % of the local "
        "radius, clipped to [0.6, 1] mm). `again / noise-free`: the gate's figure there "
        "re-measured on the same scan (cleaned as the fit cleans it), and on the same samples "
        "of the shape without sensor noise and outliers. The last column fits the same shape "
        "from a smaller scan of it (the scan this benchmark used before it fitted the bank's "
        "way).",
        "",
        "| seed | ends | reason | flagged place | gate p95 | again / noise-free | true p95 "
        "| limit | true / limit | slices truly over | verdict "
        "| smaller scan: gate, worst true / limit |",
        "|---:|---|---|---|---:|---|---:|---:|---:|---:|---|---|",
    ]
    for r in rejected:
        compare = "-"
        if "compare" in r:
            c = r["compare"]
            compare = f"{c['n_points']} points: {c['gate']}"
            if "true_worst" in c:
                _, true_mm, limit_mm = c["true_worst"]
                compare += f", {true_mm:.2f} / {limit_mm:.2f} mm at {c['position']:.2f}"
        f = r.get("flagged")
        if f is None:
            lines.append(
                f"| {r['seed']} | {r['ends']} | {r['reason']} | - | - | - | - | - | - "
                f"| {r['true_over']} | {verdict(r)} | {compare} |"
            )
            continue
        place = f"{f['end']}: v = {f['v']:.3f} (t = {f['t_mm']:.1f} of {f['length_mm']:.1f} mm)"
        cells = (
            f"{f['gate_mm']:.2f} | {f['again_mm']:.2f} / {f['noise_free_mm']:.2f} | "
            f"{f['true_mm']:.2f} | {f['limit_mm']:.2f} | "
            f"{f['true_mm'] / f['limit_mm']:.2f}"
        )
        lines.append(
            f"| {r['seed']} | {r['ends']} | {r['reason']} | {place} | {cells} "
            f"| {r['true_over']} | {verdict(r)} | {compare} |"
        )
    lines += [
        "",
        "## Every seed",
        "",
        "`worst true / limit`: the slice whose true p95 error is largest against the gate's "
        "limit (for accepted fits the limit is recomputed from the fitted radius), its "
        "position along the valid range (0 start, 1 end) and the ratio.",
        "",
        "| seed | length (mm) | r_max (mm) | bend | ends | gate | mean (mm) | p99 (mm) "
        "| area in range | length error | worst true / limit | verdict |",
        "|---:|---:|---:|---|---|---|---:|---:|---:|---:|---|---|",
    ]
    for r in rows:
        if r["gate"] == "error":
            cells = ["error", "-", "-", "-", "-", str(r["message"])[:100], "-"]
        else:
            _, true_mm, limit_mm = r["true_worst"]
            gate = r["gate"] if r["gate"] == "accepted" else f"rejected: {r['reason']}"
            cells = [
                gate,
                f"{r['mean_mm']:.3f}",
                f"{r['p99_mm']:.3f}",
                f"{100 * float(r['area_covered']):.1f} %",
                f"{100 * float(r['length_error']):+.2f} %",
                f"{true_mm:.2f} / {limit_mm:.2f} mm at {r['position']:.2f}",
                verdict(r),
            ]
        lines.append(
            f"| {r['seed']} | {r['length_mm']:.1f} | {r['radius_mm']:.1f} | {r['bend']} "
            f"| {r['ends']} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs=2, default=BANK_SEEDS, metavar=("START", "STOP"))
    parser.add_argument(
        "--n-points", type=int, default=None, help="scan size (default: the bank's, 20000)"
    )
    parser.add_argument(
        "--compare-points",
        type=int,
        default=10_000,
        help="also fit each rejected seed from a scan of this many points (0: not); 10000 "
        "is what this benchmark fitted before it used the bank's path",
    )
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/random_shapes.md")
    args = parser.parse_args()
    sampling = {} if args.n_points is None else {"n_points": args.n_points}
    load = "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())
    rows = []
    for seed in range(*args.seeds):
        rows.append(measure(seed, sampling, args.compare_points))
        shown = {k: v for k, v in rows[-1].items() if k != "message"}
        print(shown, flush=True)
    command = "python benchmarks/bench_random_shapes.py " + " ".join(sys.argv[1:])
    shown_sampling = "".join(f", {k}={v}" for k, v in sampling.items())
    args.out.write_text(report(rows, command.strip(), load, shown_sampling))
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
