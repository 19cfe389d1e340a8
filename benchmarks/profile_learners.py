"""Where a learner's wall time goes on this 2-core machine (issue 22), and what cheap levers buy.

Each run trains a shipped configuration for a short budget with the project's training
function (:func:`agents.training.train`: native batched env, VecNormalize, the project's
callbacks and CSV/TensorBoard logger; no periodic evaluation, no checkpoints, no final
evaluation) while timing, at class level, the methods every step goes through. Times are
*exclusive* (a timed method's time excludes the timed methods it calls), so the rows add up
to the time of ``learn``:

- **env**: the batched engine (``RollingContactSB3VecEnv.step_async/step_wait/reset``);
- **inference**: the policy during the rollout (``ActorCriticPolicy.forward`` and
  ``predict_values`` for PPO, ``BasePolicy.predict`` for the off-policy algorithms);
- **SB3 Python**: VecNormalize and VecMonitor, the rest of ``collect_rollouts`` (obs/tensor
  conversion, buffer adds, callbacks, GAE), buffer sampling (``RolloutBuffer._get_samples``,
  ``ReplayBuffer.sample``, ``HerReplayBuffer.sample``) and the rest of ``learn`` (logging);
- **gradient**: ``train()`` minus sampling, split into ``Tensor.backward``, ``Adam.step`` and
  the rest (forward passes, losses, gradient clipping).

Then the levers (batch size, n_envs/n_steps, float32 observations out of VecNormalize,
``torch.compile`` of the policy networks, 1 vs 2 torch threads) are run on the same recipe and
reported as env-steps/s ratios to the baseline, which runs first and last (its spread shows
how much the shared machine's load moved during the command)::

    python benchmarks/profile_learners.py --output benchmarks/results/learners.md
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import tempfile
import time
import traceback
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
for folder in (REPO, REPO / "benchmarks"):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402
from machine import cpu_model  # noqa: E402
from stable_baselines3 import HerReplayBuffer  # noqa: E402
from stable_baselines3.common.base_class import BaseAlgorithm  # noqa: E402
from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer  # noqa: E402
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm  # noqa: E402
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm  # noqa: E402
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize  # noqa: E402

import agents.training  # noqa: E402
from agents.config import parse_config  # noqa: E402
from rolling_env.envs.sb3_vec_env import RollingContactSB3VecEnv  # noqa: E402

#: Report rows: category -> the timer names summed into it.
CATEGORIES: dict[str, tuple[str, ...]] = {
    "env stepping (batched engine)": ("env",),
    "policy inference (rollout)": ("inference",),
    "SB3 Python: VecNormalize/VecMonitor": ("wrappers",),
    "SB3 Python: rollout loop (buffer add, callbacks, GAE)": ("rollout",),
    "SB3 Python: buffer sampling": ("sample",),
    "SB3 Python: learn loop (logging, setup)": ("learn",),
    "gradient: forward + losses + clipping": ("train",),
    "gradient: backward": ("backward",),
    "gradient: optimizer step": ("optimizer",),
}


class Profiler:
    """Exclusive wall-time totals of patched methods (a stack subtracts nested timed calls)."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = defaultdict(float)
        #: process CPU seconds (all threads) spent inside outermost timed calls
        self.cpu_s = 0.0
        self._stack: list[float] = []
        self._patches: list[tuple[Any, str, Any]] = []

    def wrap(self, owner: Any, attr: str, name: str) -> None:
        """Time ``owner.attr`` (a function in the class's own ``__dict__``) under ``name``."""
        original = owner.__dict__[attr]
        totals, stack = self.totals, self._stack

        def timed(*args: Any, **kwargs: Any) -> Any:
            outermost = not stack
            cpu = time.process_time() if outermost else 0.0
            start = time.perf_counter()
            stack.append(0.0)
            try:
                return original(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                totals[name] += elapsed - stack.pop()
                if stack:
                    stack[-1] += elapsed
                if outermost:
                    self.cpu_s += time.process_time() - cpu

        setattr(owner, attr, timed)
        self._patches.append((owner, attr, original))

    def restore(self) -> None:
        for owner, attr, original in reversed(self._patches):
            setattr(owner, attr, original)
        self._patches.clear()


@dataclass
class Variant:
    """One run: a configuration with hyperparameter overrides and runtime levers.

    :param label: row label.
    :param config: the configs/*.yaml file.
    :param steps: env steps of the run.
    :param hyper: overrides of the ``hyperparams`` section.
    :param threads: torch threads.
    :param float32_obs: VecNormalize returns float32 observations (the policy casts to
        float32 anyway, so what is learned does not change).
    :param compile_policy: ``torch.compile`` the policy's networks.
    :param learning: does the lever change what is learned.
    """

    label: str
    config: str
    steps: int
    hyper: dict[str, Any] = field(default_factory=dict)
    threads: int = 1
    float32_obs: bool = False
    compile_policy: bool = False
    learning: str = "no"


@dataclass
class Measurement:
    variant: Variant
    wall_s: float = 0.0
    cpu_s: float = 0.0
    totals: dict[str, float] = field(default_factory=dict)
    load: float = 0.0
    error: str | None = None
    #: env steps trained (PPO rounds the budget up to whole rollouts)
    steps: int = 0

    @property
    def rate(self) -> float:
        return self.steps / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def cpu_rate(self) -> float:
        """Env steps per CPU second of this process: less sensitive to the other sessions'
        load than wall time (which shares the 2 cores with them)."""
        return self.steps / self.cpu_s if self.cpu_s > 0 else float("nan")


def _instrument(profiler: Profiler) -> None:
    for attr in ("step_async", "step_wait", "reset"):
        profiler.wrap(RollingContactSB3VecEnv, attr, "env")
    for cls in (VecNormalize, VecMonitor):
        for attr in ("step_wait", "reset"):
            profiler.wrap(cls, attr, "wrappers")
    profiler.wrap(ActorCriticPolicy, "forward", "inference")
    profiler.wrap(ActorCriticPolicy, "predict_values", "inference")
    profiler.wrap(BasePolicy, "predict", "inference")
    profiler.wrap(OnPolicyAlgorithm, "collect_rollouts", "rollout")
    profiler.wrap(OffPolicyAlgorithm, "collect_rollouts", "rollout")
    profiler.wrap(RolloutBuffer, "_get_samples", "sample")
    profiler.wrap(ReplayBuffer, "sample", "sample")
    profiler.wrap(HerReplayBuffer, "sample", "sample")
    profiler.wrap(OnPolicyAlgorithm, "learn", "learn")
    profiler.wrap(OffPolicyAlgorithm, "learn", "learn")
    profiler.wrap(torch.Tensor, "backward", "backward")
    profiler.wrap(torch.optim.Adam, "step", "optimizer")
    from stable_baselines3 import PPO, SAC

    profiler.wrap(PPO, "train", "train")
    profiler.wrap(SAC, "train", "train")


@contextmanager
def _levers(variant: Variant) -> Iterator[None]:
    """Apply the runtime levers of ``variant`` for the duration of one training."""
    undo: list[Callable[[], None]] = []
    set_threads = torch.set_num_threads
    torch.set_num_threads = lambda _n: set_threads(variant.threads)  # train() asks for 1
    undo.append(lambda: setattr(torch, "set_num_threads", set_threads))
    if variant.float32_obs:
        normalize_obs = VecNormalize.normalize_obs

        def float32_obs(self: VecNormalize, obs: Any) -> Any:
            out = normalize_obs(self, obs)
            return out.astype(np.float32) if isinstance(out, np.ndarray) else out

        VecNormalize.normalize_obs = float32_obs  # type: ignore[method-assign]
        undo.append(lambda: setattr(VecNormalize, "normalize_obs", normalize_obs))
    if variant.compile_policy:
        build_model = agents.training.build_model

        def compiled(*args: Any, **kwargs: Any) -> BaseAlgorithm:
            model = build_model(*args, **kwargs)
            policy = model.policy
            for name in ("mlp_extractor", "action_net", "value_net", "actor", "critic"):
                module = getattr(policy, name, None)
                if isinstance(module, torch.nn.Module):
                    setattr(policy, name, torch.compile(module))
            return model

        agents.training.build_model = compiled  # type: ignore[assignment]
        undo.append(lambda: setattr(agents.training, "build_model", build_model))
    try:
        yield
    finally:
        for step in reversed(undo):
            step()


def run(variant: Variant, tmp: Path, object_name: str) -> Measurement:
    raw = yaml.safe_load((REPO / variant.config).read_text())
    raw["hyperparams"] = {**raw["hyperparams"], **variant.hyper, "n_timesteps": variant.steps}
    raw["eval"] = {**raw.get("eval", {}), "eval_freq": 0, "checkpoint_freq": 0}
    config = parse_config(raw, name=Path(variant.config).stem, object_name=object_name)
    profiler = Profiler()
    measurement = Measurement(variant, load=os.getloadavg()[0])
    try:
        with _levers(variant):
            _instrument(profiler)
            try:
                result = agents.training.train(
                    config,
                    seed=0,
                    run_dir=tmp / f"{len(list(tmp.iterdir()))}",
                    progress_bar=False,
                    final_eval=False,
                    handle_signals=False,
                )
            finally:
                profiler.restore()
    except Exception as exc:  # a lever that does not work here is reported, not fatal
        measurement.error = f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
        traceback.print_exc()
        return measurement
    measurement.totals = dict(profiler.totals)
    measurement.wall_s = sum(profiler.totals.values())
    measurement.cpu_s = profiler.cpu_s
    measurement.steps = result.env_steps
    return measurement


def variants(ppo_steps: int, sac_steps: int) -> dict[str, list[Variant]]:
    """The profiled recipes and, for each algorithm, the lever runs (first = baseline)."""
    ppo, goal = "configs/ppo_contacts.yaml", "configs/ppo_contacts_goal_frame.yaml"
    sac, her = "configs/sac.yaml", "configs/sac_her.yaml"
    yes = "yes (another PPO layout)"
    return {
        "PPO contacts": [
            Variant("baseline (128 envs x 64, batch 2048, 10 epochs)", ppo, ppo_steps),
            Variant("batch_size 4096", ppo, ppo_steps, {"batch_size": 4096}, learning=yes),
            Variant("batch_size 8192", ppo, ppo_steps, {"batch_size": 8192}, learning=yes),
            Variant(
                "n_envs 256 x n_steps 32",
                ppo,
                ppo_steps,
                {"n_envs": 256, "n_steps": 32},
                learning=yes,
            ),
            Variant(
                "n_envs 64 x n_steps 128",
                ppo,
                ppo_steps,
                {"n_envs": 64, "n_steps": 128},
                learning=yes,
            ),
            Variant("n_epochs 5", ppo, ppo_steps, {"n_epochs": 5}, learning=yes),
            Variant("float32 observations", ppo, ppo_steps, float32_obs=True),
            Variant(
                "torch.compile policy",
                ppo,
                ppo_steps,
                compile_policy=True,
                learning="no (numerics may differ in the last bits)",
            ),
            Variant("2 torch threads", ppo, ppo_steps, threads=2),
            Variant("baseline again", ppo, ppo_steps),
        ],
        "PPO contacts, goal frame": [Variant("baseline", goal, ppo_steps)],
        "SAC": [
            Variant("baseline (8 envs, batch 256, 2 gradient steps)", sac, sac_steps),
            Variant(
                "batch_size 512",
                sac,
                sac_steps,
                {"batch_size": 512},
                learning="yes (larger minibatch)",
            ),
            Variant("2 torch threads", sac, sac_steps, threads=2),
            Variant(
                "torch.compile policy",
                sac,
                sac_steps,
                compile_policy=True,
                learning="no (numerics may differ in the last bits)",
            ),
            Variant("baseline again", sac, sac_steps),
        ],
        "SAC + HER (goal env)": [
            Variant("baseline (8 envs, batch 256, 2 gradient steps)", her, sac_steps),
            Variant("2 torch threads", her, sac_steps, threads=2),
        ],
    }


def _split_table(measurements: list[Measurement]) -> list[str]:
    ok = [m for m in measurements if m.error is None]
    lines = [
        "| share of learn() wall time | " + " | ".join(m.variant.config for m in ok) + " |",
        "|---|" + "---|" * len(ok),
    ]
    for category, names in CATEGORIES.items():
        cells = []
        for m in ok:
            seconds = sum(m.totals.get(n, 0.0) for n in names)
            cells.append(f"{100 * seconds / m.wall_s:.1f} % ({seconds:.1f} s)")
        lines.append(f"| {category} | " + " | ".join(cells) + " |")
    lines.append("| **learn() wall time** | " + " | ".join(f"{m.wall_s:.1f} s" for m in ok) + " |")
    lines.append("| **env steps/s** | " + " | ".join(f"**{m.rate:.0f}**" for m in ok) + " |")
    lines.append(
        "| env steps per CPU second | " + " | ".join(f"{m.cpu_rate:.0f}" for m in ok) + " |"
    )
    lines.append("| 1-min load at start | " + " | ".join(f"{m.load:.2f}" for m in ok) + " |")
    return lines


def _lever_table(measurements: list[Measurement]) -> list[str]:
    base = measurements[0]
    again = [m for m in measurements[1:] if m.variant.label == "baseline again" and not m.error]
    reference = np.mean([base.rate] + [m.rate for m in again])
    cpu_reference = np.mean([base.cpu_rate] + [m.cpu_rate for m in again])
    lines = [
        "| lever | changes what is learned | env steps/s | wall ratio to baseline | env "
        "steps per CPU s | CPU ratio to baseline | 1-min load at start |",
        "|---|---|---|---|---|---|---|",
    ]
    for m in measurements:
        if m.error is not None:
            lines.append(
                f"| {m.variant.label} | {m.variant.learning} | does not run here: "
                f"`{m.error}` | - | - | - | {m.load:.2f} |"
            )
            continue
        lines.append(
            f"| {m.variant.label} | {m.variant.learning} | {m.rate:.0f} "
            f"| {m.rate / reference:.2f} | {m.cpu_rate:.0f} | {m.cpu_rate / cpu_reference:.2f} "
            f"| {m.load:.2f} |"
        )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ppo-steps", type=int, default=100_000)
    parser.add_argument("--sac-steps", type=int, default=5_000)
    parser.add_argument("--object", default="carrot")
    parser.add_argument("--only", nargs="*", default=None, help="groups to run (default all)")
    parser.add_argument("--output", type=Path, default=None, help="also write the report here")
    args = parser.parse_args()
    load_before = os.getloadavg()
    started = datetime.datetime.now(datetime.timezone.utc)
    results: dict[str, list[Measurement]] = {}
    with tempfile.TemporaryDirectory(prefix="profile_learners_") as tmp:
        for group, runs in variants(args.ppo_steps, args.sac_steps).items():
            if args.only and group not in args.only:
                continue
            results[group] = []
            # warm-up (not reported): the env kernels' and torch's first-use costs
            warm = runs[0]
            run(Variant("warm-up", warm.config, min(warm.steps, 8192)), Path(tmp), args.object)
            for variant in runs:
                m = run(variant, Path(tmp), args.object)
                results[group].append(m)
                print(
                    f"{group} / {variant.label}: "
                    + (m.error or f"{m.rate:.0f} env steps/s, load {m.load:.2f}"),
                    flush=True,
                )
    load_after = os.getloadavg()
    command = (
        f"python benchmarks/profile_learners.py --ppo-steps {args.ppo_steps} "
        f"--sac-steps {args.sac_steps}"
    )
    lines = [
        "# Where learner wall time goes (PPO, SAC, SAC+HER) on 2 cores",
        "",
        f"- command: `{command}`",
        f"- date: {started:%Y-%m-%d %H:%M} UTC; machine: {platform.node()}, "
        f"{os.cpu_count()} CPUs, {cpu_model()}; torch {torch.__version__}",
        f"- load (1/5/15 min) before: {load_before[0]:.2f}/{load_before[1]:.2f}/"
        f"{load_before[2]:.2f}, after: {load_after[0]:.2f}/{load_after[1]:.2f}/"
        f"{load_after[2]:.2f} (the machine is shared by several sessions: 'quiet' is a load "
        f"below 1, 'busy' above 2; each row states its own)",
        f"- runs: {args.ppo_steps} env steps per PPO run, {args.sac_steps} per SAC run "
        f"(the first `learning_starts` of them random actions), object {args.object}, seed 0, "
        f"the project's training function without evaluation or checkpoints, torch 1 "
        f"thread unless a row says otherwise, each group after an unreported warm-up run; "
        f"times are exclusive (see the script's docstring)",
        "- ratios: to the mean of the baseline runs (first and last of a group). The wall "
        "ratio is what a run gains on the machine as it was; the CPU ratio (env steps per CPU "
        "second of this process) is less disturbed by the other sessions' load, and for 2 "
        "torch threads it counts both threads' CPU time (it shows the cost, not the speed-up)",
        "",
        "## Wall-time split of the baselines",
        "",
    ]
    baselines = [runs[0] for runs in results.values()]
    lines += _split_table(baselines)
    for group, measurements in results.items():
        if len(measurements) < 2:
            continue
        lines += ["", f"## Levers: {group} ({measurements[0].variant.config})", ""]
        lines += _lever_table(measurements)
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output is not None:
        args.output.write_text(report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
