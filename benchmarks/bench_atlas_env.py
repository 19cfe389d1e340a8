"""Env steps/s of the v2 envs (the atlas engine, the whole closed surface): the single env
and the batched vector env, on an analytic atlas and the fitted egg (issue 23's targets:
batched >= 0.4 M env-steps/s at B = 4096, single >= 20k steps/s).

Random actions in [-1, 1], the v2 defaults (goal-frame observation, precision reward),
``task="contacts"`` and ``"full"``, NEXT_STEP autoreset (the batched env) or ``reset`` at
the episode end (the single env); best of the repeats, after a warm-up (compilation).

Usage::

    python benchmarks/bench_atlas_env.py
    python benchmarks/bench_atlas_env.py --output benchmarks/results/atlas_env.md
"""

from __future__ import annotations

import argparse
import datetime
import os
import time
import warnings

import gymnasium as gym
import numpy as np
from machine import cpu_model

import rolling_env  # noqa: F401 - registers the ids

V1_REFERENCE = {"observation": "goal_frame", "precision_bonus": 1.0}
"""The v1 egg with v2's observation and reward defaults."""


def single_rate(env: gym.Env, steps: int, rng: np.random.Generator) -> float:
    """Steps/s of ``steps`` single-env steps (resetting at the episode ends)."""
    actions = rng.uniform(-1, 1, (steps, 3)).astype(np.float32)
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def batched_rate(env: gym.vector.VectorEnv, steps: int, rng: np.random.Generator) -> float:
    """Env-steps/s of ``steps`` batched steps."""
    actions = rng.uniform(-1, 1, (steps, env.num_envs, 3)).astype(np.float32)
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return steps * env.num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["ellipsoid", "capsule", "egg"])
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--batched-steps", type=int, default=30)
    parser.add_argument("--single-steps", type=int, default=4000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", help="also write the Markdown report to this file")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", ".*is out of date", DeprecationWarning)  # the v1 row
    rng = np.random.default_rng(0)
    load = os.getloadavg()
    lines = [
        "# v2 envs (the atlas engine): env steps/s",
        "",
        f"- command: `python benchmarks/bench_atlas_env.py --num-envs {args.num_envs} "
        f"--batched-steps {args.batched_steps} --single-steps {args.single_steps} "
        f"--repeats {args.repeats}`",
        f"- date: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC",
        f"- machine: {cpu_model()}, {os.cpu_count()} cores; load average at start "
        f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}",
        "- env: `RollingContact-v2` defaults (goal-frame observation, precision reward), "
        "random actions, best of the repeats after a warm-up",
        "",
        f"| object | task | single env (steps/s) | batched B = {args.num_envs} (env-steps/s) |",
        "|---|---|---|---|",
    ]
    # v1 with the same observation and reward (the tube engine), measured in the same run
    # under the same load, as the reference the speed targets were set against
    runs = [("RollingContact-Egg-v1", "egg (v1 reference)", V1_REFERENCE)]
    runs += [("RollingContact-v2", name, {"object": name}) for name in args.objects]
    for env_id, label, kwargs in runs:
        for task in ("contacts", "full"):
            single = gym.make(env_id, task=task, **kwargs)
            batched = gym.make_vec(env_id, num_envs=args.num_envs, task=task, **kwargs)
            single_rate(single, 200, rng)  # warm-up
            batched_rate(batched, 2, rng)
            s = max(single_rate(single, args.single_steps, rng) for _ in range(args.repeats))
            b = max(batched_rate(batched, args.batched_steps, rng) for _ in range(args.repeats))
            lines.append(f"| {label} | {task} | {s:,.0f} | {b:,.0f} |")
            print(lines[-1], flush=True)
    load = os.getloadavg()
    lines += ["", f"- load average at end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"]
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output:
        with open(args.output, "w") as handle:
            handle.write(report)


if __name__ == "__main__":
    main()
