"""Reproduce the paper's Section IV simulations (Figs. 4-7) on the built-in objects.

Run ``python -m rolling_env.simulate`` (or the ``rolling-env-simulate`` console script). For
each of carrot, banana and egg it integrates the corrected kinematics (Eq. 11-12) from the
paper's initial state ``u_g = [0.1, pi/2]``, ``u_s = [0.1, 0.1]``, ``psi = pi/2`` for 10 s with
the paper's ODE45 equivalent (RK45, ``atol = 1e-5``, ``rtol = 1e-3``), without and with slip
(two slip directions on the banana, as in the paper), writes PNG figures in the spirit of
Figs. 4-7 and a report (``report.md``, ``report.json``) with, for each run: whether a
singularity or the end of the surface was met, the final state, and the total variation of
``R_g`` along the trajectory.

Scaling. The paper gives ``R_s = 0.1`` in normalised units without stating the unit. The
built-in objects are in metres, so lengths are normalised by the skeleton length ``L_s``:
``R_s = 0.1 L_s`` (carrot 17 mm, banana 19 mm, egg 6 mm) and slip velocities are given in
``L_s / s``. Angular velocities are in rad/s (time is not scaled). ``--sphere-radius`` sets
``R_s`` in metres instead.

Inputs. The paper does not print its inputs; the constant inputs used here are listed in
:data:`EXPERIMENTS` and in the report.

Smoothness of ``R_g``. The paper's Fig. 7b shows fluctuations that come from evaluating
per-slice fits. Our surface is C^2 in ``v``; the report compares the total variation of
``R_g`` along each trajectory with that of the same fit evaluated per slice (coefficients of
the nearest slice, piecewise constant in ``v``), which emulates the paper's model.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.kinematics import Trajectory, get_model, integrate_adaptive, singularity_margin
from rolling_env.kinematics.models import RollingModel
from rolling_env.surfaces import EmbeddedSurfaceLike, FourierSurface

FloatArray = NDArray[np.float64]

INITIAL_STATE = np.array([0.1, np.pi / 2, 0.1, 0.1, np.pi / 2])
"""The paper's initial state ``[u_g, v_g, u_s, v_s, psi]``."""

SPHERE_RADIUS_NORMALISED = 0.1
"""The paper's ``R_s``, in units of the skeleton length ``L_s``."""


@dataclass(frozen=True)
class Run:
    """One simulation: constant ``omega`` (rad/s) and ``slip`` (``L_s / s``, or None)."""

    label: str
    omega: tuple[float, float, float]
    slip: tuple[float, float] | None = None


EXPERIMENTS: dict[str, tuple[Run, ...]] = {
    # around the carrot and towards its thick end (v decreasing)
    "carrot": (
        Run("C-NS", (-0.2, -1.0, 0.3)),
        Run("C-S", (-0.2, -1.0, 0.3), (-0.01, 0.01)),
    ),
    # slip across the skeleton (S1) and along it (S2), as the paper varies the direction
    "banana": (
        Run("B-NS", (0.05, -0.6, 0.2)),
        Run("B-S1", (0.05, -0.6, 0.2), (-0.01, 0.0)),
        Run("B-S2", (0.05, -0.6, 0.2), (0.0, -0.02)),
    ),
    # from the middle towards one end; slip in both directions
    "egg": (
        Run("E-NS", (0.15, -1.0, 0.2)),
        Run("E-S", (0.15, -1.0, 0.2), (-0.01, -0.01)),
    ),
}


