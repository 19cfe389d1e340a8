"""Speed of the multi-object engine: K = 64 surfaces vs K = 1, at B = 4096 (issue 14).

Both envs are the native batched ``RollingContact-Random-v1`` (also with the paper model,
and with the v0 arguments: paper model, chart distance), ``random_objects=64`` against
``random_objects=1`` (the one-surface engine on the first shape of the same bank), stepped
with the same pre-generated actions through ``VectorEnv.step`` (autoresets included). Runs
are interleaved and the best of the repeats is reported, so machine load affects both
alike; the figure is the ratio (target >= 0.8).

Usage::

    python benchmarks/bench_multi_object.py --output benchmarks/results/multi_object.md
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import sys
import time

import gymnasium as gym
import numpy as np

import rolling_env  # noqa: F401 - registers the ids
from rolling_env.envs.arguments import EnvArguments
from rolling_env.envs.registration import VERSIONS

BATCH = 4096


def _v0_defaults() -> dict[str, object]:
    """The arguments that the v1 ids set, at their v0 (field) defaults."""
    fields = {f.name: f.default for f in dataclasses.fields(EnvArguments)}
    return {name: fields[name] for name in VERSIONS["v1"]}


VARIANTS = {
    "v1 (exact model, geodesic distance)": {},
    "paper model, geodesic distance": {"model": "paper"},
    "v0 arguments (paper model, chart distance)": _v0_defaults(),
}


def _make(kwargs: dict[str, object], objects: int) -> gym.vector.VectorEnv:
    env = gym.make_vec("RollingContact-Random-v1", num_envs=BATCH, random_objects=objects, **kwargs)
    env.reset(seed=0)
    return env


def _rate(env: gym.vector.VectorEnv, actions: np.ndarray) -> float:
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return actions.shape[0] * BATCH / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=60, help="vector steps per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--output", default=None, help="write the Markdown report here")
    args = parser.parse_args()
    load_before = os.getloadavg()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (args.steps, BATCH, 3)).astype(np.float32)
    rows = []
    for variant, kwargs in VARIANTS.items():
        envs = {k: _make(kwargs, k) for k in (1, 64)}
        for env in envs.values():  # warm-up: compilation of the bank kernels
            _rate(env, actions[:5])
        best = {k: 0.0 for k in envs}
        for _ in range(args.repeats):
            for k, env in envs.items():
                best[k] = max(best[k], _rate(env, actions))
        rows.append((variant, best[1], best[64], best[64] / best[1]))
        for env in envs.values():
            env.close()
    load_after = os.getloadavg()
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Multi-object engine: K = 64 surfaces vs K = 1 at B = 4096",
        "",
        f"- command: `python benchmarks/bench_multi_object.py {' '.join(sys.argv[1:])}`",
        f"- date: {now}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; load average before "
        f"{', '.join(f'{x:.2f}' for x in load_before)}, after "
        f"{', '.join(f'{x:.2f}' for x in load_after)}",
        f"- {args.steps} vector steps x {args.repeats} repeats, interleaved, best repeat; "
        "`RollingContact-Random-v1` with the row's arguments, `random_objects` = 1 or 64",
        "",
        "| env | K = 1 (env-steps/s) | K = 64 (env-steps/s) | K = 64 / K = 1 |",
        "| --- | ---: | ---: | ---: |",
    ]
    for variant, one, many, ratio in rows:
        lines.append(f"| {variant} | {one:,.0f} | {many:,.0f} | {ratio:.2f}x |")
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output:
        with open(args.output, "w") as handle:
            handle.write(report)


if __name__ == "__main__":
    main()
