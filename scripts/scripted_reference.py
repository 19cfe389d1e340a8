"""Held success and reach rate of the scripted model-based controller (the reference row).

Runs :class:`agents.scripted.ScriptedController` on the native batched env of the chosen
id version (``--version``, default ``v1``: the exact model; ``v0``: the paper model) with
``terminate_on_success=False`` and the registered episode length (200 steps), one episode
per sub-env, for every task and object, and reports per cell:

- **held**: every task term within tolerance at the last step of the episode;
- **reach**: within tolerance at some step; time to reach (steps, median and max over the
  episodes that reach) and time in tolerance (fraction of the steps);
- both at the env's tolerance (``goal_tolerance``, default 1 cm on every term, the spin as
  ``R_s * spin``; the env's own ``is_success``) and at the tight (v1) tier of issue 13 (5 mm
  on the object, 0.3 rad on the sphere, 0.2 rad of spin; ``--object-tol``, ``--sphere-tol``,
  ``--spin-tol``), which :func:`within_tolerances` checks on the per-term distances the env
  reports in its info (so it follows whatever object metric the env uses: the chart metric
  today, the geodesic on X once the v1 distances land; the controller itself steers the
  chart coordinates to the goal's and never reads these distances);
- episodes that ended early (left the surface or met the singularity).

Once the env takes the three tolerances itself, :func:`within_tolerances` is the env's
``is_success`` at those arguments and can be replaced by it.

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(REPO))

from agents.scripted import ScriptedController  # noqa: E402
from rolling_env.envs import RollingContactSB3VecEnv  # noqa: E402
from rolling_env.envs.registration import MAX_EPISODE_STEPS, VERSIONS  # noqa: E402

OBJECTS = ("carrot", "banana", "egg")
TASKS = ("object", "contacts", "full")


@dataclass(frozen=True)
class Tolerances:
    """Per-term goal tolerances (the tight / v1 tier of issue 13 by default).

    :param object_m: object contact, metres on the surface (the env's ``distance_object``).
    :param sphere_rad: sphere contact, radians on the sphere (``distance_sphere / R_s``).
    :param spin_rad: spin, radians (``spin_error``).
    """

    object_m: float = 0.005
    sphere_rad: float = 0.3
    spin_rad: float = 0.2

    def describe(self) -> str:
        return (
            f"{self.object_m * 1e3:g} mm object, {self.sphere_rad:g} rad sphere, "
            f"{self.spin_rad:g} rad spin"
        )


TIGHT = Tolerances()


def within_tolerances(
    info: dict[str, Any], task: str, sphere_radius: float, tolerances: Tolerances = TIGHT
) -> bool:
    """Whether one step's info is within ``tolerances`` on the terms ``task`` uses.

    :param info: a step's info (``distance_object``, ``distance_sphere`` in metres,
        ``spin_error`` in radians).
    :param task: "object", "contacts" or "full".
    :param sphere_radius: ``R_s`` (metres): converts the sphere distance to radians.
    """
    ok = info["distance_object"] <= tolerances.object_m
    if task in ("contacts", "full"):
        ok = ok and info["distance_sphere"] <= tolerances.sphere_rad * sphere_radius
    if task == "full":
        ok = ok and info["spin_error"] <= tolerances.spin_rad
    return bool(ok)


def run_cell(
    object_name: str,
    task: str,
    n_episodes: int,
    seed: int,
    env_kwargs: dict[str, Any],
    tolerances: Tolerances = TIGHT,
) -> dict[str, Any]:
    """One episode per sub-env; per-step success at both tiers, recorded until each ends.

    :param env_kwargs: further env arguments (e.g. ``VERSIONS["v1"]``: ``model="exact"``).
    :param tolerances: the tight tier (checked by :func:`within_tolerances`).
    """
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
            success["tight"][t, i] = within_tolerances(info, task, sphere_radius, tolerances)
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
    parser.add_argument(
        "--version", default="v1", choices=sorted(VERSIONS), help="env id version (model)"
    )
    parser.add_argument("--object-tol", type=float, default=TIGHT.object_m, help="metres")
    parser.add_argument("--sphere-tol", type=float, default=TIGHT.sphere_rad, help="radians")
    parser.add_argument("--spin-tol", type=float, default=TIGHT.spin_rad, help="radians")
    parser.add_argument("--out", type=Path, help="also write the report to this file")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    tolerances = Tolerances(args.object_tol, args.sphere_tol, args.spin_tol)
    if not all(value > 0 for value in (args.object_tol, args.sphere_tol, args.spin_tol)):
        parser.error(f"tolerances must be > 0, got {tolerances.describe()}")
    env_kwargs = {"slip": args.slip, **VERSIONS[args.version]}
    started = time.perf_counter()
    results = {}
    for task in args.tasks:
        for name in args.objects:
            results[(task, name)] = run_cell(
                name, task, args.episodes, args.seed, env_kwargs, tolerances
            )
            print(f"{task}/{name}: {results[(task, name)]}", file=sys.stderr, flush=True)
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    header = (
        f"Scripted reference, commit {_commit()}, env version {args.version} "
        f"({VERSIONS[args.version]}), seed {args.seed}, "
        f"{MAX_EPISODE_STEPS}-step episodes, terminate_on_success=False, slip={args.slip}; "
        f"tight tier: {tolerances.describe()}; {platform.node()}, load {load[0]:.1f}, "
        f"{time.perf_counter() - started:.0f} s wall.\n\n"
    )
    report = header + markdown(results)
    print(report)
    if args.out is not None:
        args.out.write_text(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
