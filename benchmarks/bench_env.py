"""Speed of the rolling-contact environments, as ratios against references in the same run.

Three measurements (each repeated, best of the repeats reported, references interleaved
with the measured env so that machine load affects both alike):

1. single env through ``gymnasium.make`` (with its wrappers) vs ``Pendulum-v1``, with
   pre-generated actions;
2. the native batched env (``RollingContactVectorEnv``) at several batch sizes, with the
   kinematics' batched RK4 step alone as the reference (the env's overhead over the
   integration), target >= 2e6 env-steps/s at B = 4096;
3. the batched env with ``model="exact"`` vs ``model="paper"`` at B = 4096 (target
   >= 1e6 env-steps/s exact; ``--models-only`` runs just this), and the v1 env's geodesic
   vs chart object distance, step and reset (``--distances-only`` runs just that);
4. SB3 PPO training throughput with ``RollingContactSB3VecEnv`` vs ``DummyVecEnv`` of
   single envs at equal ``n_envs``.

Usage::

    python benchmarks/bench_env.py            # full run, a few minutes
    python benchmarks/bench_env.py --quick    # smaller counts, under a minute
    python benchmarks/bench_env.py --output benchmarks/results/env.md
    python benchmarks/bench_env.py --learnability   # + PPO on task="object", 3 objects
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import rolling_env  # noqa: F401 - registers the ids

OBJECT = "carrot"


def _best_rate(run: Callable[[], int], repeats: int) -> float:
    """Best steps-per-second of ``repeats`` calls of ``run`` (which returns its step count)."""
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        steps = run()
        best = max(best, steps / (time.perf_counter() - start))
    return best


def _single_env_runner(env_id: str, n_steps: int, **kwargs: object) -> Callable[[], int]:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n_steps)]
    for action in actions[:100]:  # warm-up (JIT caches, first-call checks)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    def run() -> int:
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return n_steps

    return run


def bench_single(n_steps: int, repeats: int) -> list[tuple[str, float, float, float]]:
    """Rows ``(name, steps/s, Pendulum-v1 steps/s interleaved with it, ratio)``."""
    pendulum = _single_env_runner("Pendulum-v1", n_steps)
    candidates = {
        "RollingContact-Carrot-v0 (task=object)": _single_env_runner(
            "RollingContact-Carrot-v0", n_steps, task="object"
        ),
        "RollingContact-Carrot-v0 (task=contacts)": _single_env_runner(
            "RollingContact-Carrot-v0", n_steps
        ),
        "RollingContact-Carrot-v0 (task=full, slip)": _single_env_runner(
            "RollingContact-Carrot-v0", n_steps, task="full", slip=True
        ),
        "RollingContactGoal-Carrot-v0 (task=contacts)": _single_env_runner(
            "RollingContactGoal-Carrot-v0", n_steps
        ),
        "RollingContact-Carrot-v1 (exact model, task=object)": _single_env_runner(
            "RollingContact-Carrot-v1", n_steps, task="object"
        ),
        "RollingContact-Carrot-v1 (exact model, task=contacts)": _single_env_runner(
            "RollingContact-Carrot-v1", n_steps
        ),
    }
    rows = []
    for name, runner in candidates.items():
        # interleave: reference, candidate, reference, candidate, ...
        ref, rate = 0.0, 0.0
        for _ in range(repeats):
            ref = max(ref, _best_rate(pendulum, 1))
            rate = max(rate, _best_rate(runner, 1))
        rows.append((name, rate, ref, rate / ref))
    return rows


def bench_batched(
    cases: list[tuple[int, bool]], n_steps: int, repeats: int
) -> list[tuple[str, int, float, float, float]]:
    """Rows ``(variant, B, env-steps/s, RK4-only state-steps/s, env / RK4)``.

    Each env first runs one episode length (200 steps) so that the timed steps include
    the steady-state rate of autoresets. The reference is the public, argument-checking
    :func:`rolling_env.kinematics.rk4_step_pose` on the same batch.
    """
    from rolling_env.envs import RollingContactVectorEnv
    from rolling_env.kinematics import rk4_step_pose

    rows = []
    for size, goal_conditioned in cases:
        env = RollingContactVectorEnv(
            size, goal_conditioned=goal_conditioned, seed=0, object=OBJECT
        )
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, (n_steps, size, 3)).astype(np.float32)
        for i in range(200):
            env.step(actions[i % n_steps])
        cfg = env.engine.config
        poses = env.engine.poses.copy()
        out = np.empty_like(poses)
        omega = actions[0].astype(np.float64) * cfg.max_angular_speed
        args = (cfg.surface, cfg.sphere_radius, cfg.control_dt, cfg.substeps)
        rk4_step_pose(poses, omega, *args, None, out, check_range=False)

        def run_env(env=env, actions=actions) -> int:
            for batch in actions:
                env.step(batch)
            return len(actions) * batch.shape[0]

        def run_rk4(poses=poses, omega=omega, out=out, args=args, size=size) -> int:
            for _ in range(n_steps):
                rk4_step_pose(poses, omega, *args, None, out, check_range=False)
            return n_steps * size

        env_rate, rk4_rate = 0.0, 0.0
        for _ in range(repeats):
            env_rate = max(env_rate, _best_rate(run_env, 1))
            rk4_rate = max(rk4_rate, _best_rate(run_rk4, 1))
        variant = "Dict (goal-conditioned)" if goal_conditioned else "Box"
        rows.append((variant, size, env_rate, rk4_rate, env_rate / rk4_rate))
    return rows


def _stepping_runner(env: gym.vector.VectorEnv, size: int, n_steps: int) -> Callable[[], int]:
    """A timed loop of ``n_steps`` batched steps of ``env`` (fixed random actions), after one
    episode length (200 steps) of warm-up so that it includes steady-state autoresets."""
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (n_steps, size, 3)).astype(np.float32)
    for i in range(200):
        env.step(actions[i % n_steps])

    def run() -> int:
        for batch in actions:
            env.step(batch)
        return n_steps * size

    return run


def bench_models(
    size: int, n_steps: int, repeats: int, objects: tuple[str, ...] = ("carrot", "banana", "egg")
) -> list[tuple[str, float, float, float]]:
    """Rows ``(object, exact env-steps/s, paper env-steps/s, exact / paper)`` at B = ``size``.

    Both models' batched Box envs (task ``contacts``) on the same object and actions, timed
    interleaved (paper, exact, paper, exact, ...) after one episode length of warm-up so the
    timed steps include steady-state autoresets; best of ``repeats``.
    """
    from rolling_env.envs import RollingContactVectorEnv

    rows = []
    for obj in objects:
        runners = {}
        for model in ("paper", "exact"):
            env = RollingContactVectorEnv(size, seed=0, object=obj, model=model)
            runners[model] = _stepping_runner(env, size, n_steps)
        rates = {"paper": 0.0, "exact": 0.0}
        for _ in range(repeats):
            for model, run in runners.items():
                rates[model] = max(rates[model], _best_rate(run, 1))
        rows.append((obj, rates["exact"], rates["paper"], rates["exact"] / rates["paper"]))
    return rows


def model_lines(size: int, n_steps: int, repeats: int) -> list[str]:
    """The Markdown section of :func:`bench_models`."""
    lines = [
        "",
        f"## Exact vs paper model: batched Box env at B = {size} (same run, interleaved)",
        "",
        f"Task `contacts`, steady-state autoresets, best of {repeats} repeats of {n_steps} "
        f"steps; load average (1 min) before this section: {os.getloadavg()[0]:.2f}. "
        'Target: >= 1e6 env-steps/s with `model="exact"` (the v1 ids).',
        "",
        "| object | exact env-steps/s | paper env-steps/s | exact / paper |",
        "| --- | ---: | ---: | ---: |",
    ]
    for obj, exact_rate, paper_rate, ratio in bench_models(size, n_steps, repeats):
        lines.append(f"| {obj} | {exact_rate:,.0f} | {paper_rate:,.0f} | {ratio:.2f} |")
    return lines


def bench_distances(
    size: int, n_steps: int, repeats: int, objects: tuple[str, ...] = ("carrot", "egg")
) -> list[tuple[str, str, float, float, float, float]]:
    """Rows ``(object, phase, chart rate, geodesic rate, geodesic / chart, -)`` at B = ``size``.

    The v1 batched Box env (task ``contacts``, exact model) with the object term of the
    straight-skeleton chart metric vs the geodesic table, timed interleaved: ``step``
    (env-steps/s, steady-state autoresets included) and ``reset`` (full-batch resets/s,
    rows/s: sampling ahead, poses, observation).
    """
    from rolling_env.envs import RollingContactVectorEnv
    from rolling_env.envs.registration import VERSIONS

    rows = []
    for obj in objects:
        runners: dict[str, dict[str, Callable[[], int]]] = {"step": {}, "reset": {}}
        for kind in ("chart", "geodesic"):
            kwargs = {**VERSIONS["v1"], "object": obj, "object_distance": kind}
            env = RollingContactVectorEnv(size, seed=0, **kwargs)
            step = _stepping_runner(env, size, n_steps)

            def reset(env=env, size=size) -> int:
                for k in range(5):
                    env.reset(seed=k)
                return 5 * size

            runners["step"][kind], runners["reset"][kind] = step, reset
        for phase, pair in runners.items():
            rates = {"chart": 0.0, "geodesic": 0.0}
            for _ in range(repeats):
                for kind, run in pair.items():
                    rates[kind] = max(rates[kind], _best_rate(run, 1))
            ratio = rates["geodesic"] / rates["chart"]
            rows.append((obj, phase, rates["chart"], rates["geodesic"], ratio, 0.0))
    return rows


def distance_lines(size: int, n_steps: int, repeats: int) -> list[str]:
    """The Markdown section of :func:`bench_distances`."""
    lines = [
        "",
        f"## Geodesic vs chart object distance: v1 batched Box env at B = {size}",
        "",
        f"Task `contacts`, exact model; best of {repeats} interleaved repeats ({n_steps} steps; "
        f"5 full-batch resets); load average (1 min) before this section: "
        f"{os.getloadavg()[0]:.2f}.",
        "",
        "| object | phase | chart rows/s | geodesic rows/s | geodesic / chart |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    for obj, phase, chart, geodesic, ratio, _ in bench_distances(size, n_steps, repeats):
        lines.append(f"| {obj} | {phase} | {chart:,.0f} | {geodesic:,.0f} | {ratio:.2f} |")
    return lines


def bench_ppo(n_envs: int, total_steps: int) -> list[tuple[str, float, float]]:
    """Rows ``(vec env, PPO env-steps/s, ratio to DummyVecEnv)`` at ``n_envs`` sub-envs.

    Same PPO settings for both (``n_steps=256, batch_size=256, n_epochs=5``), so the
    difference is the cost of stepping the envs.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from rolling_env.envs import RollingContactSB3VecEnv

    torch.set_num_threads(1)
    kwargs = {"object": OBJECT, "task": "object"}
    makers = {
        "DummyVecEnv of gymnasium.make envs": lambda: make_vec_env(
            "RollingContact-Carrot-v0", n_envs=n_envs, seed=0, env_kwargs={"task": "object"}
        ),
        "RollingContactSB3VecEnv (native batched)": lambda: RollingContactSB3VecEnv(
            n_envs, seed=0, **kwargs
        ),
    }
    rates = {}
    for name, make in makers.items():
        venv = make()
        model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=5, seed=0)
        model.learn(n_envs * 256)  # warm-up: one rollout + update
        start = time.perf_counter()
        model.learn(total_steps, reset_num_timesteps=False)
        rates[name] = total_steps / (time.perf_counter() - start)
        venv.close()
    reference = rates["DummyVecEnv of gymnasium.make envs"]
    return [(name, rate, rate / reference) for name, rate in rates.items()]


