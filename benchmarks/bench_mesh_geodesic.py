"""Benchmark of the mesh geodesics (rolling_env.geometry.mesh_geodesic) against the env's tables.

Usage (from the repository root)::

    python benchmarks/bench_mesh_geodesic.py --out benchmarks/results/mesh_geodesic.md

Per built-in object, on the ``--grid`` x ``--grid`` chart-grid triangulation of X with the
query points inserted as vertices: the error against exact polyhedral geodesics (MMP,
pygeodesic) of the env's geodesic table (rolling_env.geometry.geodesic), of the heat method
(potpourri3d) and of the length of potpourri3d's log map, for env-like long pairs and short
pairs (a few grid steps), and of potpourri3d's edge-flip geodesic paths on a few long pairs;
and the cost of each (CPU seconds of this process): the table's build, each solver's set-up
and one source (one path for edge flips). A mesh-based table would need one solve per
coarse table node (``n_u (n_v + 1)`` = 416 sources); that column is set-up + 416 solves.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import time
from pathlib import Path

import numpy as np
from bench_geometry import _machine  # benchmarks/ is the script's folder

from rolling_env.geometry import resolve_surface
from rolling_env.geometry.geodesic import DEFAULT_OPTIONS, build_geodesic_table, geodesic_distance
from rolling_env.geometry.mesh_geodesic import (
    LOG_MAP_STRATEGY,
    MeshGeodesics,
    chart_grid_mesh,
    insert_sites,
)

V_MARGIN = 0.1
N_LONG, N_SHORT, SHORT_STEPS = 500, 300, 6
N_FLIP = 30  # long targets per source traced by edge flips (about 10 ms each)
TABLE_SOURCES = DEFAULT_OPTIONS["n_u"] * (DEFAULT_OPTIONS["n_v"] + 1)
TABLE_PAIRS = TABLE_SOURCES * (TABLE_SOURCES - 1) // 2


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def cpu(function):
    """(result, CPU seconds of this process) of ``function()``."""
    start = time.process_time()
    result = function()
    return result, time.process_time() - start


def chart_points(surface, grid: int, n_sources: int, rng):
    """Sources and, per source, long and short targets in chart coordinates (u, v)."""
    v_min, v_max = surface.v_range
    margin = V_MARGIN * (v_max - v_min)
    step_u, step_v = 2 * np.pi / grid, (v_max - v_min) / (grid - 1)
    su, sv = (
        rng.uniform(0, 2 * np.pi, n_sources),
        rng.uniform(v_min + margin, v_max - margin, n_sources),
    )
    pairs = []
    for u0, v0 in zip(su, sv, strict=True):
        long_u, long_v = (
            rng.uniform(0, 2 * np.pi, N_LONG),
            rng.uniform(v_min + margin, v_max - margin, N_LONG),
        )
        short_u = u0 + step_u * rng.uniform(-SHORT_STEPS, SHORT_STEPS, N_SHORT)
        short_v = np.clip(
            v0 + step_v * rng.uniform(-SHORT_STEPS, SHORT_STEPS, N_SHORT), v_min, v_max
        )
        pairs.append((u0, v0, {"long": (long_u, long_v), "short": (short_u, short_v)}))
    return pairs


def measure(surface, grid: int, n_sources: int, rng) -> dict:
    mesh, locator = chart_grid_mesh(surface, grid, grid)
    pairs = chart_points(surface, grid, n_sources, rng)
    us = np.concatenate([[u0, *t["long"][0], *t["short"][0]] for u0, _, t in pairs])
    vs = np.concatenate([[v0, *t["long"][1], *t["short"][1]] for _, v0, t in pairs])
    (refined, sites), insert_s = cpu(lambda: insert_sites(mesh, locator.locate(us, vs)))
    table, _ = cpu(lambda: build_geodesic_table(surface))
    exact, exact_setup = cpu(lambda: MeshGeodesics(refined, "exact"))
    heat, heat_setup = cpu(lambda: MeshGeodesics(refined, "heat"))
    import potpourri3d as pp3d

    vector, log_setup = cpu(lambda: pp3d.MeshVectorHeatSolver(refined.vertices, refined.faces))
    flip = pp3d.EdgeFlipGeodesicSolver(refined.vertices, refined.faces)
    out: dict = {"table": {}, "heat": {}, "log": {}, "exact_s": [], "heat_s": [], "log_s": []}
    out.update(flip_s=[], flip=[])
    block = 1 + N_LONG + N_SHORT
    for k, (u0, v0, targets) in enumerate(pairs):
        source = sites[k * block]
        reference, seconds = cpu(lambda s=source: exact.distances(s))
        out["exact_s"].append(seconds)
        heat_d, seconds = cpu(lambda s=source: heat.distances(s))
        out["heat_s"].append(seconds)
        log, seconds = cpu(lambda s=source: vector.compute_log_map(int(s), LOG_MAP_STRATEGY))
        out["log_s"].append(seconds)
        for target in sites[k * block + 1 : k * block + 1 + N_FLIP]:
            path, seconds = cpu(lambda s=source, t=target: flip.find_geodesic_path(s, t))
            out["flip_s"].append(seconds)
            length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
            out["flip"].append(length / reference[target] - 1.0)
        start = k * block + 1
        for name, (tu, tv) in targets.items():
            n = len(tu)
            index = sites[start : start + n]
            start += n
            ref = reference[index]
            keep = ref > 0
            ours = {
                "table": geodesic_distance(table, u0, v0, tu, tv),
                "heat": heat_d[index],
                "log": np.linalg.norm(log[index], axis=1),
            }
            for method, values in ours.items():
                out[method].setdefault(name, []).append(values[keep] / ref[keep] - 1.0)
                out[method].setdefault(f"{name}_ref", []).append(ref[keep])
    for method in ("table", "heat", "log"):
        out[method] = {k: np.concatenate(v) for k, v in out[method].items()}
    out["flip"] = np.array(out["flip"])
    out.update(
        vertices=len(refined.vertices),
        insert_s=insert_s,
        table_s=table.info["seconds"],
        exact_setup=exact_setup,
        heat_setup=heat_setup,
        log_setup=log_setup,
    )
    return out


def summary(errors: np.ndarray) -> str:
    return f"{errors.min():+.2%} / {np.median(np.abs(errors)):.2%} / {errors.max():+.2%}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--grid", type=int, default=160)
    parser.add_argument("--sources", type=int, default=2)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    lines = [
        "# Mesh geodesics against the geodesic tables",
        "",
        f"- command: `python benchmarks/bench_mesh_geodesic.py --grid {args.grid} "
        f"--sources {args.sources}`",
        f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC",
        f"- machine: {_machine()} (shared machine; every time below is CPU seconds of this "
        f"process), numpy {np.__version__}",
        "",
    ]
    cost_rows, error_rows, flip_rows = [], [], []
    for name in ("carrot", "banana", "egg"):
        r = measure(resolve_surface(name), args.grid, args.sources, rng)
        exact_s, heat_s, log_s = (float(np.median(r[k])) for k in ("exact_s", "heat_s", "log_s"))
        cost_rows.append(
            f"| {name} | {r['vertices']} | {r['table_s']:.2f} | {r['exact_setup']:.2f} + "
            f"{exact_s:.2f} | {r['heat_setup']:.2f} + {heat_s * 1e3:.0f} ms | "
            f"{r['log_setup']:.2f} + {log_s:.2f} | "
            f"{r['exact_setup'] + TABLE_SOURCES * exact_s:.0f} | "
            f"{r['heat_setup'] + TABLE_SOURCES * heat_s:.1f} |"
        )
        flip_s = float(np.median(r["flip_s"]))
        flip_rows.append(
            f"| {name} | {len(r['flip'])} | {flip_s * 1e3:.1f} | {summary(r['flip'])} | "
            f"{TABLE_PAIRS * flip_s / 60:.0f} |"
        )
        for pairs in ("long", "short"):
            ref = r["table"][f"{pairs}_ref"] * 1e3
            error_rows.append(
                f"| {name} | {pairs} ({len(ref)}) | {ref.min():.1f} - {ref.max():.1f} | "
                f"{summary(r['table'][pairs])} | {summary(r['heat'][pairs])} | "
                f"{summary(r['log'][pairs])} |"
            )
    lines += [
        "## Cost (CPU seconds)",
        "",
        f"The env's table (build_geodesic_table, default options) beside the mesh solvers on the "
        f"{args.grid} x {args.grid} chart grid with the query points inserted (set-up + one "
        f"source, median of {args.sources}); the last two columns are what a table of "
        f"{TABLE_SOURCES} sources from the mesh would cost.",
        "",
        "| object | mesh vertices | table build | exact MMP set-up + source | heat set-up + source "
        "| log map set-up + source | mesh table, exact | mesh table, heat |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        *cost_rows,
        "",
        "## Accuracy against exact MMP on the same mesh",
        "",
        f"{args.sources} env-like sources per object (u uniform, v uniform on the range less "
        f"{V_MARGIN:.0%} at each end), {N_LONG} env-like targets each (long) and {N_SHORT} "
        f"within {SHORT_STEPS} grid steps (short). Relative error `d / d_MMP - 1`: min / "
        "median of |.| / max. The log map's length is a distance only inside the injectivity "
        "radius: long pairs beyond the cut locus give its large errors.",
        "",
        "| object | pairs | d_MMP range mm | geodesic table | heat method | log map length |",
        "| --- | --- | --- | --- | --- | --- |",
        *error_rows,
        "",
        "## Edge-flip geodesics",
        "",
        f"potpourri3d's `EdgeFlipGeodesicSolver.find_geodesic_path` from each source to its "
        f"first {N_FLIP} long targets: a path that edge flips shorten from the Dijkstra path "
        "until it is locally shortest, which need not be the shortest (the max column). A "
        f"table would need one path per pair of its {TABLE_SOURCES} nodes ({TABLE_PAIRS} "
        "pairs) and still only one of the two sheets.",
        "",
        "| object | paths | CPU ms per path | length / d_MMP - 1: min / median of abs / max "
        "| table of pairs, minutes |",
        "| --- | ---: | ---: | --- | ---: |",
        *flip_rows,
        "",
        f"- load average at end: {load()}",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
