"""Cost of domain randomisation on step throughput (issue 26): steps/s of the v1 env with
each randomisation (and all of them) against the same env without, interleaved in one
process (ratios, so machine load affects both alike; best of the repeats).

Measured: the single env through ``gymnasium.make`` (its wrappers), the batched env at
B = 64 and B = 4096 (pooled sampler: ``reset(seed=int)``) and at B = 64 with a generator per
row (``reset(seed=[...])``, where the noise is drawn row by row). All envs have
``slip=True`` (5 action dims), so that ``slip_speed_range`` has a reference.

Usage::

    python benchmarks/bench_randomisation.py
    python benchmarks/bench_randomisation.py --output benchmarks/results/randomisation.md
"""

from __future__ import annotations

import argparse
import datetime
import os
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from bench_compare import single_runner  # benchmarks/ is the script's directory
from machine import cpu_model  # benchmarks/ is the script's folder

import rolling_env  # noqa: F401 - registers the ids

ENV_ID = "RollingContact-Carrot-v1"
CASES: dict[str, dict[str, Any]] = {
    "off (reference)": {},
    "observation_noise=0.01": {"observation_noise": 0.01},
    "action_noise=0.1": {"action_noise": 0.1},
    "max_action_delay=3": {"max_action_delay": 3},
    "slip_speed_range=(0.02, 0.08)": {"slip_speed_range": (0.02, 0.08)},
    "radius and scale ranges (25 variants)": {
        "sphere_radius_range": (0.008, 0.012),
        "object_scale_range": (0.9, 1.1),
    },
}
CASES["all of the above"] = {k: v for case in CASES.values() for k, v in case.items()}


def _batched(
    kwargs: dict[str, Any], num_envs: int, steps: int, row_seeds: bool
) -> Callable[[], float]:
    env = gym.make_vec(ENV_ID, num_envs=num_envs, slip=True, **kwargs)
    env.reset(seed=list(range(num_envs)) if row_seeds else 0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, num_envs, 5)).astype(np.float32)

    def run() -> float:
        start = time.perf_counter()
        for action in actions:
            env.step(action)
        return steps * num_envs / (time.perf_counter() - start)

    run()  # warm-up
    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", help="also write the Markdown report to this file")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    settings = [
        ("single env (gym.make)", lambda kw: single_runner(ENV_ID, 2000, slip=True, **kw)),
        ("batched B = 64, pooled", lambda kw: _batched(kw, 64, 300, False)),
        ("batched B = 64, per-row seeds", lambda kw: _batched(kw, 64, 300, True)),
        ("batched B = 4096, pooled", lambda kw: _batched(kw, 4096, 20, False)),
    ]
    rows: list[str] = []
    for setting, build in settings:
        runners = {name: build(kwargs) for name, kwargs in CASES.items()}
        best = dict.fromkeys(runners, 0.0)
        for _ in range(args.repeats):  # interleaved: every case in every repeat
            for name, run in runners.items():
                best[name] = max(best[name], run())
        reference = best["off (reference)"]
        for name in runners:
            rows.append(f"| {setting} | {name} | {best[name]:.3g} | {best[name] / reference:.2f} |")
        print("\n".join(rows[-len(runners) :]), flush=True)
    lines = [
        "# Domain randomisation: step cost",
        "",
        f"`python benchmarks/bench_randomisation.py --repeats {args.repeats}`; "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, {cpu_model()}, "
        f"{os.cpu_count()} cores, load {load_before:.1f} before and "
        f"{os.getloadavg()[0]:.1f} after (1-minute average). `{ENV_ID}` with `slip=True`; "
        f"best of {args.repeats} interleaved repeats.",
        "",
        "| env | randomisation | steps/s (env-steps/s) | ratio to off |",
        "|---|---|---|---|",
        *rows,
    ]
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output:
        with open(args.output, "w") as f:
            f.write(report)


if __name__ == "__main__":
    main()