def learnability(objects: list[str], total_steps: int) -> list[str]:
    """Defaults sanity check: PPO on the batched env learns ``task="object"`` per object.

    16 sub-envs, ``n_steps=256, batch_size=256, n_epochs=5, gamma=0.98``, VecNormalize on
    rewards only, seed 0; then 50 deterministic test episodes with single envs (seeds
    1000-1049): success at the end of the episode. Returns Markdown table rows.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from rolling_env.envs import RollingContactSB3VecEnv

    torch.set_num_threads(1)
    rows = []
    for name in objects:
        venv = VecNormalize(
            VecMonitor(RollingContactSB3VecEnv(16, seed=0, object=name, task="object")),
            norm_obs=False,
            norm_reward=True,
        )
        model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=5, gamma=0.98, seed=0)
        start = time.perf_counter()
        model.learn(total_steps)
        wall = time.perf_counter() - start
        env = gym.make(f"RollingContact-{name.capitalize()}-v0", task="object")
        final, distances = [], []
        for episode in range(50):
            obs, info = env.reset(seed=1000 + episode)
            for _ in range(200):
                action, _ = model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    break
            final.append(bool(info["is_success"]) and not terminated)
            distances.append(info["distance"])
        rows.append(
            f"| {name} | {total_steps:,} | {wall:.0f} | {np.mean(final):.2f} | "
            f"{1000 * np.median(distances):.1f} |"
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller counts (< 1 min)")
    parser.add_argument("--output", help="also write the Markdown report to this file")
    parser.add_argument("--skip-ppo", action="store_true", help="skip the SB3 PPO comparison")
    parser.add_argument(
        "--models-only",
        action="store_true",
        help="only the exact vs paper model comparison at B = 4096",
    )
    parser.add_argument(
        "--models-and-single",
        action="store_true",
        help="only the exact vs paper comparison and the single envs (issue 11's figures)",
    )
    parser.add_argument(
        "--learnability",
        action="store_true",
        help="also train PPO on task='object' for each built-in object (a few minutes)",
    )
    parser.add_argument(
        "--distances-only",
        action="store_true",
        help="only the geodesic vs chart object distance comparison at B = 4096",
    )
    args = parser.parse_args()
    single_steps, repeats = (5_000, 2) if args.quick else (30_000, 3)
    batch_steps = 10 if args.quick else 40
    ppo_sizes, ppo_rollouts = ([16], 2) if args.quick else ([16, 64], 6)

    lines = [
        "# Environment benchmarks",
        "",
        f"- command: `{' '.join(['python benchmarks/bench_env.py', *sys.argv[1:]])}`",
        f"- date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
        f"- machine: {platform.processor() or platform.machine()}, {platform.system()}, "
        f"Python {platform.python_version()}, numpy {np.__version__}, "
        f"gymnasium {gym.__version__}",
        f"- load average at start (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs "
        "(shared machine: other jobs slow the measured env and its reference alike)",
        f"- object: built-in {OBJECT!r}, default env arguments unless stated",
    ]
    if args.distances_only:
        lines += distance_lines(4096, batch_steps, repeats + 2)
        _write("\n".join(lines) + "\n", args.output)
        return
    lines += model_lines(4096, batch_steps, repeats + 2)
    lines += distance_lines(4096, batch_steps, repeats + 2)
    if args.models_only:
        _write("\n".join(lines) + "\n", args.output)
        return
    lines += [
        "",
        "## Single env through gymnasium.make vs Pendulum-v1 (same run, interleaved)",
        "",
        "| env | steps/s | Pendulum-v1 steps/s (interleaved) | ratio |",
        "| --- | ---: | ---: | ---: |",
    ]
    for name, rate, ref, ratio in bench_single(single_steps, repeats):
        lines.append(f"| {name} | {rate:,.0f} | {ref:,.0f} | {ratio:.2f} |")
    if args.models_and_single:
        _write("\n".join(lines) + "\n", args.output)
        return
    lines += [
        "",
        "## Native batched env (RollingContactVectorEnv) vs its RK4 step alone",
        "",
        "Task `contacts` (default), next-step autoreset included at its steady-state rate; "
        "best of 5 repeats. The RK4 column is the public `rk4_step_pose` (argument checks, "
        "contact terms computed afresh) on the same batch.",
        "",
        "| observation | B | env-steps/s | RK4-only state-steps/s | env / RK4 |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    cases = [(1, False), (64, False), (1024, False), (4096, False), (4096, True)]
    for variant, size, env_rate, rk4_rate, ratio in bench_batched(cases, batch_steps, 5):
        lines.append(f"| {variant} | {size} | {env_rate:,.0f} | {rk4_rate:,.0f} | {ratio:.2f} |")
    if not args.skip_ppo:
        lines += [
            "",
            "## SB3 PPO training throughput at equal n_envs, torch threads = 1",
            "",
            "| n_envs | vec env | env-steps/s | ratio to DummyVecEnv |",
            "| ---: | --- | ---: | ---: |",
        ]
        for n_envs in ppo_sizes:
            for name, rate, ratio in bench_ppo(n_envs, n_envs * 256 * ppo_rollouts):
                lines.append(f"| {n_envs} | {name} | {rate:,.0f} | {ratio:.2f} |")
    if args.learnability:
        lines += [
            "",
            "## Learnability of the defaults: PPO on task='object' (batched env, 16 envs)",
            "",
            "| object | env steps | wall s | success at episode end | median final distance mm |",
            "| --- | ---: | ---: | ---: | ---: |",
            *learnability(["carrot", "banana", "egg"], 150_000),
        ]
    _write("\n".join(lines) + "\n", args.output)


def _write(report: str, output: str | None) -> None:
    print(report)
    if output:
        with open(output, "w") as handle:
            handle.write(report)


if __name__ == "__main__":
    main()
