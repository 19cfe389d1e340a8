"""Throughput of the rolling-contact kinematics: right-hand sides and RK4 steps.

Measures, on the fitted carrot surface (8 harmonics, ~43 v-intervals; a comparable
extruded FourierSurface if the geometry package is unavailable):

- ``state_derivative`` evaluations per second at batch sizes 1, 1024 and 65536;
- RK4 state-steps per second (one step = 4 right-hand sides) for chart states and poses;
- one environment control step for a single state (``rk4_step`` with 4 substeps, inputs
  as fresh numpy arrays, the way an env calls it), in microseconds.

References measured in the same process: the numpy path of the same functions (ratio
compiled / numpy) and ``Pendulum-v1``'s unwrapped ``step`` (ratio of our single-state
control step to it), if gymnasium is importable.

A last table compares the exact model on the fitted 3-D surface
(:mod:`rolling_env.kinematics.exact`, compiled) with the paper model (compiled), RK4
state-steps/s in the same run (``--models-only`` runs just that table).

Usage: ``python benchmarks/bench_kinematics.py [--repeats 5] [--quick] [--models-only]``
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import numpy as np

from rolling_env import kinematics as kin


def best_seconds(fn: Callable[[], object], number: int, repeats: int) -> float:
    """Best over ``repeats`` of the mean CPU time of ``number`` calls (this process only).

    CPU time rather than wall time: the machine is shared, and CPU time counts only the
    cycles this process got, which is what "per core" throughput means.
    """
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(number):
            fn()
        best = min(best, (time.process_time() - start) / number)
    return best


def load_surface():
    try:
        from rolling_env.geometry import resolve_surface

        return "carrot (FittedSurface)", resolve_surface("carrot")
    except Exception as exc:  # pragma: no cover - geometry unavailable
        from rolling_env.surfaces import FourierSurface

        rng = np.random.default_rng(0)
        surface = FourierSurface.extrusion(
            0.012, a=0.001 * rng.normal(size=8), b=0.001 * rng.normal(size=8), length=0.17
        )
        return f"extruded 8-harmonic section ({type(exc).__name__})", surface


def random_states(surface, batch: int, rng: np.random.Generator) -> np.ndarray:
    v_min, v_max = surface.v_range
    return np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, batch),
            rng.uniform(v_min + 0.3, v_max - 0.3, batch),
            rng.uniform(-1.0, 1.0, batch),
            rng.uniform(-np.pi, np.pi, batch),
            rng.uniform(-np.pi, np.pi, batch),
        ]
    )


def measure(
    surface, states: np.ndarray, omega: np.ndarray, r_s: float, dt: float, backend: str,
    number: int, repeats: int,
) -> dict[str, float]:  # fmt: skip
    """Rates (per second, counted per state) of one backend at one batch size."""
    batch = 1 if states.ndim == 1 else states.shape[0]
    poses = kin.states_to_poses(states)
    out, pose_out = np.empty_like(states), np.empty_like(poses)

    def rhs() -> None:
        kin.state_derivative(states, omega, surface, r_s, backend=backend)

    def step() -> None:
        kin.rk4_step(states, omega, surface, r_s, dt, 1, out=out, backend=backend)

    def pose_step() -> None:
        kin.rk4_step_pose(poses, omega, surface, r_s, dt, 1, out=pose_out, backend=backend)

    rates = {
        "RHS evaluations/s": batch / best_seconds(rhs, number, repeats),
        "RK4 state-steps/s": batch / best_seconds(step, number, repeats),
        "pose RK4 steps/s": batch / best_seconds(pose_step, number, repeats),
    }
    if backend == "auto":  # the envs' path; its numpy fallback is a per-row Python loop
        tracked = _tracked_step(surface, poses, omega, r_s, dt)
        rates["pose RK4 steps/s, PoseRK4.step_tracked"] = batch / best_seconds(
            tracked, number, repeats
        )
    return rates


def _tracked_step(
    surface, poses: np.ndarray, omega: np.ndarray, r_s: float, dt: float
) -> Callable[[], object]:
    """One call of the envs' pose step: unchecked, contact terms carried between steps."""
    stepper = kin.PoseRK4(surface, r_s, dt, 1)
    batch_poses = poses.reshape(-1, 6)
    size = batch_poses.shape[0]
    batch_omega = np.ascontiguousarray(np.broadcast_to(omega, (size, 3)))
    terms, failed = np.empty((size, 5)), np.zeros(size, dtype=bool)
    stepper.contact_terms(batch_poses, terms)
    out, no_slip = np.empty_like(batch_poses), np.zeros((1, 2))

    def step() -> None:
        stepper.step_tracked(batch_poses, batch_omega, no_slip, terms, out, failed)

    return step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="fewer calls (smoke run)")
    parser.add_argument(
        "--models-only", action="store_true", help="only the exact vs paper model table"
    )
    args = parser.parse_args()
    scale = 0.1 if args.quick else 1.0
    name, surface = load_surface()
    r_s, dt = 0.01, 0.05
    rng = np.random.default_rng(0)
    print(f"surface: {name}; R_s = {r_s} m; backends: {kin.BACKENDS}")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}"
    )
    print("times: best CPU time of this process (the machine is shared)")
    print()

    if args.models_only:
        compare_models(surface, r_s, dt, scale, args.repeats)
        return

    # warm-up (compilation or cache load) outside the timings
    x1 = random_states(surface, 1, rng)[0]
    w1 = np.array([0.3, -0.8, 0.2])
    for backend in ("auto", "numpy"):
        kin.state_derivative(x1, w1, surface, r_s, backend=backend)
        kin.rk4_step(x1, w1, surface, r_s, dt, 4, backend=backend)
        kin.rk4_step(x1[None], w1, surface, r_s, dt, 4, backend=backend)
        kin.rk4_step_pose(kin.states_to_poses(x1), w1, surface, r_s, dt, 4, backend=backend)
        kin.rk4_step_pose(kin.states_to_poses(x1[None]), w1, surface, r_s, dt, backend=backend)
        kin.state_derivative(x1[None], w1[None], surface, r_s, backend=backend)

    print("| quantity | batch | compiled | numpy | compiled / numpy |")
    print("|---|---|---|---|---|")
    for batch in (1, 1024, 65536):
        states = random_states(surface, batch, rng) if batch > 1 else x1
        omega = rng.normal(size=(batch, 3)) if batch > 1 else w1
        number = max(1, int(scale * 2e5 / batch))
        fast = measure(surface, states, omega, r_s, dt, "auto", number, args.repeats)
        slow_number = max(1, number // 20) if batch == 1 else number
        slow = measure(surface, states, omega, r_s, dt, "numpy", slow_number, args.repeats)
        for label in fast:
            if label not in slow:
                print(f"| {label} | {batch} | {fast[label]:.3g} | - | - |")
                continue
            print(
                f"| {label} | {batch} | {fast[label]:.3g} | {slow[label]:.3g} | "
                f"{fast[label] / slow[label]:.1f} |"
            )
    print()

    # one env control step: fresh arrays in, 4 substeps, new array out
    number = int(scale * 2e5)

    def control_step() -> np.ndarray:
        return kin.rk4_step(np.array(x1), np.array(w1), surface, r_s, dt, 4)

    p1 = kin.states_to_poses(x1)

    def control_step_pose() -> np.ndarray:
        return kin.rk4_step_pose(p1, np.array(w1), surface, r_s, dt, 4)

    ours = best_seconds(control_step, number, args.repeats)
    ours_pose = best_seconds(control_step_pose, number, args.repeats)
    print(f"single-state control step (rk4_step, 4 substeps): {ours * 1e6:.2f} us")
    print(f"single-state control step (rk4_step_pose, 4 substeps): {ours_pose * 1e6:.2f} us")
    try:
        import gymnasium as gym

        env = gym.make("Pendulum-v1").unwrapped
        env.reset(seed=0)
        action = np.array([0.5], dtype=np.float32)
        pendulum = best_seconds(lambda: env.step(action), number, args.repeats)
        print(f"reference Pendulum-v1 unwrapped step: {pendulum * 1e6:.2f} us")
        print(f"ratio control step / Pendulum step: {ours / pendulum:.2f}")
    except ImportError:  # pragma: no cover
        print("gymnasium not importable: no Pendulum reference")
    print()
    compare_models(surface, r_s, dt, scale, args.repeats)


def compare_models(surface, r_s: float, dt: float, scale: float, repeats: int) -> None:
    """RK4 state-steps/s of the exact and the paper model (both compiled), same run."""

    rng = np.random.default_rng(1)
    print("exact model (fitted 3-D surface) vs paper model, compiled, 1 RK4 substep per call")
    print("| quantity | batch | exact | paper | exact / paper |")
    print("|---|---|---|---|---|")
    for batch in (1, 1024, 4096, 65536):
        states = random_states(surface, batch, rng)
        omega = 0.5 * rng.normal(size=(batch, 3))
        poses = kin.states_to_poses(states)
        if batch == 1:
            states, poses, omega = states[0], poses[0], omega[0]
        calls = _model_calls(surface, states, poses, omega, r_s, dt)
        number = max(1, int(scale * 1e5 / batch))
        for label, (exact_call, paper_call) in calls.items():
            exact_call(), paper_call()  # warm-up: compilation or cache load
            exact_rate = batch / best_seconds(exact_call, number, repeats)
            paper_rate = batch / best_seconds(paper_call, number, repeats)
            print(
                f"| {label} | {batch} | {exact_rate:.3g} | {paper_rate:.3g} | "
                f"{exact_rate / paper_rate:.2f} |"
            )


def _model_calls(
    surface, states: np.ndarray, poses: np.ndarray, omega: np.ndarray, r_s: float, dt: float
) -> dict[str, tuple[Callable[[], object], Callable[[], object]]]:
    """``(exact, paper)`` RK4 calls, chart and pose, on the same states and inputs."""
    from rolling_env.kinematics import exact

    out, pose_out = np.empty_like(states), np.empty_like(poses)
    batch_poses = np.ascontiguousarray(poses.reshape(-1, 6))
    batch_omega = np.ascontiguousarray(np.broadcast_to(omega, (batch_poses.shape[0], 3)))
    bound_out, no_slip = np.empty_like(batch_poses), np.zeros((1, 2))
    failed = np.zeros(batch_poses.shape[0], dtype=bool)
    exact_stepper = exact.ExactPoseRK4(surface, r_s, dt)
    paper_stepper = kin.PoseRK4(surface, r_s, dt)
    tracked = {}
    for model in ("exact", "paper"):
        stepper = kin.PoseRK4(surface, r_s, dt, model=model)
        start_terms = np.empty((batch_poses.shape[0], kin.N_TERMS))
        stepper.contact_terms(batch_poses, start_terms)
        terms = start_terms.copy()

        def step(stepper=stepper, start_terms=start_terms, terms=terms) -> None:
            np.copyto(terms, start_terms)  # every call steps the same poses
            stepper.step_tracked(batch_poses, batch_omega, no_slip, terms, bound_out, failed)

        def evaluate(stepper=stepper, terms=terms) -> None:
            stepper.contact_terms(batch_poses, terms)

        tracked[model] = (step, evaluate)
    return {
        "RK4 state-steps/s": (
            lambda: exact.rk4_step(states, omega, surface, r_s, dt),
            lambda: kin.rk4_step(states, omega, surface, r_s, dt, out=out),
        ),
        "pose RK4 steps/s": (
            lambda: exact.rk4_step_pose(poses, omega, surface, r_s, dt),
            lambda: kin.rk4_step_pose(poses, omega, surface, r_s, dt, out=pose_out),
        ),
        "pose RK4 steps/s, unchecked (ExactPoseRK4 / PoseRK4 .step_batch)": (
            lambda: exact_stepper.step_batch(batch_poses, batch_omega, no_slip, bound_out, failed),
            lambda: paper_stepper.step_batch(batch_poses, batch_omega, no_slip, bound_out),
        ),
        "tracked pose RK4 steps/s (the envs' step: PoseRK4.step_tracked)": (
            tracked["exact"][0],
            tracked["paper"][0],
        ),
        "surface evaluations/s (PoseRK4.contact_terms; exact: 4 per tracked step)": (
            tracked["exact"][1],
            tracked["paper"][1],
        ),
    }


if __name__ == "__main__":
    main()
