"""Benchmark of the geodesic table (rolling_env.geometry.geodesic): build, query, accuracy.

Usage (from the repository root)::

    python benchmarks/bench_geodesic.py --out benchmarks/results/geodesic.md

Per built-in object: the table build (CPU seconds of the process, best of ``--repeats``,
and the wall time beside it), the per-row cost of one distance for B = 4096 rows through
the batch kernel and through the validated numpy entry point, the same for the env's
straight-skeleton metric (``envs.tasks.ObjectMetric``) in the same run, and the accuracy
against exact polyhedral geodesics (pygeodesic, MMP) on a ``--grid`` x ``--grid``
triangulation of X, for env-like long pairs and for short pairs (a few mm), beside the
straight-skeleton metric's error on the same pairs.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import time
from pathlib import Path

import numpy as np

from rolling_env.envs.tasks import ObjectMetric
from rolling_env.geometry import resolve_surface
from rolling_env.geometry.geodesic import (
    build_geodesic_table,
    chart_mesh,
    geodesic_distance,
    geodesic_distances_kernel,
)

B = 4096
V_MARGIN = 0.1


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def build_cost(surface, repeats: int):
    cpu, wall, table = [], [], None
    for _ in range(repeats):
        table = build_geodesic_table(surface)
        cpu.append(table.info["seconds"])
        wall.append(table.info["wall_seconds"])
    return table, min(cpu), min(wall)


def per_row_ns(function, repeats: int = 300) -> float:
    function()
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - start)
    return best / B * 1e9


def accuracy(surface, table, grid: int, n_sources: int, rng):
    import pygeodesic.geodesic as geodesic

    points, faces, u, v = chart_mesh(surface, grid, grid)
    solver = geodesic.PyGeodesicAlgorithmExact(points, faces)
    metric = ObjectMetric(surface)
    v_min, v_max = surface.v_range
    margin = V_MARGIN * (v_max - v_min)

    def env_like(n):
        rows = np.abs(v[None, :] - rng.uniform(v_min + margin, v_max - margin, n)[:, None])
        return rows.argmin(axis=1), rng.integers(0, grid, n)

    out = {
        "long": [],
        "short": [],
        "long_old": [],
        "short_old": [],
        "short_len": [],
        "long_len": [],
    }
    for row, col in zip(*env_like(n_sources), strict=True):
        source = np.array([row * grid + col])
        reference, _ = solver.geodesicDistances(source, None)
        reference = reference.reshape(grid, grid)
        rows, cols = env_like(500)
        s_rows = np.clip(row + rng.integers(-6, 7, 300), 0, grid - 1)
        s_cols = (col + rng.integers(-6, 7, 300)) % grid
        for key, rr, cc in (("long", rows, cols), ("short", s_rows, s_cols)):
            ref = reference[rr, cc]
            keep = ref > 0
            ours = geodesic_distance(table, u[col], v[row], u[cc], v[rr])[keep]
            old = metric.distance(u[col], v[row], u[cc], v[rr])[keep]
            out[key].append(ours / ref[keep] - 1.0)
            out[f"{key}_old"].append(old / ref[keep] - 1.0)
            out[f"{key}_len"].append(ref[keep])
    return {k: np.concatenate(x) for k, x in out.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--grid", type=int, default=160)
    parser.add_argument("--sources", type=int, default=4)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    lines = [
        "# Geodesic table benchmarks",
        "",
        f"- command: `python benchmarks/bench_geodesic.py --repeats {args.repeats} "
        f"--grid {args.grid} --sources {args.sources}`",
        f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC",
        f"- machine: {platform.machine()}, {platform.system()}, Python "
        f"{platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs",
        f"- load average (1, 5, 15 min) at start: {load()} (shared machine: wall times "
        "mostly measure the other jobs; the build column is CPU seconds of this process)",
        "",
        "## Cost",
        "",
        f"Build: best of {args.repeats}. Query: one distance per row for B = {B} random "
        "(u, v) pairs, best of 300 calls; the straight-skeleton metric (the envs' current "
        "`ObjectMetric.distance`, numpy) in the same run for the ratio.",
        "",
        "| object | build CPU s | build wall s | graph nodes / edges | table MB | kernel ns/row "
        "| numpy entry ns/row | straight-skeleton numpy ns/row |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    accuracy_rows = []
    for name in ("carrot", "banana", "egg"):
        surface = resolve_surface(name)
        table, cpu, wall = build_cost(surface, args.repeats)
        u1, u2 = rng.uniform(-np.pi, np.pi, (2, B))
        v1, v2 = rng.uniform(*surface.v_range, (2, B))
        out = np.empty(B)
        kernel = per_row_ns(
            lambda t=table, a=(u1, v1, u2, v2), o=out: geodesic_distances_kernel(
                t.rho, t.metric, t.params, *a, o
            )
        )
        pairs = (u1, v1, u2, v2)
        entry = per_row_ns(lambda t=table, a=pairs: geodesic_distance(t, *a))
        metric = ObjectMetric(surface)
        old = per_row_ns(lambda m=metric, a=pairs: m.distance(*a))
        size = (table.rho.nbytes + table.metric.nbytes) / 1e6
        lines.append(
            f"| {name} | {cpu:.2f} | {wall:.2f} | {table.info['graph_nodes']:.0f} / "
            f"{table.info['graph_edges']:.0f} | {size:.2f} | {kernel:.0f} | {entry:.0f} | "
            f"{old:.0f} |"
        )
        acc = accuracy(surface, table, args.grid, args.sources, rng)
        accuracy_rows.append((name, acc))
        print(lines[-1], flush=True)
    lines += [
        "",
        "## Accuracy against exact polyhedral geodesics",
        "",
        f"Reference: pygeodesic (MMP exact) on a {args.grid} x {args.grid} triangulation of "
        f"X = `surface.point`; {args.sources} env-like sources per object (u uniform, v "
        "uniform on the range less 10 % at each end), 500 env-like targets each (long) and "
        "300 targets within 6 grid steps (short). Relative error `d / d_ref - 1`: min, "
        "median of |.|, max; the straight-skeleton metric (`ObjectMetric`) on the same pairs.",
        "",
        "| object | pairs | d_ref range mm | geodesic table: min / med abs / max | "
        "straight-skeleton: min / med abs / max |",
        "| --- | --- | --- | --- | --- |",
    ]

    def stats(e):
        return f"{e.min():+.2%} / {np.median(np.abs(e)):.2%} / {e.max():+.2%}"

    for name, acc in accuracy_rows:
        lines.append(
            f"| {name} | long ({acc['long'].size}) | {acc['long_len'].min() * 1e3:.1f} - "
            f"{acc['long_len'].max() * 1e3:.1f} | {stats(acc['long'])} | {stats(acc['long_old'])} |"
        )
        lengths = acc["short_len"] * 1e3
        lines.append(
            f"| {name} | short ({acc['short'].size}) | {lengths.min():.1f} - "
            f"{lengths.max():.1f} (median {np.median(lengths):.1f}) | {stats(acc['short'])} | "
            f"{stats(acc['short_old'])} |"
        )
    lines += ["", f"- load average at end: {load()}", ""]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()
