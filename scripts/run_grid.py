"""Run the baseline grid sequentially (one training process at a time) with a deadline.

Each stage is ``CONFIG:TASK:SEEDS`` (seeds comma-separated) and trains that configuration
on every object; stages run in the order given, after the scripted and random baselines
are evaluated for every task that appears. Runs already finished (``eval_final.json``
present) are skipped, so the command can be re-run to resume a grid. A run is not started
when the mean wall time of the finished runs of the same stage says it would end after
``--deadline`` (UTC, HH:MM). Every run's command, status and wall time is appended to
``<out>/grid_log.jsonl``; its output goes to ``<run dir>/train.log``. Creating the file
``<out>/STOP`` stops the grid before its next run (failed runs are retried by re-running:
train.py refuses to write over an existing run, so a retry passes ``--overwrite``)::

    nohup python scripts/run_grid.py --out runs/grid --deadline 03:55 \\
        --stage ppo:object:0,1,2 --stage ppo:contacts:0,1,2 --stage sac:object:0,1,2 \\
        > runs/grid.log 2>&1 &
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OBJECTS = ("carrot", "banana", "egg")


@dataclass(frozen=True)
class Stage:
    """One configuration on one task for several seeds (every object)."""

    config: str
    task: str
    seeds: tuple[int, ...]
    total_timesteps: int | None = None

    @classmethod
    def parse(cls, text: str) -> Stage:
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise argparse.ArgumentTypeError(
                f"stage must be CONFIG:TASK:SEEDS[:TIMESTEPS], got {text!r}"
            )
        steps = int(float(parts[3])) if len(parts) == 4 else None
        return cls(parts[0], parts[1], tuple(int(s) for s in parts[2].split(",")), steps)


def _deadline(text: str) -> dt.datetime:
    now = dt.datetime.now(dt.timezone.utc)
    hour, minute = (int(x) for x in text.split(":"))
    deadline = now.replace(hour=hour, minute=minute, second=0, microsecond=0)
    return deadline if deadline > now else deadline + dt.timedelta(days=1)


def _log(out: Path, record: dict) -> None:
    with (out / "grid_log.jsonl").open("a") as handle:
        handle.write(json.dumps(record) + "\n")
    print(json.dumps(record), flush=True)


def _run(command: list[str], log_path: Path) -> tuple[int, float]:
    log_path.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with log_path.open("w") as log:
        code = subprocess.call(command, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    return code, time.perf_counter() - start


def run_baselines(out: Path, tasks: Sequence[str], n_episodes: int, objects: Sequence[str]) -> None:
    """Evaluate the scripted controller and random actions once per task."""
    for task in tasks:
        for kind in ("scripted", "random"):
            folder = out / task / kind
            if (folder / "evaluation.json").is_file():
                continue
            command = [
                sys.executable, "train.py", "evaluate", f"--{kind}",
                "--config", "configs/ppo.yaml", "--env-kwarg", f"task={task}",
                "--n-episodes", str(n_episodes), "--output-dir", str(folder),
                "--objects", *objects,
            ]  # fmt: skip
            code, wall = _run(command, folder / "evaluate.log")
            _log(out, {"kind": kind, "task": task, "status": code, "wall_time_s": round(wall, 1),
                       "command": " ".join(command[1:])})  # fmt: skip


def train_command(stage: Stage, obj: str, seed: int, run_dir: Path) -> list[str]:
    """The train.py command of one grid run; a retry replaces the failed run's files."""
    command = [
        sys.executable, "train.py", "--config", f"configs/{stage.config}.yaml",
        "--object", obj, "--seed", str(seed), "--env-kwarg", f"task={stage.task}",
        "--run-dir", str(run_dir), "--no-progress",
    ]  # fmt: skip
    if stage.total_timesteps is not None:
        command += ["--total-timesteps", str(stage.total_timesteps)]
    if any((run_dir / name).exists() for name in ("config.yaml", "checkpoints")):
        command.append("--overwrite")  # a failed or interrupted earlier attempt
    return command


def run_stage(out: Path, stage: Stage, deadline: dt.datetime, objects: Sequence[str]) -> None:
    walls: list[float] = []
    for seed in stage.seeds:
        for obj in objects:
            run_dir = out / stage.task / stage.config / obj / f"seed{seed}"
            if (run_dir / "eval_final.json").is_file():
                continue
            if (out / "STOP").exists():
                _log(out, {"status": "stopped (STOP file)"})
                return
            estimate = sum(walls) / len(walls) if walls else 0.0
            now = dt.datetime.now(dt.timezone.utc)
            record = {"config": stage.config, "task": stage.task, "object": obj, "seed": seed}
            if now + dt.timedelta(seconds=estimate) > deadline:
                _log(out, {**record, "status": "skipped (deadline)", "estimate_s": estimate})
                continue
            command = train_command(stage, obj, seed, run_dir)
            code, wall = _run(command, run_dir / "train.log")
            if code == 0:
                walls.append(wall)
            _log(out, {**record, "status": code, "wall_time_s": round(wall, 1),
                       "command": " ".join(command[1:])})  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("runs/grid"))
    parser.add_argument("--stage", type=Stage.parse, action="append", default=[])
    parser.add_argument("--deadline", default="23:59", help="UTC HH:MM; no run starts after")
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS))
    parser.add_argument("--baseline-episodes", type=int, default=100)
    parser.add_argument("--no-baselines", action="store_true")
    args = parser.parse_args(argv)
    out = args.out if args.out.is_absolute() else REPO / args.out
    out.mkdir(parents=True, exist_ok=True)
    deadline = _deadline(args.deadline)
    if not args.no_baselines:
        tasks = list(dict.fromkeys(stage.task for stage in args.stage)) or ["object"]
        run_baselines(out, tasks, args.baseline_episodes, args.objects)
    for stage in args.stage:
        run_stage(out, stage, deadline, args.objects)
    print("grid finished", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
