"""Held success and reach rate of the scripted model-based controller (the reference row).

Runs :class:`agents.scripted.ScriptedController` on the native batched env with
``terminate_on_success=False`` and the registered episode length (200 steps), one episode
per sub-env, for every task and object, and reports per cell:

- **held**: every task term within tolerance at the last step of the episode;
- **reach**: within tolerance at some step; time to reach (steps, median and max over the
  episodes that reach) and time in tolerance (fraction of the steps);
- both at the env's tolerance (``goal_tolerance``, default 1 cm on every term, the spin as
  ``R_s * spin``) and at the tight tier of issue 13 (5 mm on the object, 0.3 rad on the
  sphere, 0.2 rad of spin), which the script checks on the distances the env reports;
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

from agents.scripted import ScriptedController  # noqa: E402
from rolling_env.envs import RollingContactSB3VecEnv  # noqa: E402
from rolling_env.envs.registration import MAX_EPISODE_STEPS  # noqa: E402

OBJECTS = ("carrot", "banana", "egg")
TASKS = ("object", "contacts", "full")
TIGHT_OBJECT = 0.005
"""Tight tier: object-contact tolerance (metres)."""
TIGHT_SPHERE_ANGLE = 0.3
"""Tight tier: sphere-contact tolerance (radians on the sphere)."""
TIGHT_SPIN = 0.2
"""Tight tier: spin tolerance (radians)."""


def tight_success(info: dict[str, Any], task: str, sphere_radius: float) -> bool:
    """The tight tier on one step's info (the terms the task uses)."""
    ok = info["distance_object"] <= TIGHT_OBJECT
    if task in ("contacts", "full"):
        ok = ok and info["distance_sphere"] <= TIGHT_SPHERE_ANGLE * sphere_radius
    if task == "full":
        ok = ok and info["spin_error"] <= TIGHT_SPIN
    return bool(ok)


def run_cell(
    object_name: str, task: str, n_episodes: int, seed: int, env_kwargs: dict[str, Any]
) -> dict[str, Any]:
    """One episode per sub-env; per-step success at both tiers, recorded until each ends."""
    venv = RollingContactSB3VecEnv(
        n_episodes,
        seed=seed,
        object=object_name,
        task=task,
        terminate_on_success=False,
        **env_kwargs,
    )
    controller = ScriptedController.for_vec_env(venv)
    sphere_radius = venv.engine.config.sphere_radius
    venv.reset()
    steps = MAX_EPISODE_STEPS
    success = {tier: np.zeros((steps, n_episodes), bool) for tier in ("env", "tight")}
    length = np.zeros(n_episodes, int)
    ended_early = np.zeros(n_episodes, bool)
    running = np.ones(n_episodes, bool)
    for t in range(steps):
        actions, _ = controller.predict(None)
        _, _, dones, infos = venv.step(actions)
        for i in np.flatnonzero(running):
            info = infos[i]
            success["env"][t, i] = bool(info["is_success"])
            success["tight"][t, i] = tight_success(info, task, sphere_radius)
            if dones[i]:
                running[i] = False
                length[i] = t + 1
                ended_early[i] = not info.get("TimeLimit.truncated", False)
    venv.close()
    result: dict[str, Any] = {"episodes": n_episodes, "ended_early": float(ended_early.mean())}
    last = length - 1
    for tier, hits in success.items():
        reached = hits.any(axis=0)
        first = np.argmax(hits, axis=0) + 1
        result[tier] = {
            "held": float(hits[last, np.arange(n_episodes)].mean()),
            "reach": float(reached.mean()),
            "time_to_reach_median": float(np.median(first[reached])) if reached.any() else None,
            "time_to_reach_max": int(first[reached].max()) if reached.any() else None,
            "time_in_tolerance": float((hits.sum(axis=0) / length).mean()),
        }
    return result


def markdown(results: dict[tuple[str, str], dict[str, Any]]) -> str:
    """One row per task and object: held / reach at both tiers, times, early ends."""
    lines = [
        "| task | object | episodes | held (env tol.) | reach (env tol.) | held (tight) "
        "| reach (tight) | steps to reach, tight (median / max) | time in tol., tight "
        "| ended early |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (task, name), r in results.items():
        env, tight = r["env"], r["tight"]
        times = (
            f"{tight['time_to_reach_median']:.0f} / {tight['time_to_reach_max']}"
            if tight["time_to_reach_median"] is not None
            else "—"
        )
        lines.append(
            f"| {task} | {name} | {r['episodes']} | {env['held']:.3f} | {env['reach']:.3f} "
            f"| {tight['held']:.3f} | {tight['reach']:.3f} | {times} "
            f"| {tight['time_in_tolerance']:.2f} | {r['ended_early']:.3f} |"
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
    parser.add_argument("--out", type=Path, help="also write the report to this file")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    started = time.perf_counter()
    results = {}
    for task in args.tasks:
        for name in args.objects:
            results[(task, name)] = run_cell(
                name, task, args.episodes, args.seed, {"slip": args.slip}
            )
            print(f"{task}/{name}: {results[(task, name)]}", file=sys.stderr, flush=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    header = (
        f"Scripted reference, commit {_commit()}, seed {args.seed}, "
        f"{MAX_EPISODE_STEPS}-step episodes, terminate_on_success=False, slip={args.slip}; "
        f"tight tier: {TIGHT_OBJECT * 1e3:g} mm object, {TIGHT_SPHERE_ANGLE} rad sphere, "
        f"{TIGHT_SPIN} rad spin; {platform.node()}, load {load[0]:.1f}, "
        f"{time.perf_counter() - started:.0f} s wall.\n\n"
    )
    report = header + markdown(results)
    print(report)
    if args.out is not None:
        args.out.write_text(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
