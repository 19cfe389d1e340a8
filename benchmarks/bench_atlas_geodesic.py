"""Benchmark of the whole-surface distances and log map (rolling_env.geometry.atlas_geodesic).

Usage (from the repository root)::

    python benchmarks/bench_atlas_geodesic.py --out benchmarks/results/atlas_geodesic.md

Per analytic atlas (a sphere, a triaxial ellipsoid, a capsule; 1-2 cm objects), at the
``--spacing`` that gives about 20k vertices: the mesh (atlas_mesh: vertices, Euler
characteristic, deviation from the surface, seconds), the table's build (``--sites`` goal sites;
seconds, of which Dijkstra), the lookup throughput at B = ``--batch`` contacts (distance and log
map kernels, median of 20 calls), and the errors:

- against exact smooth geodesics at random contacts in every chart: the sphere's great circles
  (distance and log-map direction) and the capsule's cylinder side unrolled into a plane;
- against exact polyhedral geodesics (MMP, pygeodesic, the [mesh] extra) on the same mesh from
  ``--mmp-sources`` sites, at every vertex farther than 2 mm (the table's own vertex values).

Times are wall seconds on a shared machine (load stated); they include numpy work around the
compiled parts.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import time
from pathlib import Path

import numpy as np
from bench_geometry import _machine  # benchmarks/ is the script's folder

from rolling_env.atlas import capsule_atlas, ellipsoid_atlas
from rolling_env.geometry.atlas_geodesic import (
    atlas_distances_kernel,
    atlas_logs_kernel,
    build_atlas_geodesics,
)
from rolling_env.geometry.atlas_mesh import atlas_mesh, euler_characteristic, mesh_deviation
from rolling_env.kinematics.exact import contact_geometry

MM = 1e-3
R_SPHERE = 6 * MM
CAPSULE = (5 * MM, 10 * MM)
ELLIPSOID = (4 * MM, 5 * MM, 8 * MM)


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def _contacts(atlas, n, rng):
    """``n`` random contacts per chart: chart, a, b, point, frame, shape."""
    rows = []
    for k, chart in enumerate(atlas.charts):
        if hasattr(chart, "trusted"):
            a, b = rng.uniform(-math.pi, math.pi, n), rng.uniform(*chart.trusted, n)
        else:
            rho, phi = np.tan(rng.uniform(0, chart.max_angle, n)), rng.uniform(0, 2 * math.pi, n)
            a, b = rho * np.cos(phi), rho * np.sin(phi)
        g = contact_geometry(chart, a, b)
        rows.append((np.full(n, k), a, b, g.point, g.frame, g.shape))
    return tuple(np.concatenate([r[i] for r in rows]) for i in range(6))


def _query(geo, site, chart, a, b, point, frame, shape):
    dist = np.empty(len(site))
    log = np.empty((len(site), 3))
    arrays = geo.arrays()
    args = (site, chart, a, b, point)
    atlas_distances_kernel(*args, np.ascontiguousarray(frame[:, 2]), dist, *arrays)
    atlas_logs_kernel(*args, frame, shape, log, *arrays)
    return dist, log


def _throughput(geo, batch, rng, atlas):
    chart, a, b, point, frame, shape = _contacts(atlas, batch // len(atlas.charts) + 1, rng)
    chart, a, b, point, frame, shape = (x[:batch] for x in (chart, a, b, point, frame, shape))
    site = rng.integers(0, len(geo.sites), batch)
    normal = np.ascontiguousarray(frame[:, 2])
    dist, log = np.empty(batch), np.empty((batch, 3))
    arrays = geo.arrays()
    timings = {}
    query = (site, chart, a, b, point)
    for name, call in (
        ("distance", lambda: atlas_distances_kernel(*query, normal, dist, *arrays)),
        ("log map", lambda: atlas_logs_kernel(*query, frame, shape, log, *arrays)),
    ):
        call()
        seconds = []
        for _ in range(20):
            start = time.perf_counter()
            call()
            seconds.append(time.perf_counter() - start)
        timings[name] = float(np.median(seconds))
    return timings


def _exact_errors(name, atlas, geo, rng):
    """Rows of errors against the smooth surface's exact geodesics (sphere, cylinder side)."""
    if name == "sphere":
        chart, a, b, point, frame, shape = _contacts(atlas, 4000, rng)
        site = rng.integers(0, len(geo.sites), len(chart))
        goal = geo.site_points[site]
        exact = R_SPHERE * np.arccos(np.clip(np.sum(point * goal, 1) / R_SPHERE**2, -1, 1))
        chord = goal - point
        ex, ey = np.sum(chord * frame[:, 0], 1), np.sum(chord * frame[:, 1], 1)
        keep = exact < 0.9 * math.pi * R_SPHERE
        what = "great circle, random contacts in all 3 charts"
    else:
        r, length = CAPSULE
        top = length / r
        sites = np.flatnonzero(
            (geo.site_chart == 0) & (geo.site_b > 0.1 * top) & (geo.site_b < 0.9 * top)
        )
        site = rng.choice(sites, 8000)
        a = rng.uniform(-math.pi, math.pi, len(site))
        b = rng.uniform(0.1, 0.9, len(site)) * top
        chart = np.zeros(len(site), np.int64)
        g = contact_geometry(atlas.charts[0], a, b)
        point, frame, shape = g.point, g.frame, g.shape
        du = _wrap(geo.site_a[site] - a)
        ex, ey = r * du, r * (geo.site_b[site] - b)
        exact = np.hypot(ex, ey)
        keep = np.abs(du) < 0.85 * math.pi
        what = "unrolled cylinder, contacts and sites on the cylinder side"
    dist, log = _query(geo, site, chart, a, b, point, frame, shape)
    rel = np.abs(dist - exact) / np.maximum(exact, 1e-12)
    angle = np.degrees(np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(ey, ex))))
    near = exact < 2 * geo.near_radius
    return {
        "object": name,
        "reference": what,
        "pairs": len(site),
        "abs max mm": f"{np.abs(dist - exact).max() / MM:.4f}",
        "rel median": f"{100 * np.median(rel):.3f} %",
        "rel p99 (d > 5 mm)": f"{100 * np.percentile(rel[exact > 5 * MM], 99):.3f} %",
        "near-goal abs max mm": f"{np.abs(dist - exact)[near].max() / MM:.5f}"
        if near.any()
        else "-",
        "direction median / p99 / max deg": (
            f"{np.median(angle[keep]):.3f} / {np.percentile(angle[keep], 99):.3f} / "
            f"{angle[keep].max():.3f}"
        ),
    }