@dataclass
class RunResult:
    """A finished run with its diagnostics."""

    obj: str
    run: Run
    sphere_radius: float
    trajectory: Trajectory
    radius: FloatArray
    radius_per_slice: FloatArray
    min_curvature_margin: float
    min_cos_us: float
    model: str = "paper"

    @property
    def total_variation(self) -> float:
        return float(np.sum(np.abs(np.diff(self.radius))))

    @property
    def total_variation_per_slice(self) -> float:
        return float(np.sum(np.abs(np.diff(self.radius_per_slice))))

    def summary(self) -> dict[str, Any]:
        final = self.trajectory.states[-1]
        return {
            "object": self.obj,
            "run": self.run.label,
            "model": self.model,
            "omega_rad_s": list(self.run.omega),
            "slip_m_s": None if self.run.slip is None else [float(x) for x in self.slip_si],
            "sphere_radius_m": self.sphere_radius,
            "t_end_s": float(self.trajectory.t[-1]),
            "event": self.trajectory.event,
            "singularity_met": self.trajectory.event in ("curvature_singularity", "sphere_pole"),
            "min_curvature_margin": self.min_curvature_margin,
            "min_abs_cos_us": self.min_cos_us,
            "final_state": [float(x) for x in final],
            "total_variation_R_g_m": self.total_variation,
            "total_variation_R_g_per_slice_m": self.total_variation_per_slice,
            "net_change_R_g_m": float(self.radius[-1] - self.radius[0]),
            "n_rhs": self.trajectory.n_rhs,
        }

    @property
    def slip_si(self) -> FloatArray:
        length = self.sphere_radius / SPHERE_RADIUS_NORMALISED
        return np.asarray(self.run.slip, dtype=np.float64) * length


def per_slice_radius(surface: FourierSurface, u: FloatArray, v: FloatArray) -> FloatArray:
    """``R(u, v)`` with the coefficients of the nearest slice (break point) of the fit."""
    breaks = np.asarray(surface.breaks)
    nearest = breaks[np.argmin(np.abs(v[:, None] - breaks[None, :]), axis=1)]
    coef = surface.fourier_coefficients(nearest)
    n = surface.n_harmonics
    orders = np.arange(1, n + 1)
    phase = u[:, None] * orders
    return coef[:, 0] + np.sum(
        coef[:, 1 : 1 + n] * np.sin(phase) + coef[:, 1 + n :] * np.cos(phase), axis=1
    )


def simulate_run(
    obj: str,
    surface: FourierSurface,
    run: Run,
    sphere_radius: float,
    t_final: float = 10.0,
    rtol: float = 1e-3,
    atol: float = 1e-5,
    n_samples: int = 2001,
    orientation: bool = False,
    model: str | RollingModel = "paper",
) -> RunResult:
    """Integrate one run and compute its diagnostics.

    :param orientation: integrate the quaternion pose (no sphere-chart pole) instead of the
        paper's chart state.
    :param model: ``"paper"`` (the paper's local model: its Sec. IV figures) or ``"exact"``
        (rolling on the fitted 3-D surface); the singularity margin is the model's.
    """
    length = sphere_radius / SPHERE_RADIUS_NORMALISED
    slip = None if run.slip is None else np.asarray(run.slip) * length
    trajectory = integrate_adaptive(
        INITIAL_STATE,
        surface,
        sphere_radius,
        t_final,
        np.asarray(run.omega, dtype=np.float64),
        slip,
        rtol=rtol,
        atol=atol,
        t_eval=np.linspace(0.0, t_final, n_samples),
        orientation=orientation,
        model=model,
    )
    states = trajectory.states
    margin = singularity_margin(states, surface, sphere_radius, model)
    return RunResult(
        obj=obj,
        run=run,
        sphere_radius=sphere_radius,
        trajectory=trajectory,
        radius=np.asarray(surface.radius(states[:, 0], states[:, 1])),
        radius_per_slice=per_slice_radius(surface, states[:, 0], states[:, 1]),
        min_curvature_margin=float(np.min(margin.curvature)),
        min_cos_us=float(np.min(np.abs(margin.chart))),
        model=get_model(model).name,
    )


@dataclass(frozen=True)
class OverlayRun:
    """A pure-rolling input ``omega(t)`` (rad/s) for the paper-vs-exact overlay.

    :param omega: ``t -> (w_x, w_y, w_z)`` (rad/s); :param formula: the same, as text.
    """

    label: str
    formula: str
    omega: Callable[[float], FloatArray]


