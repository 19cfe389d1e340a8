"""Benchmark of the whole-object fit (issue 23): the tube plus a radial cap at each end.

Usage (from the repository root)::

    python benchmarks/bench_caps.py --out benchmarks/results/caps.md
    python benchmarks/bench_caps.py --quick            # 20k points only, no basis study

For every test object (the cap kinds of :mod:`rolling_env.geometry.cap_shapes`, the
built-ins, and the YCB banana and master chef can when ../shared/data is present): the
fit time (tube, caps), the accuracy of each chart against ground truth (area-weighted mean
and p95 distance of the chart's trusted region to the exact surface or the scan mesh) and
the coverage (fraction of the true surface within 1 mm of some chart); the fit time at
5k, 20k and 100k points; and the cap-basis study behind the choice of a P-spline (a
ridge-regularised polynomial of the same size, on the same points).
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

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
SCANS = {
    "YCB banana": DATA / "ycb_banana" / "banana_scan.obj",
    "YCB master chef can": DATA / "ycb_masterchefcan" / "scan.obj",
}
MM = 1e-3


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"


def _objects(n_points: int, noise: float, patch: bool):
    from rolling_env.geometry.cap_shapes import CAP_SHAPES, cap_object
    from rolling_env.geometry.objects import builtin_object

    for name, shape in CAP_SHAPES.items():
        points, truth = cap_object(
            name, n_points=n_points, seed=1, noise=noise, missing_patch=patch
        )
        yield f"{name} ({'/'.join(shape.ends)})", points, truth
    if noise == 0.0005 and not patch:
        for name in ("carrot", "banana", "egg"):
            obj = builtin_object(name, n_points=n_points)
            yield f"built-in {name}", obj.points, obj.truth
        for name, path in SCANS.items():
            if path.is_file():
                yield name, *_scan(path, n_points)


def _scan(path: Path, n_points: int, noise: float = 0.0):
    import trimesh

    from rolling_env.geometry import load_points
    from rolling_env.geometry.cap_quality import MeshTruth

    mesh = trimesh.load_mesh(path, process=False)
    points = load_points(path, n_points=n_points)
    if noise:
        points = points + np.random.default_rng(0).normal(scale=noise, size=points.shape)
    return points, MeshTruth(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64))


def _fit(points: np.ndarray):
    from rolling_env.geometry.caps import fit_atlas_charts

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cpu = time.process_time()
        atlas = fit_atlas_charts(points, strict=False)
        atlas.timings["cpu"] = time.process_time() - cpu
        return atlas


def accuracy_rows(n_points: int, noise: float, patch: bool) -> list[str]:
    from rolling_env.geometry.cap_quality import atlas_accuracy

    rows = []
    for label, points, truth in _objects(n_points, noise, patch):
        try:
            atlas = _fit(points)
        except Exception as error:  # a refusal of the tube fit is a result too
            rows.append(f"| {label} | refused: {type(error).__name__}: {str(error)[:120]} |")
            continue
        report = atlas_accuracy(atlas, truth, n_samples=20_000)
        charts = {row.name: row for row in report.charts}

        def cell(name: str, charts: dict = charts) -> str:
            row = charts.get(name)
            return "refused" if row is None else f"{row.mean / MM:.3f} / {row.p95 / MM:.3f}"

        refused = "; ".join(f"{end}: {why[:90]}" for end, why in atlas.refused.items())
        rows.append(
            f"| {label} | {atlas.timings['tube']:.2f} | {atlas.timings['caps']:.2f} | "
            f"{atlas.timings['cpu']:.2f} | "
            f"{cell('tube')} | {cell('cap-start')} | {cell('cap-end')} | "
            f"{report.mean / MM:.3f} / {report.p95 / MM:.3f} | {report.coverage:.1%} | "
            f"{refused or '-'} |"
        )
        print(rows[-1], flush=True)
    return rows


def size_rows(sizes: list[int]) -> list[str]:
    from rolling_env.geometry.cap_shapes import cap_object

    rows = []
    cases = [("can_r2", None), ("capsule", None), ("tip", None)]
    if SCANS["YCB banana"].is_file():
        cases.append(("YCB banana", SCANS["YCB banana"]))
    for name, path in cases:
        for n in sizes:
            points = _scan(path, n)[0] if path else cap_object(name, n_points=n, seed=1)[0]
            start = time.perf_counter()
            atlas = _fit(points)
            total = time.perf_counter() - start
            rows.append(
                f"| {name} | {n:,} | {atlas.timings['tube']:.2f} | {atlas.timings['caps']:.2f} "
                f"| {total:.2f} | {atlas.timings['cpu']:.2f} | {len(atlas.caps)} |"
            )
            print(rows[-1], flush=True)
    return rows


def basis_rows() -> list[str]:
    """P-spline against a ridge polynomial of about the same size on the same cap points."""
    from scipy.interpolate import SmoothBivariateSpline

    from rolling_env.atlas import RadialChart
    from rolling_env.geometry.cap_quality import cap_mesh
    from rolling_env.geometry.cap_shapes import cap_object
    from rolling_env.geometry.cap_spline import angular_coordinates

    rows = []
    for name in ("can_r1", "can_r3", "capsule", "tip"):
        points, truth = cap_object(name, n_points=20_000, seed=1)
        atlas = _fit(points)
        for cap in atlas.caps:
            chart = cap.chart
            spline_d = truth.distance(cap_mesh(chart)[0])
            a, b = chart.inverse(cap.points)
            q = angular_coordinates(a, b)
            r = np.linalg.norm(cap.points - chart.centre, axis=1)
            degree = int(math.sqrt(2 * cap.radius.n**2)) - 1  # about K^2 monomials
            degree = min(degree, 24)
            start = time.perf_counter()
            poly = _RidgePolynomial.fit(q, r, degree, 1e-8)
            poly_time = time.perf_counter() - start
            poly_chart = RadialChart(
                chart.centre, chart.frame[2], poly, chart.max_angle, reference=chart.frame[0]
            )
            poly_d = truth.distance(cap_mesh(poly_chart)[0])
            # FITPACK's smoothing spline of the same coordinates, smoothing s = n (0.5 mm)^2.
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                start = time.perf_counter()
                fitpack = _Fitpack(SmoothBivariateSpline(*q.T, r, s=r.size * 0.0005**2))
                fitpack_time = time.perf_counter() - start
            fitpack_chart = RadialChart(
                chart.centre, chart.frame[2], fitpack, chart.max_angle, reference=chart.frame[0]
            )
            fitpack_d = truth.distance(cap_mesh(fitpack_chart)[0])
            note = "; ".join(sorted({str(w.message)[:20] for w in caught})) or "-"
            rows.append(
                f"| {name} {cap.end} | {cap.radius.n}x{cap.radius.n} | "
                f"{spline_d.mean() / MM:.3f} / {np.percentile(spline_d, 95) / MM:.3f} | "
                f"degree {degree} ({poly.n_terms} terms) | "
                f"{poly_d.mean() / MM:.3f} / {np.percentile(poly_d, 95) / MM:.3f} | "
                f"{poly_time:.2f} | "
                f"{fitpack_d.mean() / MM:.3f} / {np.percentile(fitpack_d, 95) / MM:.3f} | "
                f"{fitpack_time:.2f} | {note} |"
            )
            print(rows[-1], flush=True)
    return rows


class _Fitpack:
    """A FITPACK ``SmoothBivariateSpline`` of the angular coordinates as a radius (value
    only, as :class:`_RidgePolynomial`)."""

    def __init__(self, spline) -> None:
        self.spline = spline

    def jet(self, a, b):
        from rolling_env.geometry.cap_spline import angular_coordinates

        a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        q = angular_coordinates(a.ravel(), b.ravel())
        value = self.spline.ev(q[:, 0], q[:, 1]).reshape(a.shape)
        zero = np.zeros_like(value)
        return value, zero, zero, zero, zero, zero


class _RidgePolynomial:
    """A ridge-regularised polynomial of the angular coordinates (the basis compared
    against); only its value is needed here (the caps' mesh), derivatives are zero."""

    def __init__(self, powers: np.ndarray, coefficients: np.ndarray, scale: float) -> None:
        self.powers, self.coefficients, self.scale = powers, coefficients, scale

    @property
    def n_terms(self) -> int:
        return int(self.powers.shape[0])

    @classmethod
    def fit(cls, q: np.ndarray, r: np.ndarray, degree: int, ridge: float) -> _RidgePolynomial:
        powers = np.array([(i, d - i) for d in range(degree + 1) for i in range(d + 1)])
        scale = float(np.max(np.abs(q)))
        design = cls._design(q / scale, powers)
        gram = design.T @ design
        gram += ridge * np.trace(gram) / gram.shape[0] * np.eye(gram.shape[0])
        return cls(powers, np.linalg.solve(gram, design.T @ r), scale)

    @staticmethod
    def _design(q: np.ndarray, powers: np.ndarray) -> np.ndarray:
        return np.prod(q[:, None, :] ** powers[None, :, :], axis=2)

    def jet(self, a, b):
        from rolling_env.geometry.cap_spline import angular_coordinates

        a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        q = angular_coordinates(a.ravel(), b.ravel()) / self.scale
        value = (self._design(q, self.powers) @ self.coefficients).reshape(a.shape)
        zero = np.zeros_like(value)
        return value, zero, zero, zero, zero, zero


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None, help="write the Markdown report here")
    parser.add_argument("--sizes", type=int, nargs="+", default=[5_000, 20_000, 100_000])
    parser.add_argument("--quick", action="store_true", help="20k points only, no basis study")
    parser.add_argument("--basis-only", action="store_true", help="only the cap-basis study")
    parser.add_argument(
        "--data", type=Path, default=DATA, help=f"folder of the YCB scans (default {DATA})"
    )
    args = parser.parse_args(argv)
    SCANS.update(
        {
            "YCB banana": args.data / "ycb_banana" / "banana_scan.obj",
            "YCB master chef can": args.data / "ycb_masterchefcan" / "scan.obj",
        }
    )
    sys.path.insert(0, str(ROOT))
    started = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    load_start = _load()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    header = (
        "| object (ends) | tube fit s | caps s | CPU s | tube mean / p95 mm "
        "| cap-start mean / p95 mm | cap-end mean / p95 mm | all charts mean / p95 mm "
        "| coverage (1 mm) | caps refused |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    )
    if args.basis_only:
        print("\n".join(basis_rows()))
        return 0
    sections = ["## Accuracy and coverage, 20,000 points, 0.5 mm noise\n", header]
    sections += accuracy_rows(20_000, 0.0005, False)
    sections += ["\n## 1 mm noise and missing patches (side and first end), 20,000 points\n"]
    sections += [header, *accuracy_rows(20_000, 0.001, True)]
    if SCANS["YCB banana"].is_file():
        from rolling_env.geometry.cap_quality import atlas_accuracy

        points, truth = _scan(SCANS["YCB banana"], 20_000, noise=0.001)
        atlas = _fit(points)
        report = atlas_accuracy(atlas, truth, n_samples=20_000)
        sections += [
            "\n## YCB banana with 1 mm Gaussian noise, against the clean scan mesh\n",
            "```text",
            str(report),
            "```",
        ]
    if not args.quick:
        sections += [
            "\n## Fit time by point count (whole fit: clean, tube, caps; 0.5 mm noise)\n",
            "| object | points | tube s | caps s | total s | CPU s | caps |",
            "|---|---:|---:|---:|---:|---:|---:|",
            *size_rows(args.sizes),
            "\n## Cap basis: P-spline against a ridge polynomial (same points, 20k-point fits)\n",
            "Distances from the vertices of the cap's trusted cone (a polar grid) to the exact "
            "surface, mean / p95 in mm. The polynomial is of the same angular coordinates with "
            "about as many terms as the spline has coefficients and a 1e-8 relative ridge; "
            "FITPACK is scipy's `SmoothBivariateSpline` of the same coordinates (cubic, "
            "smoothing `s = n (0.5 mm)^2`, its own knots).\n",
            "| cap | spline | spline mean / p95 mm | polynomial | polynomial mean / p95 mm "
            "| polynomial fit s | FITPACK mean / p95 mm | FITPACK fit s | FITPACK warnings |",
            "|---|---|---:|---|---:|---:|---:|---:|---|",
            *basis_rows(),
        ]
    lines = [
        "# Whole-object fit: tube and caps (issue 23)",
        "",
        f"- Command: `python benchmarks/bench_caps.py{' --quick' if args.quick else ''}"
        f"{' --out ' + str(args.out) if args.out else ''}"
        f"{' --data ' + str(args.data) if args.data != DATA else ''}` (branch caps at {commit})",
        f"- Date: {started}; load average at start {load_start}, at end {_load()} "
        "(2 cores shared with other jobs: wall-clock times vary by up to 2x with the load)",
        f"- Machine: {os.cpu_count()} cores ({cpu_model()}), Python {platform.python_version()}",
        "- Inputs: the cap test objects of `rolling_env.geometry.cap_shapes` (seed 1; exact "
        "meridian distance), the built-ins (exact surface), the YCB scans (distance to the "
        "scan mesh); 0.3 % outliers and a 3:1 view-dependent density on the synthetic ones.",
        "- Times: wall-clock seconds of `fit_atlas_charts` (tube = `fit_surface`, caps = the "
        "cap fits and gates); `CPU s` the process CPU time of the whole fit, which the load "
        "of other jobs inflates much less than the wall clock.",
        "- Accuracy: area samples of each chart's trusted region (the tube over its trimmed "
        "range, each cap over its cone) against the truth; coverage: area samples of the true "
        "surface within 1 mm of some chart.",
        "",
        *sections,
        "",
    ]
    text = "\n".join(lines)
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
