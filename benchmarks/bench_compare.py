"""Before/after speed of the envs in one process: a base checkout against this tree.

The base checkout's ``rolling_env`` is copied to a temporary directory as the package
``rolling_env_base`` (imports renamed, its Gymnasium ids prefixed ``Base``), so both versions
run in the same interpreter and their measurements can be interleaved: machine load then
slows both alike, and the ratios (this tree / base, env / ``Pendulum-v1``) are meaningful on
a shared machine. Best of the repeats.

Usage::

    git worktree add /tmp/base <base-commit>   # or: git archive <base> | tar -x -C /tmp/base
    python benchmarks/bench_compare.py --base /tmp/base [--repeats 7] [--output FILE]
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import rolling_env  # noqa: F401 - registers this tree's ids

OBJECT = "carrot"


def import_base(base: Path) -> Any:
    """The base checkout's package, imported as ``rolling_env_base``."""
    target = Path(tempfile.mkdtemp(prefix="rolling_env_base_")) / "rolling_env_base"
    shutil.copytree(base / "rolling_env", target, ignore=shutil.ignore_patterns("__pycache__"))
    for path in target.rglob("*.py"):
        text = re.sub(r"\brolling_env\b", "rolling_env_base", path.read_text())
        if path.name == "registration.py":
            text = text.replace('"RollingContact": (', '"BaseRollingContact": (')
            text = text.replace('"RollingContactGoal": (', '"BaseRollingContactGoal": (')
        path.write_text(text)
    sys.path.insert(0, str(target.parent))
    import importlib

    return importlib.import_module("rolling_env_base")


def single_runner(env_id: str, n_steps: int, **kwargs: Any) -> Callable[[], float]:
    """Steps/s of ``n_steps`` pre-generated actions through ``gymnasium.make(env_id)``."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_steps)]

    def run() -> float:
        start = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return n_steps / (time.perf_counter() - start)

    run()  # warm-up (JIT caches, first-call checks)
    return run


def vector_runner(cls: Any, size: int, goal: bool, n_steps: int) -> Callable[[], float]:
    """Env-steps/s of a batched env at steady-state autoresets (one episode length first)."""
    env = cls(size, goal_conditioned=goal, seed=0, object=OBJECT)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (n_steps, size, 3)).astype(np.float32)
    for i in range(200):
        env.step(actions[i % n_steps])

    def run() -> float:
        start = time.perf_counter()
        for batch in actions:
            env.step(batch)
        return n_steps * size / (time.perf_counter() - start)

    return run


def best(runners: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """Best rate of each runner over ``repeats`` interleaved rounds."""
    rates = dict.fromkeys(runners, 0.0)
    for _ in range(repeats):
        for name, run in runners.items():
            rates[name] = max(rates[name], run())
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--base", required=True, type=Path, help="checkout of the base commit")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--output", help="also write the Markdown report to this file")
    args = parser.parse_args()
    base = import_base(args.base)
    load = os.getloadavg()
    lines = [
        "# Environment speed: base vs this tree (one process, interleaved)",
        "",
        f"- command: `{' '.join(['python benchmarks/bench_compare.py', *sys.argv[1:]])}`",
        f"- date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
        f"- machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, numpy {np.__version__}, gymnasium {gym.__version__}",
        f"- load average at start (1/5/15 min): {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} "
        "(shared machine; both versions run interleaved in one process)",
        "",
        "## Single env through gymnasium.make (steps/s, best of the rounds)",
        "",
        "| env | base | this tree | this / base | base / Pendulum | this / Pendulum |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    single = {"Pendulum-v1": single_runner("Pendulum-v1", 10_000)}
    cases = {"Box (task=contacts)": ("", {}), "Goal (task=contacts)": ("Goal", {})}
    for label, (goal, kwargs) in cases.items():
        single[f"base {label}"] = single_runner(
            f"BaseRollingContact{goal}-Carrot-v0", 10_000, **kwargs
        )
        single[f"new {label}"] = single_runner(f"RollingContact{goal}-Carrot-v0", 10_000, **kwargs)
    rates = best(single, args.repeats)
    pendulum = rates["Pendulum-v1"]
    for label in cases:
        old, new = rates[f"base {label}"], rates[f"new {label}"]
        lines.append(
            f"| {label} | {old:,.0f} | {new:,.0f} | {new / old:.2f} | {old / pendulum:.2f} | "
            f"{new / pendulum:.2f} |"
        )
    lines.append(f"| Pendulum-v1 | {pendulum:,.0f} | | | | |")
    lines += [
        "",
        "## Native batched env (RollingContactVectorEnv, task=contacts, env-steps/s)",
        "",
        "| observation | B | base | this tree | this / base |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    from rolling_env.envs import RollingContactVectorEnv as New

    Old = base.envs.RollingContactVectorEnv
    for size, goal in ((1, False), (64, False), (4096, False), (4096, True)):
        steps = 2000 if size == 1 else (200 if size == 64 else 40)
        runners = {"old": vector_runner(Old, size, goal, steps)}
        runners["new"] = vector_runner(New, size, goal, steps)
        rates = best(runners, args.repeats)
        variant = "Dict" if goal else "Box"
        lines.append(
            f"| {variant} | {size} | {rates['old']:,.0f} | {rates['new']:,.0f} | "
            f"{rates['new'] / rates['old']:.2f} |"
        )
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output:
        Path(args.output).write_text(report)


if __name__ == "__main__":
    main()
