"""Plot learning curves (success rate vs env steps, mean and spread over seeds) as a PNG.

Reads every finished run directory below the given roots (``evaluations.csv``, ``config.yaml``
and ``training_summary.json``, as written by ``train.py``), groups runs by (task, object,
config) and draws one panel per task and object with one line per configuration: the mean
over seeds and a band of +-1 standard deviation over seeds (drawn from two seeds on)::

    python scripts/plot_learning_curves.py runs/grid --out docs/img/learning_curves.png
    python scripts/plot_learning_curves.py runs/grid --metric final_distance_mean
    python scripts/plot_learning_curves.py runs/grid --x wall_time_s \\
        --out docs/img/learning_curves_wall.png
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import yaml

METRICS = {
    "success_rate": "success rate",
    "final_distance_mean": "final distance (m)",
    "return_mean": "episode return",
    "length_mean": "episode length",
}


X_AXES = {"timesteps": "env steps", "wall_time_s": "wall time of training (s)"}
OBJECT_ORDER = {"carrot": 0, "banana": 1, "egg": 2}
TASK_ORDER = {"object": 0, "contacts": 1, "full": 2}


def find_runs(roots: Iterable[str | Path]) -> list[Path]:
    """Finished run directories (evaluations.csv, config.yaml, training_summary.json)."""
    runs = []
    for root in roots:
        for csv_path in sorted(Path(root).rglob("evaluations.csv")):
            folder = csv_path.parent
            if (folder / "config.yaml").is_file() and (folder / "training_summary.json").is_file():
                runs.append(folder)
    return runs


def read_curve(run_dir: Path, metric: str, x: str = "timesteps") -> tuple[np.ndarray, np.ndarray]:
    """(x, metric) of one run; a resumed run's repeated steps keep the last value.

    :param x: "timesteps" (env steps) or "wall_time_s" (seconds since training started).
    """
    by_step: dict[int, tuple[float, float]] = {}
    with (run_dir / "evaluations.csv").open() as handle:
        for row in csv.DictReader(handle):
            if row.get(metric) not in (None, ""):
                by_step[int(row["timesteps"])] = (float(row[x]), float(row[metric]))
    points = [by_step[s] for s in sorted(by_step)]
    return np.array([p[0] for p in points]), np.array([p[1] for p in points])


def run_key(run_dir: Path) -> tuple[str, str, str]:
    """(task, object, configuration name) of a run, from its config.yaml."""
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    kwargs = config.get("env", {}).get("kwargs", {})
    task = str(kwargs.get("task", "contacts"))
    obj = str(kwargs.get("object", config.get("env", {}).get("id", "?")))
    return task, obj, str(config.get("name", config.get("algo", "?")))


def aggregate(
    curves: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and std over seeds on the common step grid (steps every seed reached)."""
    end = min(steps[-1] for steps, _ in curves)
    grid = np.unique(np.concatenate([steps[steps <= end] for steps, _ in curves]))
    values = np.stack([np.interp(grid, steps, vals) for steps, vals in curves])
    return grid, values.mean(axis=0), values.std(axis=0)


def plot(
    roots: Sequence[str | Path], out: Path, metric: str = "success_rate", x: str = "timesteps"
) -> Path:
    """Draw the figure and return its path.

    :raises SystemExit: if no run directory is found.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[tuple[str, str, str], list] = defaultdict(list)
    for run_dir in find_runs(roots):
        steps, values = read_curve(run_dir, metric, x)
        if steps.size:
            groups[run_key(run_dir)].append((steps, values))
    if not groups:
        raise SystemExit(f"no run directories with evaluations.csv below {list(map(str, roots))}")
    tasks = sorted({k[0] for k in groups}, key=lambda t: (TASK_ORDER.get(t, 9), t))
    objects = sorted({k[1] for k in groups}, key=lambda o: (OBJECT_ORDER.get(o, 9), o))
    fig, axes = plt.subplots(
        len(tasks), len(objects), figsize=(4.2 * len(objects), 3.2 * len(tasks)), squeeze=False
    )
    for (task, obj, name), curves in sorted(groups.items()):
        ax = axes[tasks.index(task)][objects.index(obj)]
        grid, mean, std = aggregate(curves)
        (line,) = ax.plot(grid, mean, label=f"{name} ({len(curves)} seeds)")
        if len(curves) >= 2:
            ax.fill_between(grid, mean - std, mean + std, color=line.get_color(), alpha=0.2)
    for i, task in enumerate(tasks):
        for j, obj in enumerate(objects):
            ax = axes[i][j]
            ax.set_title(f"{obj}, task={task}")
            ax.set_xlabel(X_AXES[x])
            ax.set_ylabel(METRICS.get(metric, metric))
            if metric == "success_rate":
                ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("roots", nargs="+", type=Path, help="directories searched for runs")
    parser.add_argument("--out", type=Path, default=Path("docs/img/learning_curves.png"))
    parser.add_argument("--metric", default="success_rate", choices=sorted(METRICS))
    parser.add_argument("--x", default="timesteps", choices=sorted(X_AXES))
    args = parser.parse_args(argv)
    print(f"wrote {plot(args.roots, args.out, args.metric, args.x)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
