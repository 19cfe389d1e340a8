"""Benchmark of the geometry pipeline: stage times, peak memory, accuracy, cached loads.

Usage (from the repository root)::

    python benchmarks/bench_geometry.py                  # 5k, 20k, 50k, 100k points
    python benchmarks/bench_geometry.py --sizes 5000 20000 --out /tmp/geometry.md

Each size runs in a fresh subprocess so that its peak resident memory is its own. Every
subprocess also times a fixed reference workload (a sparse LU solve and KD-tree queries),
and the pipeline time is reported as a ratio to it, so figures taken on a busy or a
different machine stay comparable. Points are sampled from the YCB banana scan
(../shared/data/ycb_banana, skipped if absent) and from the built-in objects. The anchor
figures of pc-skeletor 1.0.0 are quoted from issue 3, not re-run.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from machine import cpu_model  # benchmarks/ is the script's folder

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
YCB = DATA / "ycb_banana" / "banana_scan.obj"
YCB_SCANS = {  # elongated scans that must fit, and scans that must be refused (issue 12)
    "YCB banana": DATA / "ycb_banana" / "banana_scan.obj",
    "YCB master chef can": DATA / "ycb_masterchefcan" / "scan.obj",
}
YCB_REFUSED = {
    "YCB power drill": (DATA / "ycb_powerdrill" / "scan.obj", "BranchingError"),
    "YCB gelatin box": (DATA / "ycb_gelatinbox" / "scan.obj", "CompactObjectError"),
}

ANCHOR = {  # pc-skeletor 1.0.0 contraction on YCB-banana samples (issue 3), seconds / GB
    5000: "12.5 s",
    20000: "41 s (23 s tuned), 0.74 GB",
    50000: "236 s",
    100000: "-",
}

CHILD = r"""
import json, resource, sys, time
import numpy as np

def reference():
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu
    from scipy.spatial import cKDTree
    start = time.perf_counter()
    n = 250
    lap1 = sp.diags([-1, 2, -1], [-1, 0, 1], shape=(n, n))
    lap = (sp.kronsum(lap1, lap1) + 1e-3 * sp.eye(n * n)).tocsc()
    splu(lap).solve(np.ones(n * n))
    pts = np.random.default_rng(0).uniform(size=(100_000, 3))
    cKDTree(pts).query(pts, k=8)
    return time.perf_counter() - start

from rolling_env.geometry import fit_surface, load_points
from rolling_env.geometry.objects import builtin_object, mesh_distance, procedural_object

source, n = sys.argv[1], int(sys.argv[2])
inside = None
if source == "ycb":
    import open3d as o3d
    points = load_points(sys.argv[3], n_points=n, seed=0)
    mesh = o3d.io.read_triangle_mesh(sys.argv[3])
    truth = lambda x: mesh_distance(x, np.asarray(mesh.vertices), np.asarray(mesh.triangles))
    axis = None
elif source.startswith("proc:"):
    points, exact = procedural_object(source[5:], n_points=n)
    truth, axis, inside = exact.distance, exact.axis(4000), exact.inside
else:
    obj = builtin_object(source, n_points=n)
    points, truth, axis = obj.points, obj.truth.distance, obj.truth.axis(4000)
base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
try:
    surface = fit_surface(points)
except Exception as exc:  # a refusal is a result: its type and message are recorded
    print(json.dumps({"source": source, "n": n, "refused": type(exc).__name__,
                      "message": str(exc), "total": time.perf_counter() - start}))
    sys.exit(0)
total = time.perf_counter() - start
peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
ref = reference()  # after the fit, so that its memory does not mask the fit's peak
distance = truth(surface.sample(128, 128))
result = {
    "source": source, "n": n, "total": total, "reference": ref,
    "timings": surface.report.timings, "peak_rss_mb": peak_rss / 1024,
    "base_rss_mb": base_rss / 1024, "mean_mm": 1e3 * float(distance.mean()),
    "p95_mm": 1e3 * float(np.percentile(distance, 95)),
    "method": surface.report.skeleton_method, "v_range": surface.v_range,
    "length_mm": 1e3 * surface.skeleton_length,
    "residual": [1e3 * surface.report.residual_mean, 1e3 * surface.report.residual_p95,
                 1e3 * surface.report.residual_max],
    "error_p95_mm": 1e3 * surface.report.error_p95,
    "coverage": surface.report.lateral_coverage,
}
if inside is not None:
    centre = surface.axis_point(np.linspace(*surface.v_range, 400))
    result["inside"] = float(np.mean(inside(centre)))
