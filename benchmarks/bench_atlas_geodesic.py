"""Benchmark of the whole-surface distances and log map between any two contacts
(rolling_env.geometry.atlas_geodesic).

Usage (from the repository root)::

    python benchmarks/bench_atlas_geodesic.py --out benchmarks/results/atlas_geodesic.md

Per atlas (a sphere, a triaxial ellipsoid, a capsule, a torus: 1-2 cm objects; and the
built-in egg's fitted atlas, about 4 x 6 cm), on a mesh of about ``--vertices`` vertices
(:func:`pair_mesh`): the build (seconds, of which the all-pairs search; table megabytes), the
lookup throughput at B = ``--batch`` random contact pairs (numpy entry points, median of 10
calls), and the errors of the distance between random contacts (inside faces, in every chart):

- against exact smooth geodesics: the sphere's great circles (distance and log-map direction)
  and the capsule's cylinder side unrolled into a plane;
- against exact polyhedral geodesics (MMP, pygeodesic, the [mesh] extra) on a FINE mesh of the
  same atlas (``--fine-spacing``; its vertices are exact surface points, and MMP on it is the
  smooth geodesic to about its deviation): the distance between ``--mmp-sources`` fine vertices
  and every fine vertex, each given as a contact in its own chart, so the table's coarse
  vertices, the interpolation at both ends and the near-goal blend are all in the error;
- the table itself at its own vertices against MMP on its own mesh (the number issue 26 asks
  about, comparable with the earlier site tables).

Errors are reported for pairs farther than ``--far`` metres (relative error is not meaningful
near zero; the near-goal absolute error is reported separately) and away from the cut locus
(where two geodesics tie and the distance has a kink that a table interpolates across: within
``--cut-band`` mean edges of it), and over all far pairs. Times are wall seconds on a shared
machine (load stated).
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

from rolling_env.atlas import capsule_atlas, ellipsoid_atlas, torus_atlas
from rolling_env.geometry.atlas_geodesic import (
    Contacts,
    atlas_distance,
    atlas_log_map,
    build_atlas_geodesics,
    pair_mesh,
)
from rolling_env.geometry.atlas_mesh import atlas_mesh, mesh_deviation
from rolling_env.kinematics.exact import contact_geometry

MM = 1e-3
R_SPHERE = 6 * MM
CAPSULE = (5 * MM, 10 * MM)
ELLIPSOID = (4 * MM, 5 * MM, 8 * MM)
TORUS = (8 * MM, 3 * MM)


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def _geometry(atlas, chart, a, b):
    point, frame, shape = np.empty((len(a), 3)), np.empty((len(a), 3, 3)), np.empty((len(a), 3))
    for k in np.unique(chart):
        mine = chart == k
        g = contact_geometry(atlas.charts[k], a[mine], b[mine])
        point[mine], frame[mine], shape[mine] = g.point, g.frame, g.shape
    return Contacts(chart, a, b, point, frame=frame, shape=shape)


def _contacts(atlas, n, rng):
    """``n`` random contacts per chart (trusted region), as Contacts with frame and shape."""
    charts, a, b = [], [], []
    for k, chart in enumerate(atlas.charts):
        if hasattr(chart, "trusted"):
            a.append(rng.uniform(-math.pi, math.pi, n))
            b.append(rng.uniform(*chart.trusted, n))
        else:
            rho, phi = np.tan(rng.uniform(0, chart.max_angle, n)), rng.uniform(0, 2 * math.pi, n)
            a.append(rho * np.cos(phi))
            b.append(rho * np.sin(phi))
        charts.append(np.full(n, k))
    chart, a, b = (np.concatenate(x) for x in (charts, a, b))
    order = rng.permutation(len(a))
    return _geometry(atlas, chart[order], a[order], b[order])


def _vertex_contacts(atlas, result, index):
    return _geometry(atlas, result.chart[index], result.a[index], result.b[index])


def _stats(rel):
    return (
        f"{100 * np.median(np.abs(rel)):.3f} % / {100 * np.percentile(np.abs(rel), 99):.3f} % / "
        f"{100 * np.abs(rel).max():.3f} %"
    )


def _throughput(atlas, geo, batch, rng):
    p, q = _contacts(atlas, batch, rng), _contacts(atlas, batch, rng)
    timings = {}
    for name, call in (
        ("distance", lambda: atlas_distance(geo, p, q)),
        ("log map", lambda: atlas_log_map(geo, p, q)),
    ):
        call()
        seconds = []
        for _ in range(10):
            start = time.perf_counter()
            call()
            seconds.append(time.perf_counter() - start)
        timings[name] = float(np.median(seconds)) * batch / len(np.asarray(p.a))
    return timings


def _exact_row(name, atlas, geo, rng, far, band):
    """Errors against the smooth surface's exact geodesics (sphere, capsule's cylinder side)."""
    edge = geo.info["mean_edge"]
    if name == "sphere":
        p, q = _contacts(atlas, 4000, rng), _contacts(atlas, 4000, rng)
        pp, qp = np.asarray(p.point), np.asarray(q.point)
        exact = R_SPHERE * np.arccos(np.clip(np.sum(pp * qp, 1) / R_SPHERE**2, -1, 1))
        chord = qp - pp
        frame = np.asarray(p.frame)
        ex, ey = np.sum(chord * frame[:, 0], 1), np.sum(chord * frame[:, 1], 1)
        cut = math.pi * R_SPHERE - exact  # distance from the cut locus (the antipode)
        aim = exact < 0.9 * math.pi * R_SPHERE  # directions: all nearly shortest beyond
        what = "great circle, random contact pairs in all 3 charts"
    else:
        r, length = CAPSULE
        top = length / r
        n = 8000
        u1, u2 = rng.uniform(-math.pi, math.pi, (2, n))
        v1, v2 = rng.uniform(0.1, 0.9, (2, n)) * top
        chart = np.zeros(n, np.int64)
        p, q = _geometry(atlas, chart, u1, v1), _geometry(atlas, chart, u2, v2)
        du = _wrap(u2 - u1)
        ex, ey = r * du, r * (v2 - v1)
        exact = np.hypot(ex, ey)
        cut = r * (math.pi - np.abs(du))  # from the line du = pi (both ways round tie)
        aim = np.abs(du) < 0.85 * math.pi
        what = "unrolled cylinder, both contacts on the cylinder side"
    log = atlas_log_map(geo, p, q)
    dist = log[:, 2]
    rel = (dist - exact) / np.maximum(exact, 1e-12)
    angle = np.degrees(np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(ey, ex))))
    keep = (exact > far) & (cut > band * edge)
    aim &= exact > far
    near = exact < 2 * geo.near_radius
    return {
        "object": name,
        "reference": what,
        "pairs": len(dist),
        f"rel median / p99 / max (d > {far / MM:g} mm, off cut)": _stats(rel[keep]),
        "rel max, all far pairs": f"{100 * np.abs(rel[exact > far]).max():.3f} %",
        "near-goal abs max mm": f"{np.abs(dist - exact)[near].max() / MM:.5f}",
        "direction median / p99 / max deg (away from the cut)": (
            f"{np.median(angle[aim]):.3f} / {np.percentile(angle[aim], 99):.3f} / "
            f"{angle[aim].max():.3f}"
        ),
    }


def _mmp_rows(name, atlas, result, geo, fine_spacing, sources, rng, far):
    """Pair distances at fine-mesh vertices vs MMP on the fine mesh, and the table at its own
    vertices vs MMP on its own mesh; None without pygeodesic."""
    try:
        from pygeodesic import geodesic
    except ImportError:
        return None
    fine = atlas_mesh(atlas, fine_spacing)
    solver = geodesic.PyGeodesicAlgorithmExact(fine.mesh.vertices, fine.mesh.faces)
    errors, seconds = [], []
    targets = np.arange(len(fine.mesh.vertices))
    q = _vertex_contacts(atlas, fine, targets)
    for s in rng.choice(len(fine.mesh.vertices), sources, replace=False):
        start = time.perf_counter()
        exact, _ = solver.geodesicDistances(np.array([s]), None)
        seconds.append(time.perf_counter() - start)
        p = _vertex_contacts(atlas, fine, np.full(len(targets), s))
        d = atlas_distance(geo, p, q)
        keep = exact > far
        errors.append(d[keep] / exact[keep] - 1)
    e = np.concatenate(errors)
    coarse = geodesic.PyGeodesicAlgorithmExact(result.mesh.vertices, result.mesh.faces)
    table = []
    for s in rng.choice(len(result.mesh.vertices), sources, replace=False):
        exact, _ = coarse.geodesicDistances(np.array([s]), None)
        keep = exact > far
        table.append(geo.distances[s][keep] / exact[keep] - 1)
    t = np.concatenate(table)
    return {
        "object": name,
        "fine mesh vertices (deviation um)": (
            f"{len(fine.mesh.vertices)} ({mesh_deviation(fine, atlas) * 1e6:.2f})"
        ),
        "pairs": len(e),
        "pair distance rel min / median / p99 / max": (
            f"{100 * e.min():+.3f} % / {100 * np.median(e):+.3f} % / "
            f"{100 * np.percentile(e, 99):+.3f} % / {100 * e.max():+.3f} %"
        ),
        "table at its vertices rel min / median / max": (
            f"{100 * t.min():+.3f} % / {100 * np.median(t):+.3f} % / {100 * t.max():+.3f} %"
        ),
        "MMP s per source": f"{np.median(seconds):.1f}",
    }


def _fitted_egg():
    """The built-in egg's fitted tube and caps as an atlas (as in the tests)."""
    from rolling_env.atlas import Atlas, TubeChart
    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.objects import builtin_object

    fit = fit_atlas_charts(builtin_object("egg", n_points=20_000).points, source="egg")
    radius = min(cap.stop_radius for cap in fit.caps)
    charts = [TubeChart(fit.tube, name="tube"), *(cap.chart for cap in fit.caps)]
    return Atlas(charts, 0.1 * radius, 0.03 * radius, tolerance=0.5 * MM)


