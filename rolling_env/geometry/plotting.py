"""Figures of a fit (like the paper's Fig. 1-2) and an optional interactive Open3D view.

Matplotlib is driven through its object-oriented API with the Agg canvas, so figures are
written headless and the global backend is left alone.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from rolling_env._optional import require, require_open3d
from rolling_env.geometry.fitted_surface import FittedSurface

FloatArray = NDArray[np.float64]


def _section_points(
    surface: FittedSurface, points: FloatArray, v: float
) -> tuple[FloatArray, FloatArray]:
    """Polar coordinates (u, rho) of the cloud points in the slice window around ``v``."""
    t, u, rho = surface.curve.project(points)
    half = 0.5 * surface.skeleton_length / max(len(surface.report.slice_v), 8)
    near = np.abs(t - surface.alpha * v) < half
    return u[near], rho[near]


def _harmonics_near(surface: FittedSurface, v: float) -> int:
    """Harmonics chosen for the slice nearest to ``v`` (0 without a report)."""
    slice_v = np.asarray(surface.report.slice_v)
    if slice_v.size == 0:
        return 0
    return int(surface.report.slice_n[int(np.argmin(np.abs(slice_v - v)))])


def plot_fit(
    surface: FittedSurface,
    points: FloatArray,
    path: str | os.PathLike[str],
    title: str | None = None,
    max_points: int = 6000,
) -> Path:
    """Write a six-panel PNG: cloud + skeleton, slices, three fitted sections, surface, R(u, v).

    :param surface: the fitted surface.
    :param points: the (N, 3) cloud it was fitted to (metres).
    :param path: output file (.png).
    :param title: figure title (default: the report's source).
    :param max_points: cloud points drawn in the 3-D panels.
    :return: the path written.
    """
    require("matplotlib", "plotting a fit")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.projections.polar import PolarAxes

    rng = np.random.default_rng(0)
    shown = points[rng.choice(len(points), min(max_points, len(points)), replace=False)] * 1e3
    v_lo, v_hi = surface.v_range
    v_dense = np.linspace(0.0, np.pi, 200)
    axis = surface.axis_point(v_dense) * 1e3
    u_ring = np.linspace(-np.pi, np.pi, 120)

    fig = Figure(figsize=(16, 9.5), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 9)
    body = surface.sample(48, 48).reshape(-1, 3) * 1e3
    # Frame the 3-D panels on the fitted body, so stray outliers do not shrink the object.
    low, high = body.min(axis=0), body.max(axis=0)
    margin = 0.15 * (high - low).max()
    inside = np.all((shown > low - margin) & (shown < high + margin), axis=1)
    shown = shown[inside]
    fig.suptitle(title or f"rolling_env fit: {surface.report.source}", fontsize=14)

    def equal_3d(ax: Any, data: FloatArray) -> None:  # a 3-D Axes (mpl_toolkits: no stubs)
        centre = 0.5 * (data.max(axis=0) + data.min(axis=0))
        half = 0.5 * np.max(np.ptp(data, axis=0))
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setter(c - half, c + half)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")

    ax = fig.add_subplot(grid[0, 0:3], projection="3d")
    ax.scatter(*shown.T, s=0.5, c="0.55", alpha=0.4, depthshade=False)
    ax.plot(*axis.T, color="crimson", lw=2.5, label="skeleton curve")
    ends = surface.axis_point(np.array([v_lo, v_hi])) * 1e3
    ax.scatter(*ends.T, color="navy", s=25, label="valid v range")
    ax.set_title(f"(a) point cloud and skeleton ({surface.report.skeleton_method})")
    ax.legend(loc="upper left", fontsize=8)
    equal_3d(ax, body)

    ax = fig.add_subplot(grid[0, 3:6], projection="3d")
    ax.scatter(*shown.T, s=0.3, c="0.75", alpha=0.25, depthshade=False)
    colours = ["tab:blue", "tab:orange", "tab:green"]
    chosen = np.linspace(v_lo, v_hi, 5)[1:4]
    for v in np.linspace(v_lo, v_hi, 14):
        ring = surface.point(u_ring, np.full_like(u_ring, v)) * 1e3
        ax.plot(*ring.T, color="crimson", lw=0.8)
    for v, colour in zip(chosen, colours):
        ring = surface.point(u_ring, np.full_like(u_ring, v)) * 1e3
        ax.plot(*ring.T, color=colour, lw=2.5)
    ax.plot(*axis.T, color="k", lw=1)
    ax.set_title("(b) skeleton-guided slices (fitted sections)")
    equal_3d(ax, body)

    for i, (v, colour) in enumerate(zip(chosen, colours)):
        # projection="polar" makes a PolarAxes (set_rlim); matplotlib's stub says Axes
        polar = cast(PolarAxes, fig.add_subplot(grid[1, 6 + i], projection="polar"))
        u, rho = _section_points(surface, points, v)
        polar.scatter(u, rho * 1e3, s=1.5, c="0.4", alpha=0.6)
        polar.plot(u_ring, surface.radius(u_ring, v) * 1e3, color=colour, lw=2)
        n = _harmonics_near(surface, v)
        polar.set_title(f"(d) section v = {v:.2f}\nR(u) in mm, n = {n}", fontsize=9)
        r_max = 1.15 * max(float(np.percentile(rho, 99)) * 1e3 if rho.size else 0.0, 1e-3)
        polar.set_rlim(0, r_max)
        polar.set_rlabel_position(100)
        polar.set_yticks(np.round(np.linspace(0, r_max, 4)[1:3], 1))
        polar.set_xticks(np.radians([0, 90, 180, 270]))
        polar.tick_params(labelsize=7)

    ax = fig.add_subplot(grid[0, 6:9], projection="3d")
    grid_u = np.linspace(-np.pi, np.pi, 64)
    grid_v = np.linspace(v_lo, v_hi, 64)
    mesh = surface.point(grid_u[None, :], grid_v[:, None]) * 1e3
    shade = surface.curvature(grid_u[None, :], grid_v[:, None])
    from matplotlib import cm
    from matplotlib.colors import Normalize

    norm = Normalize(*np.percentile(shade, [2, 98]))
    ax.plot_surface(
        mesh[..., 0],
        mesh[..., 1],
        mesh[..., 2],
        facecolors=cm.viridis(norm(shade)),
        linewidth=0,
        antialiased=False,
        shade=False,
    )
    ax.set_title("(c) fitted surface (colour: section curvature)")
    equal_3d(ax, mesh.reshape(-1, 3))

    ax = fig.add_subplot(grid[1, 0:3])
    image = surface.radius(grid_u[None, :], grid_v[:, None]) * 1e3
    im = ax.imshow(
        image.T, origin="lower", aspect="auto", extent=(v_lo, v_hi, -np.pi, np.pi), cmap="magma"
    )
    fig.colorbar(im, ax=ax, label="R (mm)")
    ax.set_xlabel("v (rad)")
    ax.set_ylabel("u (rad)")
    ax.set_title("(e) radius R(u, v)")

    ax = fig.add_subplot(grid[1, 3:6])
    report = surface.report
    if report.slice_v:
        sv = np.array(report.slice_v)
        rmse = np.array([np.nan if x is None else x for x in report.slice_rel_rmse], dtype=float)
        ax.step(sv, report.slice_n, where="mid", color="tab:blue", label="harmonics n")
        ax.set_ylabel("n", color="tab:blue")
        ax.set_ylim(0, max([*report.slice_n, 8]) + 1)
        twin = ax.twinx()
        twin.plot(sv, rmse * 100, "o-", ms=3, color="tab:red", label="relative RMSE")
        twin.set_ylabel("relative RMSE (%)", color="tab:red")
        ax.axvspan(v_lo, v_hi, color="0.9", zorder=-1)
    ax.set_xlabel("v (rad)")
    ax.set_title("(f) per-slice fit (grey: valid v range)")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def show_open3d(surface: FittedSurface, points: FloatArray) -> bool:
    """Interactive Open3D view of the cloud and the fitted surface mesh.

    :return: False (and no window) where no display is available.
    """
    if os.name != "nt" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    o3d = require_open3d("the interactive view")
    n_u, n_v = 96, 96
    grid = surface.sample(n_u, n_v).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_v - 1), np.arange(n_u), indexing="ij")
    j1 = (j + 1) % n_u
    a, b, c, d = i * n_u + j, i * n_u + j1, (i + 1) * n_u + j, (i + 1) * n_u + j1
    triangles = np.concatenate([np.stack([a, c, d], -1), np.stack([a, d, b], -1)]).reshape(-1, 3)
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(grid), o3d.utility.Vector3iVector(triangles)
    )
    mesh.compute_vertex_normals()
    mesh.paint_uniform_color([0.9, 0.5, 0.2])
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.paint_uniform_color([0.3, 0.3, 0.3])
    o3d.visualization.draw_geometries([cloud, mesh], window_name=surface.report.source)
    return True