if axis is not None:
    from scipy.spatial import cKDTree
    v = np.linspace(*surface.v_range, 200)
    result["axis_mm"] = 1e3 * float(cKDTree(axis).query(surface.axis_point(v))[0].mean())
print(json.dumps(result))
"""

CACHE_CHILD = r"""
import json, tempfile, time
import numpy as np
from rolling_env.geometry import resolve_surface
with tempfile.TemporaryDirectory() as cache:
    start = time.perf_counter()
    resolve_surface("carrot", cache_dir=cache)
    first = time.perf_counter() - start
    loads = []
    for _ in range(20):
        start = time.perf_counter()
        resolve_surface("carrot", cache_dir=cache)
        loads.append(time.perf_counter() - start)
result = {"first": first, "cached_median": float(np.median(loads)), "cached_max": max(loads)}
print(json.dumps(result))
"""


def _run(code: str, *args: str) -> dict:
    env = dict(os.environ, PYTHONHASHSEED="0")
    out = subprocess.run(
        [sys.executable, "-c", code, *args], check=True, capture_output=True, text=True, env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _machine() -> str:
    cpu = cpu_model()
    memory = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        memory = f", {kb / 2**20:.0f} GB RAM"
    except (OSError, ValueError, IndexError):
        pass
    load = ", load average at start {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    return f"{os.cpu_count()} cores ({cpu}){memory}, Python {platform.python_version()}{load}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5000, 20000, 50000, 100000])
    parser.add_argument("--quality-sizes", type=int, nargs="+", default=[5000, 20000, 100000])
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "geometry.md"))
    args = parser.parse_args(argv)
    given = sys.argv[1:] if argv is None else argv
    command = "python benchmarks/bench_geometry.py" + ("" if not given else " " + " ".join(given))
    machine = _machine()
    rows = []
    sources = (["ycb"] if YCB.is_file() else []) + ["banana"]
    for source in sources:
        for n in args.sizes:
            result = _run(CHILD, source, str(n), str(YCB))
            rows.append(result)
            print(json.dumps(result), flush=True)
    quality_rows = []
    for label, path in YCB_SCANS.items():
        if path.is_file():
            for n in args.quality_sizes:
                quality_rows.append((label, _run(CHILD, "ycb", str(n), str(path))))
                print(json.dumps(quality_rows[-1][1]), flush=True)
    for name in ("can", "bottle", "spray_can"):
        for n in args.quality_sizes:
            quality_rows.append((f"procedural {name}", _run(CHILD, f"proc:{name}", str(n))))
            print(json.dumps(quality_rows[-1][1]), flush=True)
    refusals = [
        (label, expected, _run(CHILD, "ycb", "20000", str(path)))
        for label, (path, expected) in YCB_REFUSED.items()
        if path.is_file()
    ]
    refusals.append(("procedural box", "CompactObjectError", _run(CHILD, "proc:box", "20000")))
    objects = [_run(CHILD, name, "20000") for name in ("carrot", "banana", "egg")]
    for result in objects:
        print(json.dumps(result), flush=True)
    cache = _run(CACHE_CHILD)
    print(json.dumps(cache), flush=True)

    lines = [
        "# Geometry pipeline benchmark",
        "",
        f"- Command: `{command}`",
        f"- Date: {dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC",
        f"- Machine: {machine} (shared with other jobs: compare the ratio column)",
        "- Input: points sampled uniformly at random from the YCB banana scan mesh (no added"
        " noise), and built-in objects (0.5 mm noise, 0.3 % outliers, 3:1 density contrast).",
        "- `ref` is a fixed reference workload (sparse LU of a 62,500-unknown Laplacian + 100k"
        " KD-tree queries) timed in the same process; `total / ref` depends much less on the"
        " machine and its load.",
        "- Wall-clock times vary by up to 2x with the load other jobs put on the shared cores"
        " (the load average above); `total / ref` varies much less.",
        "",
        "## Whole pipeline (raw cloud -> FittedSurface), per stage",
        "",
        "| input | points | clean s | skeleton s | curve+slices s | spline s | total s | ref s |"
        " total/ref | peak RSS MB (base) | mean err mm |"
        " pc-skeletor 1.0.0 (skeleton only, quoted) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        t = r["timings"]
        lines.append(
            f"| {'YCB banana scan' if r['source'] == 'ycb' else 'built-in ' + r['source']} "
            f"| {r['n']:,} | {t['clean']:.2f} | {t['skeleton']:.2f} | {t['curve_and_slices']:.2f}"
            f" | {t['fourier_spline']:.3f} | {r['total']:.2f} | {r['reference']:.2f} "
            f"| {r['total'] / r['reference']:.1f} "
            f"| {r['peak_rss_mb']:.0f} ({r['base_rss_mb']:.0f}) "
            f"| {r['mean_mm']:.3f} "
            f"| {ANCHOR.get(r['n'], '-') if r['source'] == 'ycb' else ''} |"
        )
    lines += [
        "",
        "Peak RSS is the whole process (Python, numpy, scipy and, for the mesh input, open3d"
        " included); `base` is the resident size after imports and loading, before fitting.",
        "",
        "## Accuracy on the built-in objects (20,000 points, 0.5 mm noise)",
        "",
        "| object | skeleton path | mean surface error mm | p95 mm | skeleton-to-true-axis mm |"
        " skeleton length mm | valid v range | total s |",
        "|---|---|---:|---:|---:|---:|---|---:|",
    ]
    for r in objects:
        lines.append(
            f"| {r['source']} | {r['method']} | {r['mean_mm']:.3f} | {r['p95_mm']:.3f} "
            f"| {r.get('axis_mm', float('nan')):.2f} | {r['length_mm']:.1f} "
            f"| [{r['v_range'][0]:.3f}, {r['v_range'][1]:.3f}] | {r['total']:.2f} |"
        )
    lines += [
        "",
        "## Real scans and flat-ended objects (issue 12)",
        "",
        "YCB points sampled from the scan mesh without added noise; procedural objects with"
        " 0.5 mm noise, 0.3 % outliers and 3:1 density contrast. `truth` is the distance from"
        " the fitted surface to the scan mesh or the exact surface over the fitted range;"
        " `residual` is that of the input points (noise included); `inside` the fraction of"
        " the skeleton over the fitted range inside the object (procedural only).",
        "",
        "| input | points | truth mean mm | truth p95 mm | residual mean / p95 / max mm |"
        " error p95 mm | lateral coverage | inside | length mm | total s | peak RSS MB |",
        "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for label, r in quality_rows:
        if "refused" in r:
            lines.append(
                f"| {label} | {r['n']:,} | refused: {r['refused']} | | {r['message'][:160]} "
                f"| | | | | {r['total']:.2f} | |"
            )
            continue
        lines.append(
            f"| {label} | {r['n']:,} | {r['mean_mm']:.3f} | {r['p95_mm']:.3f} | "
            + " / ".join(f"{x:.2f}" for x in r["residual"])
            + f" | {r['error_p95_mm']:.3f} | {r['coverage']:.1%} | "
            f"{r.get('inside', float('nan')):.3f} | {r['length_mm']:.1f} | {r['total']:.2f} | "
            f"{r['peak_rss_mb']:.0f} |"
        )
    lines += [
        "",
        "| refused input (20k points) | expected | raised | message |",
        "|---|---|---|---|",
    ]
    for label, expected, r in refusals:
        raised = r.get("refused", "accepted!")
        lines.append(f"| {label} | {expected} | {raised} | {r.get('message', '')} |")
    lines += [
        "",
        "## Cached surface",
        "",
        f'- First `resolve_surface("carrot")` (fit + store): {cache["first"]:.2f} s',
        f"- Cached load: median {1e3 * cache['cached_median']:.1f} ms, max"
        f" {1e3 * cache['cached_max']:.1f} ms over 20 loads (target < 50 ms)",
        "",
        "Load average at the end: {:.2f} {:.2f} {:.2f}.".format(*os.getloadavg()),
        "",
        "Anchor (quoted from issue 3, not re-run): pc-skeletor 1.0.0 Laplacian contraction on"
        " YCB-banana samples took 12.5 s at 5k points, 41 s at 20k (23 s with tuned"
        " parameters) and 236 s at 50k, with 0.74 GB peak memory at 20k, on this kind of"
        " machine; on uniformly random samples it left 7-18 mm from the true axis.",
        "",
    ]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines))
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
