"""Cost of ``observation="goal_frame"``: env-steps/s of the batched v1 env with the goal-frame
block against the default observation, interleaved in one process (a ratio, so machine load
affects both alike; best of the repeats).

Usage::

    python benchmarks/bench_goal_frame.py                      # B = 4096, contacts and full
    python benchmarks/bench_goal_frame.py --output benchmarks/results/goal_frame.md
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time

import gymnasium as gym
import numpy as np

import rolling_env  # noqa: F401 - registers the ids


def _rate(env: gym.vector.VectorEnv, actions: np.ndarray) -> float:
    """Env-steps/s of ``len(actions)`` batched steps."""
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return actions.shape[0] * env.num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--output", help="also write the Markdown report to this file")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    lines = [
        "# Goal-frame observation: step cost",
        "",
        f"`python benchmarks/bench_goal_frame.py --num-envs {args.num_envs}`; "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.1f}.",
        "",
        "| task | default (env-steps/s) | goal_frame (env-steps/s) | ratio |",
        "|---|---|---|---|",
    ]
    for task in ("contacts", "full"):
        envs = {
            name: gym.make_vec(
                "RollingContact-Carrot-v1", num_envs=args.num_envs, task=task, observation=name
            )
            for name in ("default", "goal_frame")
        }
        actions = rng.uniform(-1, 1, (args.steps, args.num_envs, 3)).astype(np.float32)
        best = dict.fromkeys(envs, 0.0)
        for _ in range(args.repeats):  # interleaved
            for name, env in envs.items():
                best[name] = max(best[name], _rate(env, actions))
        ratio = best["goal_frame"] / best["default"]
        lines.append(f"| {task} | {best['default']:.3g} | {best['goal_frame']:.3g} | {ratio:.2f} |")
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as handle:
            handle.write(report)


if __name__ == "__main__":
    main()
