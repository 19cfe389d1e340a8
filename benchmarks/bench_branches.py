"""Benchmark of branched objects (issue 24): skeleton decomposition and per-branch tubes.

Usage (from the repository root)::

    python benchmarks/bench_branches.py --out benchmarks/results/branches.md
    python benchmarks/bench_branches.py --quick      # one seed, no point-count study

1. Decomposition on the procedural branched objects of
   :mod:`rolling_env.geometry.branch_shapes` (Y, T, fork, nozzle; dome, lid and mixed
   ends; 0.5 mm noise, and 1 mm noise with missing patches; two seeds): branches and
   junctions found against the truth, the largest junction error, the spurs pruned; and on
   objects without a junction (built-ins, cap test objects, flat-ended procedural objects,
   an open cone): no false branch.
2. Per-branch tubes at 20k points: decomposition + fit time, each branch's accuracy
   against the exact surface (area-weighted mean and p95 over the tube), the coverage of
   the true surface within 1 mm of some tube, and the uncovered area (near a junction:
   left for the junction charts; at the leaves: for caps).
3. Fit time at 5k, 20k and 100k points.
4. The representation chosen for the YCB scans (../shared/data, skipped when absent) and
   what the decomposition finds on the power drill.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from machine import cpu_model  # benchmarks/ is the script's folder

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"


def _scans(data: Path) -> dict[str, Path]:
    return {
        "YCB power drill": data / "ycb_powerdrill" / "scan.obj",
        "YCB gelatin box": data / "ycb_gelatinbox" / "scan.obj",
        "YCB master chef can": data / "ycb_masterchefcan" / "scan.obj",
        "YCB banana": data / "ycb_banana" / "banana_scan.obj",
    }


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"


def _decompose(points):
    from rolling_env.geometry.branching import decompose
    from rolling_env.geometry.cleaning import clean_points
    from rolling_env.geometry.skeleton import extract_skeleton

    cloud, _ = clean_points(points)
    return decompose(extract_skeleton(cloud, raise_branching=False), cloud)


def decomposition_table(seeds: list[int]) -> list[str]:
    from rolling_env.geometry.branch_shapes import BRANCH_SHAPE_NAMES, branched_object

    rows = [
        "| object | noise, patches | seeds | branches found (true) | junctions found (true) "
        "| worst junction error mm (/ radius) | spurs pruned | correct |",
        "|---|---|---|---|---|---:|---:|---|",
    ]
    for name in BRANCH_SHAPE_NAMES:
        for ends in ("dome", "lid", "mixed"):
            for noise, patch in ((0.0005, False), (0.001, True)):
                found_b, found_j, errors, pruned, ok = [], [], [], 0, True
                for seed in seeds:
                    obj = branched_object(name, ends, seed=seed, noise=noise, missing_patch=patch)
                    d = _decompose(obj.points)
                    truth = np.array(obj.truth.shape.junctions)
                    found_b.append(len(d.branches))
                    found_j.append(len(d.junctions))
                    pruned += len(d.pruned)
                    for j in d.junctions:
                        e = float(np.min(np.linalg.norm(truth - j.position, axis=1)))
                        errors.append((e, e / j.radius))
                    ok &= len(d.branches) == obj.truth.shape.n_branches and len(d.junctions) == len(
                        truth
                    )
                worst = max(errors) if errors else (float("nan"), float("nan"))
                rows.append(
                    f"| {name}/{ends} | {noise * 1e3:.1f} mm{', patches' if patch else ''} | "
                    f"{len(seeds)} | {', '.join(map(str, found_b))} ({obj.truth.shape.n_branches}) "
                    f"| {', '.join(map(str, found_j))} ({len(truth)}) | {worst[0] * 1e3:.1f} "
                    f"({worst[1]:.2f}) | {pruned} | {'yes' if ok else '**no**'} |"
                )
                print(rows[-1], flush=True)
    return rows


def false_branch_table(seeds: list[int]) -> list[str]:
    sys.path.insert(0, str(ROOT / "tests" / "geometry"))
    from shapes import open_cone

    from rolling_env.geometry.cap_shapes import CAP_SHAPES, cap_object
    from rolling_env.geometry.objects import builtin_object, procedural_object

    def objects(seed: int):
        for name in ("carrot", "banana", "egg"):
            yield f"built-in {name}", builtin_object(name, seed=seed).points
        for name in CAP_SHAPES:
            yield name, cap_object(name, seed=seed)[0]
            yield (
                f"{name}, 1 mm + patches",
                cap_object(name, seed=seed, noise=0.001, missing_patch=True)[0],
            )
        for name in ("bottle", "can", "spray_can"):
            yield name, procedural_object(name, seed=seed)[0]
        yield "open cone", open_cone(seed=seed)

    rows = ["| object | seed | branches | junctions | spurs pruned |", "|---|---:|---:|---:|---:|"]
    for seed in seeds:
        for label, points in objects(seed):
            d = _decompose(points)
            rows.append(
                f"| {label} | {seed} | {len(d.branches)} | {len(d.junctions)} | {len(d.pruned)} |"
            )
            print(rows[-1], flush=True)
    return rows


def fit_table(n_points: int, names: list[str]) -> list[str]:
    from rolling_env.geometry.branch_fit import branch_accuracy, fit_branches
    from rolling_env.geometry.branch_shapes import branched_object

    rows = [
        "| object | points | wall s (skeleton / decompose / tubes) | CPU s | branch: mean / p95 mm "
        "(area cm^2) | all tubes mean / p95 mm | coverage (1 mm) | uncovered cm^2 (at "
        "junctions) |",
        "|---|---:|---:|---:|---|---:|---:|---:|",
    ]
    for name in names:
        obj = branched_object(name, "mixed", seed=1, n_points=n_points)
        cpu = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_branches(obj.points)
        cpu = time.process_time() - cpu
        acc = branch_accuracy(fit, obj.truth)
        t = fit.timings
        per = "; ".join(
            f"{i}: {m * 1e3:.3f} / {p * 1e3:.3f} ({a * 1e4:.0f})"
            if np.isfinite(m)
            else f"{i}: not fitted"
            for i, (a, m, p) in enumerate(acc.branches)
        )
        rows.append(
            f"| {obj.name} | {n_points:,} | {t['total']:.1f} ({t['skeleton']:.1f} / "
            f"{t['decompose']:.2f} / {t['tubes']:.1f}) | {cpu:.1f} | {per} | "
            f"{acc.mean * 1e3:.3f} / {acc.p95 * 1e3:.3f} | {acc.coverage:.1%} | "
            f"{acc.uncovered * 1e4:.1f} ({acc.uncovered_junction * 1e4:.1f}) of "
            f"{acc.area * 1e4:.0f} |"
        )
        print(rows[-1], flush=True)
        for tube in fit.tubes:
            if tube.problem:
                print(f"    branch {tube.index}: {tube.problem[:200]}", flush=True)
    return rows


def scan_section(data: Path) -> list[str]:
    from rolling_env.geometry.io import load_points
    from rolling_env.geometry.representation import choose_representation

    lines: list[str] = []
    present = {k: p for k, p in _scans(data).items() if p.is_file()}
    if not present:
        return [f"The YCB scans are not present ({data}): skipped."]
    lines += ["| scan | representation | reason |", "|---|---|---|"]
    for label, path in present.items():
        points = np.asarray(load_points(path))
        rep = choose_representation(points)
        lines.append(f"| {label} | {rep.kind} | {rep.reason} |")
        print(lines[-1], flush=True)
        if label == "YCB power drill":
            drill = rep.decomposition
    if "YCB power drill" in present:
        lines += [
            "",
            "Power drill decomposition (area samples of the scan mesh, `load_points` default):",
            "",
        ]
        lines += [f"- {drill.summary()}"]
        for i, b in enumerate(drill.branches):
            lines.append(
                f"- branch {i}: {b.ends[0]} -> {b.ends[1]}, {b.length * 1e3:.0f} mm long, "
                f"radius {b.radius * 1e3:.1f} mm, from ("
                + ", ".join(f"{1e3 * x:.0f}" for x in b.path[0])
                + ") to ("
                + ", ".join(f"{1e3 * x:.0f}" for x in b.path[-1])
                + ") mm"
            )
        for s in drill.spurs:
            lines.append(
                f"- spur {'kept' if s.kept else 'pruned'}: {s.length * 1e3:.0f} mm, protrudes "
                f"{s.protrusion * 1e3:.0f} mm = {s.ratio:.1f} radii"
            )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--data", type=Path, default=DATA, help="folder of the YCB scans (../shared/data)"
    )
    args = parser.parse_args()
    seeds = [1] if args.quick else [1, 2]
    start = dt.datetime.now(dt.timezone.utc)
    load0 = _load()
    sections = ["## 1. Decomposition of the branched test objects (20,000 points)", ""]
    sections += decomposition_table(seeds)
    sections += ["", "## No false branch (20,000 points; 0.5 mm noise unless stated)", ""]
    sections += false_branch_table(seeds[:1])
    sections += ["", "## 2. Per-branch tubes, 20,000 points, 0.5 mm noise, mixed ends", ""]
    sections += fit_table(20_000, ["y", "t", "fork", "nozzle"])
    if not args.quick:
        sections += ["", "## 3. Fit time by point count (Y, mixed ends)", ""]
        table = fit_table(5_000, ["y"]) + fit_table(100_000, ["y"])[2:]
        sections += table
    sections += ["", "## 4. YCB scans", ""]
    sections += scan_section(args.data)
    header = [
        "# Branched objects: decomposition and per-branch tubes (issue 24)",
        "",
        "- Command: `python benchmarks/bench_branches.py"
        + (" --quick" if args.quick else "")
        + f" --data {args.data} --out benchmarks/results/branches.md`",
        f"- Date: {start:%Y-%m-%d %H:%M} UTC; load average at start {load0}, at end {_load()} "
        "(2 cores shared with other jobs: wall-clock times vary by several times with the "
        "load; CPU s is the process CPU time of the fit)",
        f"- Machine: {os.cpu_count()} cores ({cpu_model()}), Python {platform.python_version()}",
        "- Objects: `rolling_env.geometry.branch_shapes` (smooth unions of round cones; exact "
        "closest-point distance), 0.3 % outliers and 3:1 view-dependent density.",
        "- Accuracy: area samples of each fitted tube against the exact surface; coverage: "
        "area samples of the true surface within 1 mm of some tube. The tubes stop short of "
        "each junction (the junction charts are a later part of issue 24) and have no caps "
        "here, so the coverage counts the junction gaps and the ends as uncovered.",
        "",
    ]
    text = "\n".join(header + sections) + "\n"
    if args.out:
        args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