OVERLAY_RUNS: dict[str, OverlayRun] = {
    # mostly round the section (w_y) while drifting along the skeleton (w_x) and spinning
    "banana": OverlayRun(
        "B-TV",
        "(0.6 sin 0.4t, -1.2, 0.3 cos 0.3t)",
        lambda t: np.array([0.6 * np.sin(0.4 * t), -1.2, 0.3 * np.cos(0.3 * t)]),
    ),
    "egg": OverlayRun(
        "E-TV",
        "(0.5 sin 0.5t, -1.0, 0.2 + 0.2 sin 0.7t)",
        lambda t: np.array([0.5 * np.sin(0.5 * t), -1.0, 0.2 + 0.2 * np.sin(0.7 * t)]),
    ),
}
"""The inputs of the overlay figure (time-varying, pure rolling, from :data:`INITIAL_STATE`)."""

OVERLAY_SPHERE_RADIUS = 0.01
"""``R_s`` of the overlay (metres): the fingertip size of the envs and of issue 11's table."""


@dataclass
class ModelComparison:
    """The same input integrated with the paper model and the exact model.

    :ivar t: (N,) common sample times (s), up to the earlier end of the two runs.
    :ivar contact_paper: (N, 3) the paper model's contact ``X(u_g, v_g)`` on the fitted
        surface (its chart trajectory mapped onto X), metres.
    :ivar contact_exact: (N, 3) the exact model's contact on X, metres.
    :ivar events: the terminal events of the two runs (paper, exact), None if none.
    :ivar v_visited: ``(min, max)`` of ``v_g`` over both runs (rad).
    """

    obj: str
    run: OverlayRun
    sphere_radius: float
    t: FloatArray
    contact_paper: FloatArray
    contact_exact: FloatArray
    events: tuple[str | None, str | None]
    v_visited: tuple[float, float]

    @property
    def difference(self) -> FloatArray:
        """(N,) distance in space between the two contact points on X (metres): the
        paper model's error in the contact position."""
        return np.asarray(np.linalg.norm(self.contact_paper - self.contact_exact, axis=1))

    def summary(self) -> dict[str, Any]:
        diff = self.difference
        return {
            "object": self.obj,
            "run": self.run.label,
            "omega_rad_s": self.run.formula,
            "sphere_radius_m": self.sphere_radius,
            "t_end_s": float(self.t[-1]),
            "events": list(self.events),
            "max_difference_1s_m": float(np.max(diff[self.t <= 1.0 + 1e-12])),
            "max_difference_m": float(np.max(diff)),
            "final_difference_m": float(diff[-1]),
        }


def compare_models(
    obj: str,
    surface: FourierSurface,
    run: OverlayRun,
    sphere_radius: float = OVERLAY_SPHERE_RADIUS,
    t_final: float = 10.0,
    n_samples: int = 1001,
    rtol: float = 1e-9,
    atol: float = 1e-11,
) -> ModelComparison:
    """Integrate ``run.omega(t)`` with both models from :data:`INITIAL_STATE`, as quaternion
    poses (no chart pole) and at tight tolerances, so that the difference is the models',
    not the integrator's. The contact of each is ``surface.point(u_g, v_g)``."""
    t_eval = np.linspace(0.0, t_final, n_samples)
    runs = [
        integrate_adaptive(
            INITIAL_STATE,
            surface,
            sphere_radius,
            t_final,
            run.omega,
            rtol=rtol,
            atol=atol,
            t_eval=t_eval,
            orientation=True,
            model=model,
        )
        for model in ("paper", "exact")
    ]
    n = min(trajectory.t.size for trajectory in runs)
    paper, exact_run = (
        np.asarray(surface.point(tr.states[:n, 0], tr.states[:n, 1])) for tr in runs
    )
    v_all = np.concatenate([tr.states[:n, 1] for tr in runs])
    return ModelComparison(
        obj, run, sphere_radius, runs[0].t[:n], paper, exact_run,
        (runs[0].event, runs[1].event), (float(v_all.min()), float(v_all.max())),
    )  # fmt: skip


# ------------------------------------------------------------------------------ figures


def _surface_mesh(
    surface: EmbeddedSurfaceLike,
    n_u: int = 48,
    n_v: int = 64,
    v_window: tuple[float, float] | None = None,
) -> tuple[FloatArray, ...]:
    u = np.linspace(-np.pi, np.pi, n_u)
    v_min, v_max = surface.v_range
    if v_window is not None:  # only the part of the surface near a path
        v_min, v_max = max(v_min, v_window[0]), min(v_max, v_window[1])
    v = np.linspace(v_min, v_max, n_v)
    uu, vv = np.meshgrid(u, v)
    points = surface.point(uu, vv)
    return points[..., 0], points[..., 1], points[..., 2]