def _table(rows):
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + " --- |" * len(keys)]
    lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--fine-spacing", type=float, default=0.2e-3, help="metres")
    parser.add_argument("--mmp-sources", type=int, default=3)
    parser.add_argument("--far", type=float, default=3e-3, help="metres")
    parser.add_argument("--cut-band", type=float, default=2.0, help="mean edges")
    parser.add_argument("--objects", nargs="+", default=None)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    machine = _machine()
    started = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    rng = np.random.default_rng(0)
    build_rows, exact_rows, mmp_rows = [], [], []
    objects = {
        "sphere": lambda: ellipsoid_atlas((R_SPHERE,) * 3),
        "ellipsoid": lambda: ellipsoid_atlas(ELLIPSOID),
        "capsule": lambda: capsule_atlas(*CAPSULE),
        "torus": lambda: torus_atlas(*TORUS),
        "egg (fitted)": _fitted_egg,
    }
    warm = ellipsoid_atlas((R_SPHERE,) * 3)  # compile the kernels outside the timings
    warm_geo = build_atlas_geodesics(warm, pair_mesh(warm, 100))
    _throughput(warm, warm_geo, 8, rng)
    for name, make in objects.items():
        if args.objects and name.split()[0] not in args.objects:
            continue
        atlas = make()
        start = time.perf_counter()
        result = pair_mesh(atlas, args.vertices)
        mesh_seconds = time.perf_counter() - start
        geo = build_atlas_geodesics(atlas, result)
        timings = _throughput(atlas, geo, args.batch, rng)
        build_rows.append({
            "object": name,
            "vertices": len(result.mesh.vertices),
            "mean edge mm": f"{geo.info['mean_edge'] / MM:.3f}",
            "mesh s": f"{mesh_seconds:.1f}",
            "build s (all pairs)": (
                f"{geo.info['seconds']:.1f} ({geo.info['dijkstra_seconds']:.1f})"
            ),
            "tables MB": f"{geo.info['megabytes']:.1f}",
            f"distance, B={args.batch}": f"{timings['distance'] * 1e3:.2f} ms",
            f"log map, B={args.batch}": f"{timings['log map'] * 1e3:.2f} ms",
        })  # fmt: skip
        print(build_rows[-1], flush=True)
        if name in ("sphere", "capsule"):
            exact_rows.append(_exact_row(name, atlas, geo, rng, args.far, args.cut_band))
            print(exact_rows[-1], flush=True)
        if args.mmp_sources > 0 and name != "sphere":
            spacing = args.fine_spacing * (4.0 if name.startswith("egg") else 1.0)
            row = _mmp_rows(name, atlas, result, geo, spacing, args.mmp_sources, rng, args.far)
            if row is not None:
                mmp_rows.append(row)
                print(row, flush=True)
    command = (
        f"python benchmarks/bench_atlas_geodesic.py --vertices {args.vertices} --batch "
        f"{args.batch} --fine-spacing {args.fine_spacing} --mmp-sources {args.mmp_sources} "
        f"--far {args.far} --cut-band {args.cut_band}"
    )
    text = "\n".join([
        "# Whole-surface geodesics between any two contacts on an atlas mesh",
        "",
        f"- command: `{command}`",
        f"- date: {started}",
        f"- machine: {machine}",
        "- method: rolling_env/geometry/atlas_geodesic.py (all-pairs tables on a mesh of "
        "about the given vertex count: 5-ring stencil Dijkstra with predecessor shortcuts, "
        "normal-section arcs; squared distances interpolated at both ends with the corners' "
        "spread removed; the chord's normal-section arc near the goal; numba kernels)",
        "",
        "## Build and lookup (wall seconds; lookups through the validated numpy entries)",
        "",
        _table(build_rows),
        "",
        "## Against exact geodesics of the smooth surface",
        "",
        f"Relative distance error between random contacts (inside faces, any chart) for pairs "
        f"farther than {args.far / MM:g} mm and more than {args.cut_band:g} mean edges from the "
        "cut locus (sphere: the antipode; cylinder: |du| = pi), and over all far pairs; the "
        "log map's direction error away from the cut locus, where both ways round are nearly "
        "shortest (sphere: d < 0.9 pi R; cylinder: |du| < 0.85 pi).",
        "",
        _table(exact_rows) if exact_rows else "(not run)",
        "",
        "## Against exact polyhedral geodesics (MMP)",
        "",
        "Pair distances from the tables at the vertices of a fine mesh of the same atlas, each "
        "vertex a contact in its own chart, against MMP on that fine mesh (pairs farther than "
        f"{args.far / MM:g} mm, cut locus included); and the table's own vertex values against "
        "MMP on the table's mesh. The egg's fine mesh is 4x coarser (its MMP is slow).",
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
