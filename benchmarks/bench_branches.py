"""Benchmark of branched objects (issue 24): decomposition, per-branch tubes, the atlas.

Usage (from the repository root)::

    python benchmarks/bench_branches.py --out benchmarks/results/branches.md
    python benchmarks/bench_branches.py --quick      # one seed, no point-count study
    python benchmarks/bench_branches.py --atlas-only # section 0 only (+ lid and dome ends)

0. The closed atlas (:func:`rolling_env.geometry.branch_atlas.atlas_from_branches`: tubes,
   leaf caps, junction charts) at 20k points: fit time, accuracy and coverage against the
   exact surface, the junctions' concavity against the exact surface's.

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
        "(area cm^2) | all tubes mean / p95 mm | coverage (1 mm) | uncovered cm^2 |",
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
            f"{row.name[5:]}: {row.mean * 1e3:.3f} / {row.p95 * 1e3:.3f} ({row.area * 1e4:.0f})"
            for row in acc.charts
        )
        area = obj.truth.area()
        rows.append(
            f"| {obj.name} | {n_points:,} | {t['total']:.1f} ({t['skeleton']:.1f} / "
            f"{t['decompose']:.2f} / {t['tubes']:.1f}) | {cpu:.1f} | {per} | "
            f"{acc.mean * 1e3:.3f} / {acc.p95 * 1e3:.3f} | {acc.coverage:.1%} | "
            f"{(1.0 - acc.coverage) * area * 1e4:.1f} of {area * 1e4:.0f} |"
        )
        print(rows[-1], flush=True)
        for tube in fit.tubes:
            if tube.problem:
                print(f"    branch {tube.index}: {tube.problem[:200]}", flush=True)
    return rows


def atlas_table(n_points: int, names: list[str], ends: str = "mixed") -> list[str]:
    """The whole branched atlas (tubes, leaf caps, junction charts) against the truth."""
    from rolling_env.geometry.branch_atlas import atlas_from_branches
    from rolling_env.geometry.branch_fit import fit_branches
    from rolling_env.geometry.branch_shapes import branched_object
    from rolling_env.geometry.cap_quality import atlas_accuracy

    rows = [
        "| object | points | fit wall s (branches / caps / junctions) | CPU s | charts "
        "(tubes, caps, junction faces) | mean / p95 mm | worst chart p95 mm | coverage (1 mm) "
        "| junction: J moved mm, most concave k 1/m (max R_s mm; truth) | refused |",
        "|---|---:|---:|---:|---|---:|---:|---:|---|---|",
    ]
    for name in names:
        obj = branched_object(name, ends, seed=1, n_points=n_points)
        cpu = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_branches(obj.points)
            atlas = atlas_from_branches(fit)
        cpu = time.process_time() - cpu
        rep = atlas_accuracy(atlas, obj.truth, n_samples=40_000)
        kinds = [c.name.split("-")[0] for c in atlas.atlas.charts]
        worst = max(rep.charts, key=lambda row: row.p95)
        junctions = "; ".join(
            f"{plan.moved * 1e3:.1f}, {c.min_curvature:.0f} ({c.max_sphere_radius * 1e3:.2f}; "
            f"{true_concavity(obj.truth, plan.centre):.0f})"
            for plan, c in zip(atlas.junctions, atlas.curvature, strict=True)
        )
        t, ta = fit.timings, atlas.timings
        rows.append(
            f"| {obj.name} | {n_points:,} | {t['total'] + ta['total']:.1f} ({t['total']:.1f} / "
            f"{ta['caps']:.1f} / {ta['junctions']:.1f}) | {cpu:.1f} | {kinds.count('tube')}, "
            f"{kinds.count('cap')}, {kinds.count('junction')} | {rep.mean * 1e3:.3f} / "
            f"{rep.p95 * 1e3:.3f} | {worst.name} {worst.p95 * 1e3:.3f} | {rep.coverage:.1%} | "
            f"{junctions or '-'} | {'; '.join(atlas.refused) or '-'} |"
        )
        print(rows[-1], flush=True)
        for piece, why in atlas.refused.items():
            print(f"    {piece}: {why[:200]}", flush=True)
    return rows


def true_concavity(truth: object, centre: np.ndarray, reach: float = 0.04) -> float:
    """The most concave principal curvature (1/m) of the exact surface within ``reach`` of
    ``centre``: the shape operator of the implicit function's Hessian (central
    differences, 10 um step) at 40k area samples."""
    points = truth.sample(40_000, np.random.default_rng(0))  # type: ignore[attr-defined]
    points = points[np.linalg.norm(points - centre, axis=1) < reach]
    f, h = truth.shape.f, 1e-5  # type: ignore[attr-defined]
    eye = np.eye(3) * h
    grad = np.stack([(f(points + e) - f(points - e)) / (2 * h) for e in eye], axis=1)
    hess = np.empty((len(points), 3, 3))
    for i in range(3):
        for j in range(3):
            hess[:, i, j] = (
                f(points + eye[i] + eye[j]) - f(points + eye[i] - eye[j])
                - f(points - eye[i] + eye[j]) + f(points - eye[i] - eye[j])
            ) / (4 * h * h)  # fmt: skip
    norm = np.linalg.norm(grad, axis=1)
    n = grad / norm[:, None]
    proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    shape_operator = proj @ hess @ proj / norm[:, None, None]
    return float(np.linalg.eigvalsh(shape_operator)[:, 0].min())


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
        "--atlas-only", action="store_true", help="only the branched atlas (section 0)"
    )
    parser.add_argument(
        "--data", type=Path, default=DATA, help="folder of the YCB scans (../shared/data)"
    )
    args = parser.parse_args()
    seeds = [1] if args.quick else [1, 2]
    start = dt.datetime.now(dt.timezone.utc)
    load0 = _load()
    sections = [
        "## 0. The branched atlas: tubes, leaf caps, junction charts (20,000 points, 0.5 mm "
        "noise, mixed ends)",
        "",
        "`atlas_from_branches(fit_branches(points))` measured by `cap_quality.atlas_accuracy` "
        "(40k area samples of the exact surface; per chart, area samples of its trusted "
        "region). The junction column: how far the node where the branch axes meet lies "
        "from the decomposition's junction estimate, the fitted junction chart's most "
        "concave principal curvature over its trusted region (the largest sphere radius "
        "with 1 + R_s k > 0 there) and the exact surface's most concave curvature within "
        "40 mm of the node.",
        "",
    ]
    sections += atlas_table(20_000, ["y", "t", "fork", "nozzle"])
    if args.atlas_only:
        sections += ["", "Lid and dome ends:", ""]
        sections += atlas_table(20_000, ["y", "t"], "lid")[2:]
        sections += atlas_table(20_000, ["y", "t"], "dome")[2:]
    if not args.atlas_only:
        sections += ["", "## 1. Decomposition of the branched test objects (20,000 points)", ""]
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
        "# Branched objects: decomposition, per-branch tubes, the closed atlas (issue 24)",
        "",
        "- Command: `python benchmarks/bench_branches.py"
        + (" --quick" if args.quick else "")
        + (" --atlas-only" if args.atlas_only else "")
        + f" --data {args.data} --out benchmarks/results/branches.md`",
        f"- Date: {start:%Y-%m-%d %H:%M} UTC; load average at start {load0}, at end {_load()} "
        "(2 cores shared with other jobs: wall-clock times vary by several times with the "
        "load; CPU s is the process CPU time of the fit)",
        f"- Machine: {os.cpu_count()} cores ({cpu_model()}), Python {platform.python_version()}",
        "- Objects: `rolling_env.geometry.branch_shapes` (smooth unions of round cones; exact "
        "closest-point distance), 0.3 % outliers and 3:1 view-dependent density.",
        "- Accuracy: area samples of each chart against the exact surface; coverage: area "
        "samples of the true surface within 1 mm of some chart (`cap_quality.atlas_accuracy`)."
        " Sections 2-3 measure the tubes alone (`branch_accuracy`): they stop short of each "
        "junction and have no caps, so the coverage there counts the junction gaps and the "
        "ends as uncovered; section 0 is the closed atlas.",
        "",
    ]
    text = "\n".join(header + sections) + "\n"
    if args.out:
        args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
