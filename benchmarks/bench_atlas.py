"""Speed of the compiled atlas engine (rolling_env.kinematics.atlas_kernels) against v1's.

Steps per second (rows x steps / CPU second) of one RK4 step per env step at B = 1, 64 and
4096 rows, all in one process, interleaved, best of ``--repeats``:

- atlas: :class:`~rolling_env.kinematics.atlas_kernels.CompiledAtlasRoller` on the capsule
  atlas (r = 20 mm, L = 50 mm) and on the fitted atlas of the procedural ``blunt`` object
  (20k points; tube + two spline caps), world-frame inputs with slip, dt = 10 ms (each
  step must travel less than the leave margin, 0.6 mm; here at most ~0.5 mm), rows spread
  over the whole surface so that they switch charts; through ``step`` (the checked
  Python entry) and the bare kernel ``atlas_rk4`` (what an env would call with its own
  buffers);
- the fitted built-in egg (20k points, ``fit_atlas_charts``) as its one-surface blended
  atlas (``atlas_from_fit``: the tube and two blended caps, chart kind ``RADIAL_BLENDED``,
  whose radius solves a ray onto the tube beyond ``theta_a``) and as the unblended atlas
  (``unblended_atlas``: the tube and the two fitted spline caps), the rows of both spread
  alike (radial rows uniform over the disc of the cap's cone in ``(a, b)``, so many lie in
  the blend and beyond it; the notes give the share of cap rows there);
- v1: the exact model's compiled batched RK4 (``exact_kernels.pose_rk4``, one substep, the
  kernel of ``RollingContact-*-v1``) on the fitted carrot, and the
  ``RollingContact-Carrot-v1`` vector env (``gymnasium.make_vec``, random actions;
  observation, reward and resets included) at B = 64 and 4096.

Usage: ``python benchmarks/bench_atlas.py [--repeats 3] [--steps 20000] [--batches 1,64,4096]
[--atlases capsule,blunt,egg,egg-unblended] [--no-env]`` (prints the markdown of
benchmarks/results/atlas.md's tables).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # machine.py
from machine import cpu_model

RS = 0.01
DT = 0.01


def capsule():
    from rolling_env.atlas import capsule_atlas

    return capsule_atlas(0.02, 0.05)


def fitted():
    from rolling_env.geometry.cap_shapes import cap_object
    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.fitted_atlas import unblended_atlas as atlas_from_fit

    points, _ = cap_object("blunt", n_points=20_000, seed=0)
    return atlas_from_fit(fit_atlas_charts(points, source="blunt"), tolerance=1e-3)


def egg_fit():
    import warnings

    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.objects import builtin_object

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fit_atlas_charts(builtin_object("egg", n_points=20_000).points, source="egg")


def egg_blended(fit):
    from rolling_env.geometry.fitted_atlas import atlas_from_fit

    return atlas_from_fit(fit)


def egg_unblended(fit):
    from rolling_env.geometry.fitted_atlas import unblended_atlas

    return unblended_atlas(fit, tolerance=1e-3)


def blend_shares(atlas, state) -> str:
    """The share of rows in blended caps inside ``theta_a``, in the blend, beyond it."""
    charts = enumerate(atlas.charts)
    radial = [(i, c.radius) for i, c in charts if hasattr(getattr(c, "radius", None), "sigma_b")]
    if not radial:
        return ""
    counts = np.zeros(3)
    for i, radius in radial:
        sigma = (state.a**2 + state.b**2)[state.chart == i]
        counts += [
            np.count_nonzero(sigma <= radius.sigma_a),
            np.count_nonzero((sigma > radius.sigma_a) & (sigma < radius.sigma_b)),
            np.count_nonzero(sigma >= radius.sigma_b),
        ]
    n = state.chart.size
    return "rows: {:.0%} spline, {:.0%} blend, {:.0%} tube-part of the caps; ".format(*(counts / n))


def atlas_rows(atlas, n: int, seed: int = 0, disc: bool = False):
    """``n`` rows at random coordinates well inside each chart's trusted region (margin
    above ``enter_margin``), random orientations and world inputs (omega up to 3 rad/s,
    slip up to 0.01 m/s). Radial rows uniform in ``[-0.8, 0.8]^2`` or (``disc``) over the
    disc ``a^2 + b^2 < tan^2(max_angle)``."""
    from rolling_env.atlas import TubeChart
    from rolling_env.kinematics.atlas_kernels import AtlasState

    rng = np.random.default_rng(seed)
    chart, a, b = np.empty(n, np.int64), np.empty(n), np.empty(n)
    k = 0
    while k < n:
        c = int(rng.integers(len(atlas.charts)))
        here = atlas.charts[c]
        if isinstance(here, TubeChart):
            lo, hi = here.trusted
            x, y = rng.uniform(-math.pi, math.pi), rng.uniform(lo, hi)
        elif disc:
            rho = math.tan(here.max_angle) * math.sqrt(rng.uniform())
            phi = rng.uniform(0.0, 2.0 * math.pi)
            x, y = rho * math.cos(phi), rho * math.sin(phi)
        else:
            x, y = rng.uniform(-0.8, 0.8, 2)
        if float(here.margin(x, y)) > atlas.enter_margin:
            chart[k], a[k], b[k] = c, x, y
            k += 1
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    omega = rng.uniform(-3.0, 3.0, (n, 3)) / math.sqrt(3.0)
    slip = rng.uniform(-0.01, 0.01, (n, 3)) / math.sqrt(3.0)
    return AtlasState(chart, a, b, q), omega, slip


def best_rate(run, rows: int, steps: int, repeats: int) -> float:
    """Rows x steps per CPU second, best of ``repeats`` (after one warm call)."""
    run(1)
    best = math.inf
    for _ in range(repeats):
        start = time.process_time()
        run(steps)
        best = min(best, time.process_time() - start)
    return rows * steps / best


def atlas_runner(atlas, rows: int, bare: bool, disc: bool = False):
    from rolling_env.kinematics.atlas_kernels import CompiledAtlasRoller, atlas_rk4

    roller = CompiledAtlasRoller(atlas, RS, DT)
    state, omega, slip = atlas_rows(atlas, rows, disc=disc)
    status = np.empty(rows, np.int8)
    switches = np.empty(rows, np.int64)
    counts = {"switches": 0, "failed": 0, "steps": 0, "shares": blend_shares(atlas, state)}

    def run(steps: int) -> None:
        for _ in range(steps):
            if bare:
                failed = atlas_rk4(
                    roller.packed, state, omega, slip, True, RS, DT, 1, state, status, switches
                )
            else:
                result = roller.step(state, omega, slip, "world", out=state)
                failed = int(np.count_nonzero(result.status))
            counts["failed"] += failed
            counts["switches"] += int(switches.sum()) if bare else int(result.switches.sum())
            counts["steps"] += rows

    return run, counts


def v1_runner(rows: int):
    from rolling_env.geometry import resolve_surface
    from rolling_env.kinematics import exact, exact_kernels

    surface = resolve_surface("carrot")
    packed = exact.compiled_tables(surface).pack(surface, RS, 0.05)
    rng = np.random.default_rng(0)
    lo, hi = surface.v_range
    poses = np.zeros((rows, 6))
    poses[:, 0] = rng.uniform(-math.pi, math.pi, rows)
    poses[:, 1] = rng.uniform(lo + 0.3 * (hi - lo), hi - 0.3 * (hi - lo), rows)
    q = rng.normal(size=(rows, 4))
    poses[:, 2:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    start = poses.copy()
    omega = rng.uniform(-1.0, 1.0, (rows, 3)) * [0.2, 1.0, 1.0]  # stays on the tube
    slip = rng.uniform(-0.005, 0.005, (rows, 2))

    def run(steps: int) -> None:
        for k in range(steps):
            if k % 20 == 0:
                poses[:] = start
            exact_kernels.pose_rk4(poses, omega, slip, packed, 1, False, poses)

    return run


def env_runner(rows: int):
    import gymnasium as gym

    import rolling_env  # noqa: F401

    env = gym.make_vec(
        "RollingContact-Carrot-v1", num_envs=rows, vectorization_mode="vector_entry_point"
    )
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (64, *env.action_space.shape))
    actions = actions.astype(np.float32)

    def run(steps: int) -> None:
        for k in range(steps):
            env.step(actions[k % len(actions)])

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=20_000, help="steps at B = 1")
    parser.add_argument("--batches", default="1,64,4096", help="comma-separated B")
    parser.add_argument(
        "--atlases", default="capsule,blunt,egg,egg-unblended", help="comma-separated atlases"
    )
    parser.add_argument("--no-env", action="store_true", help="without the v1 vector env")
    args = parser.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; load {os.getloadavg()}\n")
    wanted = args.atlases.split(",")
    atlases = {}  # name -> (atlas, rows over the cone's disc)
    if "capsule" in wanted:
        atlases["capsule"] = (capsule(), False)
    if "blunt" in wanted:
        atlases["fitted blunt"] = (fitted(), False)
    if "egg" in wanted or "egg-unblended" in wanted:
        fit = egg_fit()
        if "egg" in wanted:
            atlases["fitted egg, blended caps"] = (egg_blended(fit), True)
        if "egg-unblended" in wanted:
            atlases["fitted egg, unblended caps"] = (egg_unblended(fit), True)
    batches = [int(b) for b in args.batches.split(",")]
    # as many steps at B = 1, a twentieth at B <= 64, a 400th beyond
    steps = {b: max(args.steps // (1 if b == 1 else 20 if b <= 64 else 400), 1) for b in batches}
    table = []
    for rows in batches:
        runners = {}
        for name, (atlas, disc) in atlases.items():
            runners[f"atlas {name}, step()"] = atlas_runner(atlas, rows, bare=False, disc=disc)
            runners[f"atlas {name}, kernel"] = atlas_runner(atlas, rows, bare=True, disc=disc)
        runners["v1 exact_kernels.pose_rk4 (carrot)"] = (v1_runner(rows), None)
        if rows > 1 and not args.no_env:
            runners["v1 RollingContact-Carrot-v1 vector env"] = (env_runner(rows), None)
        rates = {label: 0.0 for label in runners}
        for _ in range(args.repeats):  # interleaved
            for label, (run, _) in runners.items():
                rates[label] = max(rates[label], best_rate(run, rows, steps[rows], 1))
        v1 = rates["v1 exact_kernels.pose_rk4 (carrot)"]
        for label, (_, counts) in runners.items():
            extra = ""
            if counts is not None:
                per = counts["switches"] / max(counts["steps"], 1)
                extra = f"{counts['shares']}{per:.4f} switches/row-step, {counts['failed']} failed"
            table.append((rows, label, rates[label], rates[label] / v1, extra))
            print(f"  B={rows} {label}: {rates[label] / 1e6:.3f} M/s ({extra})", flush=True)
    print("| B | engine | steps/s | ratio to v1 kernel | notes |")
    print("| --- | --- | --- | --- | --- |")
    for rows, label, rate, ratio, extra in table:
        print(f"| {rows} | {label} | {rate / 1e6:.3f} M | {ratio:.2f} | {extra} |")
    sys.stdout.flush()
    print(f"\nload after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