def _set_equal_3d(ax: Any, points: FloatArray) -> None:
    centre = 0.5 * (points.max(axis=0) + points.min(axis=0))
    half = 0.5 * np.max(points.max(axis=0) - points.min(axis=0))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def plot_object(
    obj: str,
    surface: EmbeddedSurfaceLike,
    results: Sequence[RunResult],
    path: Path,
    dpi: int = 110,
) -> None:
    """Figs. 4-6: contact path on the object and the sphere centre path, one panel per run."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5.0 * len(results), 5.0))
    x, y, z = _surface_mesh(surface)
    for k, result in enumerate(results):
        ax = fig.add_subplot(1, len(results), k + 1, projection="3d")
        ax.plot_surface(x, y, z, color="tan", alpha=0.35, linewidth=0, antialiased=True)
        states = result.trajectory.states
        contact = surface.point(states[:, 0], states[:, 1])
        centre = contact + result.sphere_radius * surface.normal(states[:, 0], states[:, 1])
        ax.plot(*contact.T, color="crimson", lw=2.0, label="contact path")
        ax.plot(*centre.T, color="navy", lw=1.2, label="sphere centre")
        a, b = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
        sphere = result.sphere_radius * np.stack(
            [np.cos(a) * np.sin(b), np.sin(a) * np.sin(b), np.cos(b)], -1
        )
        for idx, alpha in ((0, 0.25), (-1, 0.6)):
            s = sphere + centre[idx]
            ax.plot_wireframe(s[..., 0], s[..., 1], s[..., 2], color="gray", lw=0.4, alpha=alpha)
        _set_equal_3d(ax, np.concatenate([np.stack([x, y, z], -1).reshape(-1, 3), centre]))
        ax.set_title(f"{result.run.label}: {_slip_text(result)}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        if k == 0:
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"Rolling sphere on the {obj} (R_s = {1000 * results[0].sphere_radius:.1f} mm, "
        f"{results[0].model} model)"
    )
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.94))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _slip_text(result: RunResult) -> str:
    if result.run.slip is None:
        return "pure rolling"
    v = 1000 * result.slip_si
    return f"slip ({v[0]:.2g}, {v[1]:.2g}) mm/s"


def plot_states(result: RunResult, path: Path, dpi: int = 110) -> None:
    """Fig. 7a: time responses of u_g, v_g, u_s, v_s and psi."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=True)
    t, s = result.trajectory.t, result.trajectory.states
    axes[0].plot(t, s[:, 0], label="u_g")
    axes[0].plot(t, s[:, 1], label="v_g")
    axes[1].plot(t, s[:, 2], label="u_s")
    axes[1].plot(t, s[:, 3], label="v_s")
    axes[2].plot(t, s[:, 4], label="psi")
    for ax in axes:
        ax.legend(loc="best")
        ax.set_ylabel("rad")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"State time responses, {result.obj} {result.run.label} ({result.model} model)")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_radius(results: Sequence[RunResult], path: Path, dpi: int = 110) -> None:
    """Fig. 7b: R_g along each trajectory, continuous fit and per-slice evaluation."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(EXPERIMENTS), figsize=(5.0 * len(EXPERIMENTS), 3.8))
    axes = np.atleast_1d(axes)
    by_object: dict[str, list[RunResult]] = {}
    for result in results:
        by_object.setdefault(result.obj, []).append(result)
    for ax, (obj, group) in zip(axes, by_object.items()):
        for k, result in enumerate(group):
            colour = f"C{k}"
            t = result.trajectory.t
            ax.plot(t, 1000 * result.radius, color=colour, label=f"{result.run.label}")
            ax.plot(t, 1000 * result.radius_per_slice, color=colour, ls=":", lw=0.9)
        ax.set_title(f"{obj}, {group[0].model} model (dotted: per-slice evaluation)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("R_g (mm)")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_model_overlay(
    surfaces: Mapping[str, EmbeddedSurfaceLike],
    comparisons: Sequence[ModelComparison],
    path: Path,
    dpi: int = 90,
) -> None:
    """Paper model vs exact model: both contact paths on X (3-D) and their distance (mm)."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11.0, 4.4 * len(comparisons)))
    for k, comparison in enumerate(comparisons):
        surface = surfaces[comparison.obj]
        ax = fig.add_subplot(len(comparisons), 2, 2 * k + 1, projection="3d")
        v_lo, v_hi = comparison.v_visited
        x, y, z = _surface_mesh(surface, v_window=(v_lo - 0.15, v_hi + 0.15))
        ax.plot_surface(x, y, z, color="tan", alpha=0.3, linewidth=0, antialiased=True)
        ax.plot(*comparison.contact_paper.T, color="darkorange", lw=1.8, label="paper model")
        ax.plot(*comparison.contact_exact.T, color="navy", lw=1.8, label="exact model")
        ax.scatter(*comparison.contact_exact[0], color="k", s=12, label="start")
        _set_equal_3d(ax, np.stack([x, y, z], -1).reshape(-1, 3))
        ax.set_title(
            f"{comparison.obj} {comparison.run.label}, R_s = "
            f"{1000 * comparison.sphere_radius:.0f} mm",
            fontsize=10,
        )
        ax.legend(loc="upper left", fontsize=8)
        ax2 = fig.add_subplot(len(comparisons), 2, 2 * k + 2)
        ax2.plot(comparison.t, 1000 * comparison.difference, color="crimson")
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("contact difference on X (mm)")
        ax2.set_title(f"omega(t) = {comparison.run.formula} rad/s", fontsize=9)
        ax2.grid(alpha=0.3)
    fig.suptitle("Paper model vs exact model, same omega(t): |X_paper(t) - X_exact(t)|")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.96))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _overlay_markdown(comparisons: Sequence[ModelComparison]) -> str:
    lines = [
        "",
        "## Paper model vs exact model (same omega(t), pure rolling)",
        "",
        "| run | R_s (mm) | omega (rad/s) | t (s) | events (paper, exact) "
        "| max diff, 1 s (mm) | max diff (mm) | final diff (mm) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for comparison in comparisons:
        s = comparison.summary()
        events = ", ".join(str(e or "-") for e in s["events"])
        lines.append(
            f"| {s['run']} | {1000 * s['sphere_radius_m']:.1f} | "
            f"{s['omega_rad_s']} | {s['t_end_s']:.1f} | {events} | "
            f"{1000 * s['max_difference_1s_m']:.2f} | {1000 * s['max_difference_m']:.2f} | "
            f"{1000 * s['final_difference_m']:.2f} |"
        )
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ command


def _report_markdown(results: Sequence[RunResult], command: str) -> str:
    lines = [
        "# Section IV reproduction: rolling on carrot, banana and egg"
        + (f" ({results[0].model} model)" if results else ""),
        "",
        f"Command: `{command}`",
        "",
        "| run | R_s (mm) | omega (rad/s) | slip (mm/s) | stop | singularity | min 1+R_s k "
        "| min cos u_s | final [u_g, v_g, u_s, v_s, psi] | TV R_g (mm) | TV per-slice (mm) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for result in results:
        s = result.summary()
        slip = "-" if s["slip_m_s"] is None else ", ".join(f"{1000 * x:.3g}" for x in s["slip_m_s"])
        final = ", ".join(f"{x:.3f}" for x in s["final_state"])
        stop = s["event"] or f"t = {s['t_end_s']:.1f} s"
        lines.append(
            f"| {s['run']} | {1000 * s['sphere_radius_m']:.1f} | "
            f"{', '.join(f'{w:g}' for w in s['omega_rad_s'])} | {slip} | {stop} | "
            f"{'yes' if s['singularity_met'] else 'no'} | {s['min_curvature_margin']:.3f} | "
            f"{s['min_abs_cos_us']:.3f} | [{final}] | {1000 * s['total_variation_R_g_m']:.3f} | "
            f"{1000 * s['total_variation_R_g_per_slice_m']:.3f} |"
        )
    return "\n".join(lines) + "\n"


#: the program name of ``python -m rolling_env.simulate`` (``rolling-env simulate`` passes its own).
PROG = "python -m rolling_env.simulate"


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    """The command line's parser.

    :param prog: the program name shown in usage and help (``rolling-env simulate`` there).
    """
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Reproduce the paper's Sec. IV rolling simulations (Figs. 4-7).",
    )
    parser.add_argument("--objects", nargs="+", default=list(EXPERIMENTS), choices=EXPERIMENTS)
    parser.add_argument("--out", type=Path, default=Path("figures/simulate"))
    parser.add_argument("--t-final", type=float, default=10.0, help="seconds (paper: 10)")
    parser.add_argument("--rtol", type=float, default=1e-3, help="RK45 rtol (MATLAB default)")
    parser.add_argument("--atol", type=float, default=1e-5, help="RK45 atol (paper: 1e-5)")
    parser.add_argument(
        "--sphere-radius",
        type=float,
        default=None,
        help="R_s in metres (default: 0.1 x skeleton length, the paper's R_s = 0.1)",
    )
    parser.add_argument(
        "--orientation",
        action="store_true",
        help="integrate the quaternion pose (no sphere-chart poles) instead of chart states",
    )
    parser.add_argument(
        "--model",
        choices=("paper", "exact"),
        default="paper",
        help="rolling model (paper: the paper's local model, its figures; exact: 3-D rolling)",
    )
    parser.add_argument(
        "--overlay",
        action="store_true",
        help="also integrate the banana and egg pure-rolling runs with both models and write "
        "model_overlay.png / model_overlay.json (the paper model's contact error on X, mm)",
    )
    parser.add_argument("--dpi", type=int, default=110, help="figure resolution")
    parser.add_argument("--no-figures", action="store_true", help="report only")
    return parser


def main(argv: Sequence[str] | None = None, prog: str = PROG) -> int:
    """Console entry point; returns the exit status.

    :param argv: arguments without the program name (default ``sys.argv[1:]``).
    :param prog: the program name for usage messages and the report's command line.
    """
    args = build_parser(prog).parse_args(argv)
    from rolling_env.geometry import resolve_surface

    args.out.mkdir(parents=True, exist_ok=True)
    if not args.no_figures:
        import matplotlib

        matplotlib.use("Agg")
    results: list[RunResult] = []
    surfaces: dict[str, FourierSurface] = {}
    for obj in args.objects:
        surface = surfaces[obj] = resolve_surface(obj)
        r_s = args.sphere_radius
        if r_s is None:
            r_s = SPHERE_RADIUS_NORMALISED * surface.alpha * np.pi
        group = [
            simulate_run(
                obj,
                surface,
                run,
                r_s,
                args.t_final,
                args.rtol,
                args.atol,
                orientation=args.orientation,
                model=args.model,
            )
            for run in EXPERIMENTS[obj]
        ]
        results.extend(group)
        if not args.no_figures:
            plot_object(obj, surface, group, args.out / f"{obj}_paths.png", args.dpi)
    if not args.no_figures:
        slip_runs = [r for r in results if r.run.slip is not None]
        if slip_runs:
            plot_states(slip_runs[0], args.out / "states.png", args.dpi)
        plot_radius(results, args.out / "radius.png", args.dpi)
    command = f"{prog} " + " ".join(sys.argv[1:] if argv is None else list(argv))
    report = _report_markdown(results, command.strip())
    if args.overlay:
        overlay_radius = args.sphere_radius or OVERLAY_SPHERE_RADIUS
        comparisons = [
            compare_models(obj, surfaces[obj], run, overlay_radius, args.t_final)
            for obj, run in OVERLAY_RUNS.items()
            if obj in surfaces
        ]
        if comparisons:
            report += _overlay_markdown(comparisons)
            (args.out / "model_overlay.json").write_text(
                json.dumps([c.summary() for c in comparisons], indent=2) + "\n"
            )
            if not args.no_figures:
                plot_model_overlay(
                    surfaces, comparisons, args.out / "model_overlay.png", min(args.dpi, 90)
                )
    (args.out / "report.md").write_text(report)
    (args.out / "report.json").write_text(
        json.dumps([r.summary() for r in results], indent=2) + "\n"
    )
    print(report)
    print(f"figures and report written to {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
