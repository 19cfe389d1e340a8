"""Held success and reach rate of the scripted model-based controller (the reference row).

Runs :class:`agents.scripted.ScriptedController` on the native batched env of the chosen
id version (``--version``, default ``v1``: the exact model; ``v0``: the paper model) with
``terminate_on_success=False`` and the registered episode length (200 steps), one episode
per sub-env, for every task and object, and reports per cell:

- **held**: every task term within tolerance at the last step of the episode;
- **reach**: within tolerance at some step; time to reach (steps, median and max over the
  episodes that reach) and time in tolerance (fraction of the steps);
- at the env's tolerance (its own ``is_success``; v1: the tight tier) and at both tiers of
  :data:`rolling_env.envs.arguments.TOLERANCE_TIERS` ("tight": 5 mm on the object, 0.3 rad
  on the sphere, 0.2 rad of spin; "loose": 10 mm, 1 rad, 1 rad), scored by
  :func:`agents.evaluation.run_episodes` from the per-term distances the env reports in its
  info (the controller itself steers the chart coordinates to the goal's and never reads
  these distances);
- episodes that ended early (left the surface or met the singularity).

::

    python scripts/scripted_reference.py --episodes 200 --seed 0 --out /tmp/scripted.md
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(REPO))

from agents.evaluation import run_episodes, summarize  # noqa: E402
from agents.scripted import ScriptedController  # noqa: E402
from rolling_env.envs import RollingContactSB3VecEnv  # noqa: E402
from rolling_env.envs.arguments import TOLERANCE_TIERS  # noqa: E402
from rolling_env.envs.registration import MAX_EPISODE_STEPS, VERSIONS  # noqa: E402

OBJECTS = ("carrot", "banana", "egg")
TASKS = ("object", "contacts", "full")


def run_cell(
    object_name: str, task: str, n_episodes: int, seed: int, env_kwargs: dict[str, Any]
) -> dict[str, Any]:
    """One episode per sub-env: held / reach / times at the env's tolerance and each tier.

    :param env_kwargs: further env arguments (e.g. ``VERSIONS["v1"]``: ``model="exact"``).
    :return: ``episodes``, ``ended_early`` (fraction) and, for ``"env"`` and every tier,
        :func:`agents.evaluation.summarize`'s success keys.
    """
    venv = RollingContactSB3VecEnv(
        n_episodes, object=object_name, task=task, terminate_on_success=False, **env_kwargs
    )
    records = run_episodes(ScriptedController.for_vec_env(venv), venv, n_episodes, seed=seed)
    venv.close()
    summary = summarize(records)
    result: dict[str, Any] = {
        "episodes": n_episodes,
        # without termination on success only leaving the surface ends an episode early
        "ended_early": float(np.mean([r.length < MAX_EPISODE_STEPS for r in records])),
        "env": summary,
        **summary["tiers"],
    }
    return result


def markdown(results: dict[tuple[str, str], dict[str, Any]]) -> str:
    """One row per task and object: held / reach at the env's tolerance and both tiers."""
    tiers = ("env", *TOLERANCE_TIERS)
    lines = [
        "| task | object | episodes | "
        + " | ".join(f"held ({t}) | reach ({t})" for t in tiers)
        + " | steps to reach, tight (median) | time in tol., tight | ended early |",
        "|---|---|---|" + "---|---|" * len(tiers) + "---|---|---|",
    ]
    for (task, name), r in results.items():
        tight = r["tight"]
        median = tight["time_to_reach_steps_median"]
        cells = " | ".join(f"{r[t]['success_rate']:.3f} | {r[t]['reach_rate']:.3f}" for t in tiers)
        lines.append(
            f"| {task} | {name} | {r['episodes']} | {cells} "
            f"| {'—' if median is None else f'{median:.0f}'} "
            f"| {tight['time_in_tolerance_mean']:.2f} | {r['ended_early']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        )
    except OSError:
        return "unknown"
    return out.stdout.strip() or "unknown"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes per cell")
    parser.add_argument("--seed", type=int, default=0, help="seed of starts and goals")
    parser.add_argument("--objects", nargs="+", default=list(OBJECTS))
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--slip", action="store_true", help="the slip variant (slip stays 0)")
    parser.add_argument(
        "--version", default="v1", choices=sorted(VERSIONS), help="env id version (model)"
    )
    parser.add_argument("--out", type=Path, help="also write the report to this file")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    env_kwargs = {"slip": args.slip, **VERSIONS[args.version]}
    started = time.perf_counter()
    results = {}
    for task in args.tasks:
        for name in args.objects:
            results[(task, name)] = run_cell(name, task, args.episodes, args.seed, env_kwargs)
            print(f"{task}/{name}: {results[(task, name)]}", file=sys.stderr, flush=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    header = (
        f"Scripted reference, commit {_commit()}, env version {args.version} "
        f"({VERSIONS[args.version]}), seed {args.seed}, "
        f"{MAX_EPISODE_STEPS}-step episodes, terminate_on_success=False, slip={args.slip}; "
        f"tiers: {TOLERANCE_TIERS}; {platform.node()}, load {load[0]:.1f}, "
        f"{time.perf_counter() - started:.0f} s wall.\n\n"
    )
    report = header + markdown(results)
    print(report)
    if args.out is not None:
        args.out.write_text(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
