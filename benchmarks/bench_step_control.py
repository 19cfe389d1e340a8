"""Error-controlled steps (``step_tolerance``) against fixed RK4 substeps, exact model.

Three tables, all in one process:

1. accuracy: contact error (metres, the stepper's norm: contact displacement on X plus
   ``2 R_s |dq|``) after 1 s (20 control steps of 0.05 s, inputs held) on the fitted
   carrot, 64 rows with omega up to 5 rad/s and slip up to 0.05 m/s (the env's action
   bounds), against scipy's DOP853 at rtol 1e-13: fixed ``substeps`` n = 1..32 and
   ``step_tolerance`` 1e-5..1e-8 m, with the mean substeps and the smallest n that is as
   accurate (max error) as each tolerance;
2. cost: CPU time per env step of ``RollingContact-v1`` (slip on, random actions) through
   ``gymnasium.make`` (single env) and ``gymnasium.make_vec`` (B = 4096), default
   ``substeps=1``, the substeps of table 1 that match the recommended tolerance, and the
   tolerance itself; ratios to ``substeps=1`` measured interleaved;
3. with ``--reference``: the contact error after 5 s against the independent 3-D
   simulation (tests/kinematics/reference_3d.py) on the runs of
   tests/kinematics/test_exact_adaptive.py (near the YCB banana scan's tip if
   ../shared/data is present).

Usage: ``python benchmarks/bench_step_control.py [--repeats 3] [--reference]``
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the tests' reference helpers (tests/kinematics)
RS, DT = 0.01, 0.05
TOLERANCES = (1e-5, 1e-6, 1e-7, 1e-8)
SUBSTEPS = (1, 2, 4, 8, 16, 32)
RECOMMENDED = 1e-6


def rows(surface, n: int, seed: int = 0):
    """The tests' random rows (v_g in the middle 40 %), with ``w_x`` and ``v_y`` (which move
    the contact along the skeleton) scaled by 0.2 so that 1 s stays on the surface."""
    from tests.kinematics.test_exact_adaptive import batch

    poses, omega, slip = batch(surface, n, seed, margin=0.3)
    omega[:, 0] *= 0.2
    return poses, omega, slip * [1.0, 0.2]


def accuracy(surface, steps: int = 20):
    """Table 1: errors after ``steps`` control steps; returns the rows of the table."""
    from rolling_env.kinematics import N_TERMS, PoseRK4
    from tests.kinematics.test_exact_adaptive import metres, solve

    poses, omega, slip = rows(surface, 64)
    truth = np.array([solve(surface, *row, steps * DT) for row in zip(poses, omega, slip)])
    results = []
    for label, kwargs in [(f"substeps={n}", {"substeps": n}) for n in SUBSTEPS] + [
        (f"step_tolerance={tol:g}", {"step_tolerance": tol}) for tol in TOLERANCES
    ]:
        stepper = PoseRK4(surface, RS, DT, model="exact", **kwargs)
        p = poses.copy()
        terms = np.empty((len(p), N_TERMS))
        stepper.contact_terms(p, terms)
        failed = np.zeros(len(p), bool)
        status = np.zeros(len(p), np.int8)
        counts = np.zeros(len(p), np.int64)
        total = 0
        for _ in range(steps):
            stepper.step_tracked(p, omega, slip, terms, p, failed, status, counts)
            assert not failed.any(), label
            total += (
                int(counts.sum()) if "step_tolerance" in kwargs else kwargs["substeps"] * len(p)
            )
        e = metres(surface, p, truth)
        results.append((label, float(np.max(e)), float(np.median(e)), total / (steps * len(p))))
    return results


def calibration(tolerances=(1e-5, 1e-6, 1e-7, 1e-8)):
    """Table 1b rows: (object, tol, max and median of true / (substeps tol), mean substeps)
    over one control step of 64 rows from scratch, truth DOP853 at rtol 1e-13."""
    from rolling_env.geometry import resolve_surface
    from rolling_env.kinematics import N_TERMS, PoseRK4
    from tests.kinematics.test_exact_adaptive import metres, solve

    out = []
    for name in ("carrot", "banana", "egg"):
        surface = resolve_surface(name)
        poses, omega, slip = rows(surface, 64, seed=1)
        omega[:, 0] *= 5.0  # one step only: the full action range
        truth = np.array([solve(surface, *row, DT) for row in zip(poses, omega, slip)])
        for tol in tolerances:
            stepper = PoseRK4(surface, RS, DT, model="exact", step_tolerance=tol)
            p = poses.copy()
            terms = np.empty((len(p), N_TERMS))
            stepper.contact_terms(p, terms)
            failed, counts = np.zeros(len(p), bool), np.zeros(len(p), np.int64)
            stepper.step_tracked(p, omega, slip, terms, p, failed, None, counts)
            ratio = metres(surface, p, truth) / (counts * tol)
            out.append((name, tol, float(ratio.max()), float(np.median(ratio)), counts.mean()))
    return out


def env_cost(kwargs_list, num_envs: int, repeats: int, number: int):
    """Table 2: best-of-``repeats`` CPU seconds per env step of each setting, interleaved."""
    import gymnasium as gym

    import rolling_env  # noqa: F401

    envs = []
    for kwargs in kwargs_list:
        if num_envs == 1:
            env = gym.make("RollingContact-v1", slip=True, **kwargs)
            env.reset(seed=0)
            shape = (number, *env.action_space.shape)
            actions = np.random.default_rng(0).uniform(-1, 1, shape).astype(np.float32)
        else:
            env = gym.make_vec(
                "RollingContact-v1", num_envs=num_envs, vectorization_mode="vector_entry_point",
                slip=True, **kwargs,
            )  # fmt: skip
            env.reset(seed=0)
            shape = (number, *env.action_space.shape)
            actions = np.random.default_rng(0).uniform(-1, 1, shape).astype(np.float32)
        env.step(actions[0])  # compile / warm
        envs.append((env, actions))
    best = [np.inf] * len(envs)
    for _ in range(repeats):
        for k, (env, actions) in enumerate(envs):
            start = time.process_time()
            for a in actions:
                _, _, terminated, truncated, _ = env.step(a)
                if num_envs == 1 and (terminated or truncated):
                    env.reset()
            best[k] = min(best[k], (time.process_time() - start) / len(actions))
    return best


def constant(value: np.ndarray):
    """``t -> value``."""
    return lambda t: value


def reference_table():
    """Table 3 rows: (run, method, error after 5 s in mm, mean substeps)."""
    from rolling_env.geometry import resolve_surface
    from rolling_env.kinematics import N_TERMS, PoseRK4, states_to_poses
    from tests.kinematics import reference_3d as ref
    from tests.kinematics.test_exact_adaptive import REFERENCE_RUNS, YCB_BANANA

    out = []
    for run, (name, frac, omega, u_g, slip) in REFERENCE_RUNS.items():
        if name == "ycb_banana" and not YCB_BANANA.is_file():
            continue
        surface = resolve_surface(YCB_BANANA if name == "ycb_banana" else name)
        lo, hi = surface.v_range
        v0 = 0.5 * (lo + hi) if frac is None else lo + frac * (hi - lo)
        state0, w = np.array([u_g, v0, 0.2, 0.1, 0.3]), np.array(omega)
        v = np.zeros(2) if slip is None else slip
        reference = ref.simulate(
            surface, state0, RS, np.array([0.0, 5.0]), constant(w), constant(v)
        )
        for label, kwargs in [(f"substeps={n}", {"substeps": n}) for n in (1, 4, 20)] + [
            (f"step_tolerance={tol:g}", {"step_tolerance": tol}) for tol in (1e-5, 1e-6, 1e-7)
        ]:
            stepper = PoseRK4(surface, RS, DT, model="exact", **kwargs)
            p = states_to_poses(state0)[None].copy()
            terms = np.empty((1, N_TERMS))
            stepper.contact_terms(p, terms)
            failed, status, counts = np.zeros(1, bool), np.zeros(1, np.int8), np.zeros(1, np.int64)
            total = 0
            for _ in range(100):
                stepper.step_tracked(p, w[None], v[None], terms, p, failed, status, counts)
                total += int(counts[0]) if "step_tolerance" in kwargs else kwargs["substeps"]
            point, _ = ref.model_configuration(surface, p[0])
            out.append(
                (run, label, 1e3 * float(np.linalg.norm(point - reference.contact[1])), total / 100)
            )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reference", action="store_true", help="table 3 (3-D reference)")
    args = parser.parse_args()
    from rolling_env.geometry import resolve_surface

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}; load {os.getloadavg()}")  # fmt: skip
    print(f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n")
    surface = resolve_surface("carrot")
    table = accuracy(surface)
    print("## 1. Accuracy after 1 s (carrot, 64 rows, vs DOP853 rtol 1e-13)\n")
    print("| stepper | max error (m) | median error (m) | substeps per control step |")
    print("| --- | --- | --- | --- |")
    for label, worst, median, mean in table:
        print(f"| {label} | {worst:.2e} | {median:.2e} | {mean:.2f} |")
    fixed = [
        (int(label.split("=")[1]), worst) for label, worst, _, _ in table if "substeps" in label
    ]
    matches = {}
    for label, worst, _, _ in table:
        if "step_tolerance" in label:
            same = next((n for n, e in fixed if e <= worst), None)
            matches[float(label.split("=")[1])] = same
            print(f"\n{label}: fixed substeps as accurate (max error): {same or '> 32'}", end="")
    print("\n")
    print("## 1b. True error / (substeps x tol), one control step from scratch, 64 rows\n")
    print("| object | tol (m) | max ratio | median ratio | substeps |")
    print("| --- | --- | --- | --- | --- |")
    for name, tol, worst, median, mean in calibration():
        print(f"| {name} | {tol:g} | {worst:.2f} | {median:.3f} | {mean:.2f} |")
    print()
    settings: list[dict[str, float]] = [{}]
    for tol in (RECOMMENDED, 1e-7):  # each tolerance and the fixed substeps as accurate
        n_same = matches.get(tol) or SUBSTEPS[-1]
        if {"substeps": n_same} not in settings and n_same > 1:
            settings.append({"substeps": n_same})
        settings.append({"step_tolerance": tol})
    labels = [", ".join(f"{k}={v:g}" for k, v in kw.items()) or "substeps=1" for kw in settings]
    print("## 2. Cost per env step (RollingContact-v1, slip, random actions; CPU time)\n")
    print("| setting | single env (us/step) | ratio | B = 4096 (ms/step) | ratio |")
    print("| --- | --- | --- | --- | --- |")
    single = env_cost(settings, 1, args.repeats, 2000)
    batched = env_cost(settings, 4096, args.repeats, 20)
    for label, s, b in zip(labels, single, batched):
        ratios = f"{s / single[0]:.2f} | {1e3 * b:.1f} | {b / batched[0]:.2f}"
        print(f"| {label} | {1e6 * s:.1f} | {ratios} |")
    print(f"\nload after: {os.getloadavg()}")
    if args.reference:
        print("\n## 3. Contact error after 5 s against the 3-D reference\n")
        print("| run | stepper | error (mm) | substeps per control step |")
        print("| --- | --- | --- | --- |")
        for run, label, mm, mean in reference_table():
            print(f"| {run} | {label} | {mm:.4f} | {mean:.2f} |")
        print(f"\nload after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
