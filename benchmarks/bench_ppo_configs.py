"""Training speed (env steps/s of ``model.learn``) of PPO configurations, in one process.

Each configuration trains ``--steps`` env steps with the project's training function
(:func:`agents.training.train`: native batched env, torch 1 thread, no periodic evaluation,
no checkpoints, no final evaluation) on the same env: the env section of the first
``--env-from`` (default configs/ppo_contacts.yaml: RollingContact-v1, "contacts", held
success) is applied to every configuration, so only the PPO layout (n_envs, n_steps,
batch_size, n_epochs) differs. Runs are interleaved (A B A B ...) so machine load slows all
alike; the ratio to the first configuration (default configs/ppo.yaml) is reported per
repeat and as the best of the repeats::

    python benchmarks/bench_ppo_configs.py --steps 200000 --repeats 2 \\
        --output benchmarks/results/ppo_configs.md
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import yaml  # noqa: E402

from agents.config import parse_config  # noqa: E402
from agents.training import train  # noqa: E402

DEFAULT_CONFIGS = ("configs/ppo.yaml", "configs/ppo_contacts.yaml", "configs/ppo_full.yaml")


def layout(raw: dict) -> str:
    h = raw["hyperparams"]
    return (
        f"{h['n_envs']} envs, n_steps {h['n_steps']}, batch {h['batch_size']}, "
        f"{h['n_epochs']} epochs"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", nargs="+", default=list(DEFAULT_CONFIGS))
    parser.add_argument("--env-from", default="configs/ppo_contacts.yaml")
    parser.add_argument("--steps", type=int, default=200_000, help="env steps per run")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--object", default="carrot")
    parser.add_argument("--output", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()
    raws = {p: yaml.safe_load((REPO / p).read_text()) for p in args.configs}
    env_section = yaml.safe_load((REPO / args.env_from).read_text())["env"]
    load_before = os.getloadavg()
    rates: dict[str, list[float]] = {p: [] for p in args.configs}
    with tempfile.TemporaryDirectory(prefix="bench_ppo_") as tmp:
        for repeat in range(args.repeats):
            for path in args.configs:
                raw = {**raws[path], "env": env_section}
                raw["hyperparams"] = {**raw["hyperparams"], "n_timesteps": args.steps}
                raw["eval"] = {**raw["eval"], "eval_freq": 0, "checkpoint_freq": 0}
                config = parse_config(raw, name=Path(path).stem, object_name=args.object)
                result = train(
                    config,
                    seed=0,
                    run_dir=Path(tmp) / f"{Path(path).stem}_{repeat}",
                    progress_bar=False,
                    final_eval=False,
                    handle_signals=False,
                )
                rate = result.env_steps / result.wall_time_s
                rates[path].append(rate)
                print(f"repeat {repeat} {path}: {rate:.0f} env steps/s", flush=True)
    load_after = os.getloadavg()
    base = args.configs[0]
    lines = [
        f"PPO training speed, {args.steps} env steps per run, env "
        f"{env_section['id']} task {env_section['kwargs'].get('task')} on {args.object} "
        f"(env section of {args.env_from} for every config), "
        f"{args.repeats} interleaved repeats, torch 1 thread",
        "",
        f"- command: `python benchmarks/bench_ppo_configs.py --steps {args.steps} "
        f"--repeats {args.repeats}`",
        f"- date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; machine: "
        f"{platform.node()}, {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}",
        f"- load (1/5/15 min) before: {load_before[0]:.2f}/{load_before[1]:.2f}/"
        f"{load_before[2]:.2f}, after: {load_after[0]:.2f}/{load_after[1]:.2f}/"
        f"{load_after[2]:.2f}",
        "",
        f"| config | layout | env steps/s per repeat | best | best / {Path(base).name} "
        f"| per-repeat ratio to {Path(base).name} |",
        "|---|---|---|---|---|---|",
    ]
    for path in args.configs:
        per = rates[path]
        ratios = [r / b for r, b in zip(per, rates[base], strict=True)]
        lines.append(
            f"| {Path(path).name} | {layout(raws[path])} | {', '.join(f'{r:.0f}' for r in per)} "
            f"| {max(per):.0f} | {max(per) / max(rates[base]):.2f} "
            f"| {', '.join(f'{r:.2f}' for r in ratios)} |"
        )
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output is not None:
        args.output.write_text(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
