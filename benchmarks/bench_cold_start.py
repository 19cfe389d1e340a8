"""Cold start: a fresh install's first ``gym.make`` + ``reset`` + ``step``, in fresh processes.

Each measurement runs a new interpreter with its own empty numba cache
(``NUMBA_CACHE_DIR``) and empty fit cache (``ROLLING_ENV_CACHE_DIR``), which is what a
fresh install sees, and reports wall and CPU seconds of ``import rolling_env``, the first
``gym.make``, ``reset`` and ``step``, and how much of it numba spent compiling (numba's
compile events; with ``--breakdown`` the kernels that took longest). Then a second process
on the same (now filled) caches: the warm start. Then ``gym.make`` of
``RollingContact-Random-v1`` on empty caches (the 64 shapes of its bank). The machine's
load average is printed with every run: on a shared machine the wall times follow it, the
CPU seconds much less.

Usage::

    python benchmarks/bench_cold_start.py [--repeats 3] [--breakdown] [--skip-random]
    python benchmarks/bench_cold_start.py --source /tmp/base   # another checkout's package
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from typing import Any

from machine import cpu_model  # benchmarks/ is the script's folder

CHILD = r"""
import json, os, sys, time
wall0, cpu0 = time.perf_counter(), time.process_time()
from numba.core import event

compiles = {}
stack = []

class Listener(event.Listener):
    def on_start(self, ev):
        stack.append([time.perf_counter(), 0.0])

    def on_end(self, ev):
        start, children = stack.pop()
        took = time.perf_counter() - start
        if stack:
            stack[-1][1] += took
        func = ev.data["dispatcher"].py_func
        name = func.__module__.rsplit(".", 1)[-1] + "." + func.__qualname__
        compiles[name] = compiles.get(name, 0.0) + took - children

event.register("numba:compile", Listener())
marks = []

def mark(what):
    marks.append((what, time.perf_counter() - wall0, time.process_time() - cpu0,
                  sum(compiles.values())))

import gymnasium as gym
import rolling_env
mark("import")
env = gym.make(sys.argv[1])
mark("make")
if sys.argv[2] == "step":
    env.reset(seed=0)
    mark("reset")
    env.step(env.action_space.sample())
    mark("step")
result = {"marks": marks, "compiles": sorted(compiles.items(), key=lambda kv: -kv[1])}
print("RESULT " + json.dumps(result))
"""


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} / {five:.2f} / {fifteen:.2f}"


def run_child(
    env_id: str, what: str, numba_dir: str, fit_dir: str, source: str | None
) -> dict[str, Any]:
    """One fresh interpreter; returns its marks (phase, wall s, CPU s, compile s cumulative)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_dir, ROLLING_ENV_CACHE_DIR=fit_dir)
    if source is not None:
        env["PYTHONPATH"] = source + os.pathsep + env.get("PYTHONPATH", "")
    load_before = _load()
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", CHILD, env_id, what],
        env=env,
        capture_output=True,
        text=True,
        check=False,
        cwd=fit_dir,  # not the checkout: its rolling_env/ would shadow --source
    )
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"child failed ({done.returncode}):\n{done.stderr[-3000:]}")
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
    result: dict[str, Any] = json.loads(line[len("RESULT ") :])
    result["process_seconds"] = elapsed
    result["load_before"], result["load_after"] = load_before, _load()
    result["stderr"] = [x for x in done.stderr.splitlines() if x.startswith("rolling_env:")]
    return result


def phases(result: dict[str, Any]) -> dict[str, tuple[float, float, float]]:
    """Per phase (import, make, reset, step, total): wall s, CPU s, compile s."""
    out: dict[str, tuple[float, float, float]] = {}
    previous = (0.0, 0.0, 0.0)
    for name, wall, cpu, compiled in result["marks"]:
        out[name] = (wall - previous[0], cpu - previous[1], compiled - previous[2])
        previous = (wall, cpu, compiled)
    out["total"] = previous
    return out


def describe(label: str, result: dict[str, Any]) -> str:
    parts = [
        f"{name} {wall:.2f} s (CPU {cpu:.2f}, compiling {compiled:.2f})"
        for name, (wall, cpu, compiled) in phases(result).items()
    ]
    load = f"load {result['load_before']} -> {result['load_after']}"
    return f"{label}: " + "; ".join(parts) + f"  [{load}]"


def machine() -> str:
    return f"{cpu_model()}, {os.cpu_count()} CPUs, Python {platform.python_version()}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="RollingContact-Carrot-v1")
    parser.add_argument("--random-id", default="RollingContact-Random-v1")
    parser.add_argument("--repeats", type=int, default=3, help="cold runs (fresh caches each)")
    parser.add_argument("--breakdown", action="store_true", help="the slowest compiles")
    parser.add_argument("--skip-random", action="store_true")
    parser.add_argument("--source", default=None, help="directory put first on PYTHONPATH")
    args = parser.parse_args()
    print(f"# {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {machine()}")
    if args.source:
        print(f"# package from {args.source}")
    totals = []
    with tempfile.TemporaryDirectory() as keep:
        for repeat in range(args.repeats):
            numba_dir = tempfile.mkdtemp(dir=keep)
            fit_dir = tempfile.mkdtemp(dir=keep)
            cold = run_child(args.env_id, "step", numba_dir, fit_dir, args.source)
            totals.append(phases(cold)["total"][0])
            print(describe(f"cold {repeat + 1} {args.env_id}", cold))
            for line in cold["stderr"]:
                print(f"    stderr: {line}")
            if args.breakdown:
                for name, seconds in cold["compiles"][:15]:
                    print(f"    {seconds:6.2f} s  {name}")
            warm = run_child(args.env_id, "step", numba_dir, fit_dir, args.source)
            print(describe(f"warm {repeat + 1} {args.env_id}", warm))
        if totals:
            print(f"cold total: median {statistics.median(totals):.2f} s of {len(totals)} runs")
        if not args.skip_random:
            numba_dir = tempfile.mkdtemp(dir=keep)
            fit_dir = tempfile.mkdtemp(dir=keep)
            cold = run_child(args.random_id, "make", numba_dir, fit_dir, args.source)
            print(describe(f"cold {args.random_id} make", cold))
            for line in cold["stderr"]:
                print(f"    stderr: {line}")
            warm = run_child(args.random_id, "make", numba_dir, fit_dir, args.source)
            print(describe(f"warm {args.random_id} make", warm))


if __name__ == "__main__":
    main()
