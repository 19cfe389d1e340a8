"""A run's learning-curve figure, ``learning_curve.png``, from its ``evaluations.csv``.

Written at the end of every training run that has periodic evaluations. matplotlib is the
``[render]`` extra: without it the figure is skipped and the caller prints why.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

from rolling_env import _optional

from . import artifacts
from .callbacks import read_evaluation_rows

LEARNING_CURVE_FILE = "learning_curve.png"


def learning_curve_skip_reason() -> str | None:
    """Why no figure can be drawn here (matplotlib missing), or None if it can."""
    if _optional.available("matplotlib"):
        return None
    return (
        'no learning_curve.png: it needs matplotlib (pip install "rolling-env[render]"; '
        'from a clone: pip install -c constraints.txt -e ".[render]")'
    )


def write_learning_curve(run_dir: str | Path, title: str) -> Path | None:
    """Plot held success and final distance of the periodic evaluations against env steps.

    :param run_dir: the run directory (its ``evaluations.csv`` is read; the PNG goes there).
    :param title: the figure title (what was trained).
    :return: the PNG written, or None without evaluations or without matplotlib (see
        :func:`learning_curve_skip_reason`).
    """
    run_dir = Path(run_dir)
    rows = [
        r
        for r in read_evaluation_rows(run_dir / artifacts.EVALUATIONS_FILE)
        if r.get("success_rate") not in (None, "")
    ]
    if not rows or learning_curve_skip_reason() is not None:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    steps = [float(r["timesteps"]) for r in rows]
    held = [float(r["success_rate"]) for r in rows]
    figure = Figure(figsize=(6.0, 3.6), dpi=110)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.plot(steps, held, "o-", color="#1f77b4", label="held success")
    axes.set_ylim(-0.02, 1.02)
    axes.set_xlabel("env steps")
    axes.set_ylabel("held success (fraction of episodes)", color="#1f77b4")
    axes.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
    distances = [
        (s, float(r["final_distance_mean"]))
        for s, r in zip(steps, rows, strict=True)
        if r.get("final_distance_mean") not in (None, "", "nan")
    ]
    if distances:
        twin = axes.twinx()
        twin.plot(*zip(*distances, strict=True), "s--", color="#d62728", ms=3)
        twin.set_ylabel("final distance (m)", color="#d62728")
    axes.set_title(textwrap.fill(title, 70), fontsize=9)  # two lines rather than cut off
    figure.tight_layout()
    path = run_dir / LEARNING_CURVE_FILE

    def write(handle: Any) -> None:
        figure.savefig(handle, format="png")

    return artifacts.atomic_write(path, write)
