"""Summarise a results grid (a ``train.py sweep`` directory) as Markdown tables.

The root is a sweep directory (``runs/sweeps/baselines``: its trials' run directories are
``runs/<task>/<config>/<object>/seed<N>`` inside it, whole-trial wall times come from its
``results.json``) or any folder laid out like that ``runs/`` folder.

For every task: success on the training object per method and object (mean +- std over
seeds; scripted and random rows from their evaluations), the cross-object transfer matrix
of every trained configuration (trained on row, tested on column), and a runs table with
seeds finished, env steps and wall time::

    python scripts/make_results_table.py runs/sweeps/baselines > /tmp/tables.md
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

OBJECTS = ("carrot", "banana", "egg")
BASELINE_LABELS = {
    "scripted": "scripted (Box)",
    "random": "random (Box)",
    "scripted_goal": "scripted (goal)",
    "random_goal": "random (goal)",
}


def _variant(by_object: dict) -> str:
    """ "goal" for runs on RollingContactGoal-* ids, else "Box"."""
    for entries in by_object.values():
        for entry in entries:
            return "goal" if "Goal" in str(entry["summary"].get("env_id", "")) else "Box"
    return "?"


def _mean_std(values: Sequence[float], digits: int = 2) -> str:
    if not values:
        return "—"
    array = np.asarray(values, dtype=float)
    if array.size == 1:
        return f"{array[0]:.{digits}f}"
    return f"{array.mean():.{digits}f} ± {array.std():.{digits}f}"


def runs_root(root: Path) -> Path:
    """The folder of ``<task>/<config>/<object>/seed<N>`` run directories under ``root``."""
    return root / "runs" if (root / "runs").is_dir() else root


def load_grid(root: Path) -> tuple[dict, dict]:
    """Trained runs ``{(task, config): {trained_on: [run, ...]}}`` and baselines
    ``{(task, kind): results}``."""
    root = runs_root(root)
    runs: dict = defaultdict(lambda: defaultdict(list))
    for path in sorted(root.glob("*/*/*/seed*/eval_final.json")):
        run_dir = path.parent
        task, config, obj = run_dir.parts[-4], run_dir.parts[-3], run_dir.parts[-2]
        summary = json.loads((run_dir / "training_summary.json").read_text())
        results = json.loads(path.read_text())["results"]
        runs[(task, config)][obj].append({"summary": summary, "results": results})
    baselines = {}
    for path in sorted(root.glob("*/*/evaluation.json")):
        task, kind = path.parts[-3], path.parts[-2]
        baselines[(task, kind)] = json.loads(path.read_text())["results"]
    return runs, baselines


def _total_walls(root: Path) -> dict[tuple[str, str, str, int], float]:
    """Wall time of each whole trial (training + evaluations + start-up) from the sweep's
    results.json (keys ``<task>/<config>/<object>/seed<N>``)."""
    walls: dict[tuple[str, str, str, int], float] = {}
    results = root / "results.json"
    if results.is_file():
        for row in json.loads(results.read_text()):
            parts = str(row.get("key", "")).split("/")
            if row.get("status") == "finished" and len(parts) == 4 and "trial_wall_time_s" in row:
                key = (parts[0], parts[1], parts[2], int(parts[3].removeprefix("seed")))
                walls[key] = float(row["trial_wall_time_s"])
    return walls


def tables(root: Path, objects: Sequence[str] = OBJECTS) -> str:
    runs, baselines = load_grid(root)
    order = {"object": 0, "contacts": 1, "full": 2}
    tasks = sorted({t for t, _ in runs} | {t for t, _ in baselines}, key=lambda t: order.get(t, 9))
    total_walls = _total_walls(root)
    lines: list[str] = []
    for task in tasks:
        lines += [f"### Task `{task}`", ""]
        lines += [
            "Success rate on the training object (trained policies: mean ± std over seeds, "
            "100 evaluation episodes per seed; final distance = mean task distance at the "
            "last step of the episode, millimetres).",
            "",
            "| method | "
            + " | ".join(f"{o} success | {o} final dist. (mm)" for o in objects)
            + " |",
            "|---|" + "---|---|" * len(objects),
        ]
        for (t, config), by_object in sorted(runs.items()):
            if t != task:
                continue
            cells = []
            for obj in objects:
                entries = by_object.get(obj, [])
                success = [
                    e["results"][obj]["success_rate"] for e in entries if obj in e["results"]
                ]
                dist = [
                    e["results"][obj].get("final_distance_mean")
                    for e in entries
                    if obj in e["results"]
                ]
                cells += [
                    f"{_mean_std(success)} (n={len(success)})",
                    _mean_std([1000 * d for d in dist if d is not None], 2),
                ]
            lines.append(f"| {config} ({_variant(by_object)}) | " + " | ".join(cells) + " |")
        for (t, kind), results in sorted(baselines.items()):
            if t != task:
                continue
            cells = []
            for obj in objects:
                r = results.get(obj)
                cells += (
                    [
                        f"{r['success_rate']:.2f}",
                        f"{1000 * r.get('final_distance_mean', float('nan')):.2f}",
                    ]
                    if r
                    else ["—", "—"]
                )
            lines.append(f"| {BASELINE_LABELS.get(kind, kind)} | " + " | ".join(cells) + " |")
        lines.append("")
        for (t, config), by_object in sorted(runs.items()):
            if t != task:
                continue
            lines += [
                f"Transfer, `{config}` on `{task}`: success rate, trained on row, tested on "
                "column (mean ± std over seeds).",
                "",
                "| trained on \\ tested on | " + " | ".join(objects) + " |",
                "|---|" + "---|" * len(objects),
            ]
            for trained in objects:
                entries = by_object.get(trained, [])
                if not entries:
                    lines.append(f"| {trained} | " + " | ".join("not run" for _ in objects) + " |")
                    continue
                cells = [
                    _mean_std(
                        [e["results"][o]["success_rate"] for e in entries if o in e["results"]]
                    )
                    for o in objects
                ]
                lines.append(f"| {trained} | " + " | ".join(cells) + " |")
            lines.append("")
        lines += [
            f"Runs on `{task}` (torch 1 thread per process, 2 shared cores; load: see Setup).",
            "",
            "| config | object | seeds finished | env steps per run | training wall time (s) "
            "| whole run incl. evaluations (s) | training env steps/s |",
            "|---|---|---|---|---|---|---|",
        ]
        for (t, config), by_object in sorted(runs.items()):
            if t != task:
                continue
            for obj in objects:
                entries = by_object.get(obj, [])
                if not entries:
                    lines.append(f"| {config} | {obj} | 0 | — | — | — | — |")
                    continue
                summaries = [e["summary"] for e in entries]
                seeds = ",".join(str(s["seed"]) for s in summaries)
                steps = sorted({s["env_steps"] for s in summaries})
                whole = [
                    total_walls[(task, config, obj, int(s["seed"]))]
                    for s in summaries
                    if (task, config, obj, int(s["seed"])) in total_walls
                ]
                lines.append(
                    f"| {config} | {obj} | {len(entries)} ({seeds}) | "
                    f"{'/'.join(str(s) for s in steps)} | "
                    f"{_mean_std([s['wall_time_s'] for s in summaries], 0)} | "
                    f"{_mean_std(whole, 0)} | "
                    f"{_mean_std([s['steps_per_s'] for s in summaries], 0)} |"
                )
        lines.append("")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("root", type=Path, help="sweep directory, e.g. runs/sweeps/baselines")
    args = parser.parse_args(argv)
    print(tables(args.root))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