def _mmp_errors(name, result, geo, sources):
    try:
        from pygeodesic import geodesic
    except ImportError:
        return None
    solver = geodesic.PyGeodesicAlgorithmExact(result.mesh.vertices, result.mesh.faces)
    errors, seconds = [], []
    for k in range(sources):
        start = time.perf_counter()
        exact, _ = solver.geodesicDistances(np.array([geo.sites[k]]), None)
        seconds.append(time.perf_counter() - start)
        far = exact > 2 * MM
        errors.append(geo.distances[k][far] / exact[far] - 1)
    e = np.concatenate(errors)
    return {
        "object": name,
        "sources": sources,
        "vertices compared": len(e),
        "rel min / median / p99 / max": (
            f"{100 * e.min():+.3f} % / {100 * np.median(e):+.3f} % / "
            f"{100 * np.percentile(e, 99):+.3f} % / {100 * e.max():+.3f} %"
        ),
        "MMP seconds per source": f"{np.median(seconds):.1f}",
    }


def _table(rows):
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + " --- |" * len(keys)]
    lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacing", type=float, default=0.185e-3, help="metres (~20k vertices)")
    parser.add_argument("--sites", type=int, default=256)
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--mmp-sources", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    machine = _machine()
    started = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    rng = np.random.default_rng(0)
    build_rows, exact_rows, mmp_rows = [], [], []
    objects = {
        "sphere": ellipsoid_atlas((R_SPHERE,) * 3),
        "ellipsoid": ellipsoid_atlas(ELLIPSOID),
        "capsule": capsule_atlas(*CAPSULE),
    }
    for name, atlas in objects.items():
        start = time.perf_counter()
        result = atlas_mesh(atlas, args.spacing)
        mesh_seconds = time.perf_counter() - start
        geo = build_atlas_geodesics(atlas, result, args.sites)
        timings = _throughput(geo, args.batch, rng, atlas)
        build_rows.append({
            "object": name,
            "vertices": len(result.mesh.vertices),
            "Euler": euler_characteristic(result.mesh),
            "deviation um": f"{mesh_deviation(result, atlas) * 1e6:.2f}",
            "mesh s": f"{mesh_seconds:.1f}",
            "table s (Dijkstra)": f"{geo.info['seconds']:.1f} ({geo.info['dijkstra_seconds']:.1f})",
            "table MB": f"{geo.distances.nbytes / 2**20:.1f}",
            f"distance, B={args.batch}": f"{timings['distance'] * 1e3:.2f} ms",
            f"log map, B={args.batch}": f"{timings['log map'] * 1e3:.2f} ms",
        })  # fmt: skip
        print(build_rows[-1], flush=True)
        if name in ("sphere", "capsule"):
            exact_rows.append(_exact_errors(name, atlas, geo, rng))
            print(exact_rows[-1], flush=True)
        if args.mmp_sources > 0 and name in ("ellipsoid", "capsule"):
            row = _mmp_errors(name, result, geo, args.mmp_sources)
            if row is not None:
                mmp_rows.append(row)
                print(row, flush=True)
    text = "\n".join([
        "# Whole-surface geodesics on an atlas mesh",
        "",
        f"- command: `python benchmarks/bench_atlas_geodesic.py --spacing {args.spacing} "
        f"--sites {args.sites} --batch {args.batch} --mmp-sources {args.mmp_sources}`",
        f"- date: {started}",
        f"- machine: {machine}",
        "- method: rolling_env/geometry/atlas_geodesic.py (5-ring stencil Dijkstra on the "
        "closed mesh of atlas_mesh, normal-section edge arcs; lookups as numba kernels)",
        "",
        "## Build and lookup (wall seconds)",
        "",
        _table(build_rows),
        "",
        "## Against exact geodesics of the smooth surface",
        "",
        "Distance error `|d - d_exact|` (relative: divided by d_exact) and the log map's direction "
        "error; directions leave out pairs near the cut locus (sphere: beyond 0.9 pi R; cylinder: "
        "|du| > 0.85 pi), where both ways round are nearly shortest.",
        "",
        _table(exact_rows),
        "",
        "## Against exact polyhedral geodesics (MMP) on the same mesh",
        "",
        "The table's vertex values `d / d_MMP - 1` at every vertex farther than 2 mm from the "
        "source (the mesh lies within the deviation above of the surface, so MMP on it is the "
        "smooth geodesic to about that).",
        "",
        _table(mmp_rows) if mmp_rows else "(pygeodesic not installed)",
        "",
        "- load average at end: " + " ".join(f"{x:.2f}" for x in os.getloadavg()),
        "",
    ])  # fmt: skip
    if args.out:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
