"""Results of a training grid: per-seed values, normalised scores, IQM with bootstrap CIs.

The grid is a sweep (:mod:`agents.sweep`): its training trials write run directories
(``eval_final.json``, ``evaluations.csv``, ``training_summary.json``), its baseline trials
``runs/<task>/<policy>/evaluation.json`` for random actions and the scripted model-based
reference. This module reads them back and computes what RESULTS.md reports
(``scripts/make_results.py`` runs the grid and writes the file):

- **scores** normalised per task and object: ``(x - random) / (reference - random)``, so
  random actions score 0 and the model-based reference 1, for held success (the headline);
  undefined (NaN, reported "n/a") where the reference does not beat random;
- **IQM** (interquartile mean) over runs and **95 % stratified-bootstrap confidence
  intervals** with ``rliable`` (seeds are the runs, objects the strata);
- comparisons at **equal env steps** and at **equal wall-clock**: every learning curve read
  at the largest budget that all runs of a task reached;
- learning curves (IQM and CI band per configuration) and the wall-clock time to a held
  success threshold;
- held success at both tolerance tiers (:data:`rolling_env.envs.arguments.TOLERANCE_TIERS`,
  "tight" = the v1 defaults = the headline, "loose"), scored from the final evaluation's
  per-step distances; runs evaluated before the tiers existed get them by re-evaluating
  their saved final model (:func:`reevaluate_missing_tiers`, no retraining).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from rolling_env._optional import require
from rolling_env.catalog import RANDOM_OBJECT, random_shape_seed
from rolling_env.envs.arguments import TOLERANCE_TIERS
from rolling_env.errors import RunDirectoryError

from . import artifacts
from .callbacks import read_evaluation_rows

#: Per-run values of the final evaluation (keys of agents.evaluation.summarize).
FINAL_KEYS = (
    "success_rate",
    "reach_rate",
    "time_to_reach_s_mean",
    "time_in_tolerance_mean",
    "final_distance_object_mean",
    "final_distance_sphere_mean",
    "final_spin_error_mean",
)
REFERENCE = "scripted"
RANDOM = "random"
TIERS = tuple(TOLERANCE_TIERS)
"""The tolerance tiers results are reported at ("tight" first: the headline)."""
HELD_OUT = RANDOM_OBJECT
"""The "object" of a run trained on the random-shape bank (``object="random"``), and the
pooled evaluation on the held-out random shapes (``random-<seed>``) that stands for it."""


def held_out_shapes(results: Mapping[str, Any]) -> list[str]:
    """The ``random-<seed>`` objects of an evaluation's results, in their order."""
    return [name for name in results if random_shape_seed(name) is not None]


def pool_summaries(summaries: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One summary standing for several objects' evaluations (of equal episode counts, as a
    final evaluation makes them): rates and means (``*_rate``, ``*_mean``) averaged over the
    objects, each object weighing the same (for rates this is the pooled per-episode rate),
    ``n_episodes`` summed, the tiers pooled alike; other keys (spreads) are left out.

    :param summaries: evaluation summaries (:func:`agents.evaluation.summarize`), >= 1.
    """
    if not summaries:
        raise ValueError("pool_summaries needs at least one summary")
    pooled: dict[str, Any] = {
        "n_episodes": sum(int(s.get("n_episodes", 0)) for s in summaries),
        "pooled_objects": len(summaries),
    }
    keys = dict.fromkeys(k for s in summaries for k in s if k.endswith(("_rate", "_mean")))
    for key in keys:
        values = [float(v) for s in summaries if (v := s.get(key)) is not None]
        pooled[key] = float(np.mean(values)) if values else None
    tiers = [s.get("tiers", {}) for s in summaries]
    common = [t for t in TIERS if all(t in by_tier for by_tier in tiers)]
    if common:
        pooled["tiers"] = {t: pool_summaries([by_tier[t] for by_tier in tiers]) for t in common}
    return pooled


def with_held_out_pool(results: Mapping[str, Any]) -> dict[str, Any]:
    """``results`` (object -> summary) plus :data:`HELD_OUT` pooling its held-out random
    shapes, if it has any."""
    shapes = held_out_shapes(results)
    if not shapes or HELD_OUT in results:
        return dict(results)
    return {**results, HELD_OUT: pool_summaries([results[name] for name in shapes])}


@dataclass(frozen=True)
class Curve:
    """A run's learning curve on its training object (``evaluations.csv``).

    :param timesteps: env steps of each evaluation, shape (n,).
    :param wall_time_s: training wall time at each evaluation (s), shape (n,).
    :param held: held success rate at each evaluation, shape (n,).
    """

    timesteps: np.ndarray
    wall_time_s: np.ndarray
    held: np.ndarray

    def at(self, x: float, axis: str = "timesteps") -> float:
        """Held success of the last evaluation at or before ``x`` (NaN before the first)."""
        xs = self.timesteps if axis == "timesteps" else self.wall_time_s
        index = int(np.searchsorted(xs, x, side="right")) - 1
        return float(self.held[index]) if index >= 0 else math.nan

    def time_to(self, threshold: float) -> float | None:
        """Wall time (s) of the first evaluation with held success >= ``threshold``."""
        hits = np.flatnonzero(self.held >= threshold)
        return float(self.wall_time_s[hits[0]]) if hits.size else None


@dataclass(frozen=True)
class RunResult:
    """One finished training run of the grid.

    :param label: configuration label (the sweep's ``<label>``, e.g. ``ppo_contacts``).
    :param algo: algorithm name.
    :param task: task name.
    :param object: training object.
    :param seed: training seed.
    :param env_id: Gymnasium id trained on.
    :param env_steps: env steps trained.
    :param train_wall_time_s: training wall time (s).
    :param final: final evaluation on the training object (:data:`FINAL_KEYS`); for a run
        trained on the random-shape bank (``object`` :data:`HELD_OUT`), on the held-out
        random shapes, pooled (:func:`pool_summaries`).
    :param transfer: held success on every evaluated object (and :data:`HELD_OUT`).
    :param curve: learning curve, None without periodic evaluations.
    :param tiers: tier name -> held success (``success_rate``) and the other success keys
        of the final evaluation on the training object at that tier (empty: evaluated
        before the tiers; :func:`reevaluate_missing_tiers` adds them).
    """

    label: str
    algo: str
    task: str
    object: str
    seed: int
    env_id: str
    env_steps: int
    train_wall_time_s: float
    final: dict[str, float | None]
    transfer: dict[str, float] = field(default_factory=dict)
    curve: Curve | None = None
    tiers: dict[str, dict[str, Any]] = field(default_factory=dict)


def _read_curve(run_dir: Path) -> Curve | None:
    rows = read_evaluation_rows(run_dir / artifacts.EVALUATIONS_FILE)
    rows = [r for r in rows if r.get("success_rate") not in (None, "")]
    if not rows:
        return None
    return Curve(
        np.array([float(r["timesteps"]) for r in rows]),
        np.array([float(r["wall_time_s"]) for r in rows]),
        np.array([float(r["success_rate"]) for r in rows]),
    )


def load_runs(sweep_dir: str | Path, trials: Sequence[Mapping[str, Any]]) -> list[RunResult]:
    """The finished training runs of ``trials`` (a sweep's plan) under ``sweep_dir``.

    Unfinished or failed trials are skipped (the report counts them from the plan).
    """
    runs = []
    for trial in trials:
        if trial["kind"] != "train":
            continue
        run_dir = Path(sweep_dir) / "runs" / trial["key"]
        report = run_dir / "eval_final.json"
        summary_path = run_dir / artifacts.SUMMARY_FILE
        if not report.is_file() or not summary_path.is_file():
            continue
        summary = artifacts.read_json(summary_path)
        if summary.get("status") != "finished":
            continue
        # a bank-trained run (the generalist) stands on its held-out random shapes, pooled
        results = with_held_out_pool(artifacts.read_json(report)["results"])
        config = trial["config"]
        # the training object, or the env id for envs without objects (as agents/sweep.py)
        obj = config["env"]["kwargs"].get("object") or config["env"]["id"]
        if obj not in results:
            continue
        runs.append(
            RunResult(
                label=trial["label"],
                algo=config["algo"],
                task=trial["task"],
                object=obj,
                seed=int(trial["seed"]),
                env_id=config["env"]["id"],
                env_steps=int(summary.get("env_steps", 0)),
                train_wall_time_s=float(summary.get("wall_time_total_s", 0.0)),
                final={k: results[obj].get(k) for k in FINAL_KEYS},
                transfer={k: float(v["success_rate"]) for k, v in results.items()},
                curve=_read_curve(run_dir),
                tiers=dict(results[obj].get("tiers", {})),
            )
        )
    return runs


def load_baselines(
    sweep_dir: str | Path, trials: Sequence[Mapping[str, Any]]
) -> dict[tuple[str, str], dict[str, dict[str, Any]]]:
    """Baseline evaluations ``{(task, policy): {object: summary}}`` of a sweep's plan (with
    :data:`HELD_OUT` pooling the held-out random shapes, as for the runs)."""
    baselines = {}
    for trial in trials:
        if trial["kind"] != "baseline":
            continue
        path = Path(sweep_dir) / "runs" / trial["key"] / "evaluation.json"
        if path.is_file():
            results = artifacts.read_json(path)["results"]
            baselines[(trial["task"], trial["name"])] = with_held_out_pool(results)
    return baselines


def normalise(value: float | None, random: float, reference: float) -> float:
    """``(value - random) / (reference - random)``: random 0, reference 1; NaN if the
    reference does not beat random (no scale) or a value is missing."""
    if value is None or not all(math.isfinite(v) for v in (value, random, reference)):
        return math.nan
    if reference - random <= 1e-12:
        return math.nan
    return (value - random) / (reference - random)


def held_of(summary: Mapping[str, Any] | None, tier: str | None = None) -> float:
    """Held success of an evaluation summary, at the env's tolerance (``tier=None``) or at a
    tolerance tier; NaN if absent (no summary, or evaluated before the tiers)."""
    if summary is None:
        return math.nan
    if tier is not None:
        summary = summary.get("tiers", {}).get(tier)
        if summary is None:
            return math.nan
    return float(summary["success_rate"])


def baseline_held(
    baselines: Mapping[tuple[str, str], Mapping[str, Mapping[str, Any]]],
    task: str,
    obj: str,
    tier: str | None = None,
) -> tuple[float, float]:
    """Held success of random actions and of the reference on (task, object), at the env's
    tolerance or at ``tier``; NaN if absent."""

    def held(policy: str) -> float:
        return held_of(baselines.get((task, policy), {}).get(obj), tier)

    return held(RANDOM), held(REFERENCE)


def _import_rliable() -> tuple[ModuleType, ModuleType]:
    """``rliable.library`` and ``rliable.metrics``, or the error that names the [results] extra."""
    return (
        require("rliable.library", "results statistics"),
        require("rliable.metrics", "results statistics"),
    )


def iqm_ci(matrix: np.ndarray, *, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """IQM of a (runs, tasks) score matrix and its 95 % stratified-bootstrap CI (rliable).

    :param matrix: scores, shape (n_runs, n_tasks), finite.
    :param reps: bootstrap resamples.
    :return: ``(iqm, low, high)``.
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.ndim != 2 or matrix.size == 0 or not np.isfinite(matrix).all():
        raise ValueError(f"iqm_ci needs a finite (runs, tasks) matrix, got shape {matrix.shape}")
    rly, metrics = _import_rliable()
    # rliable 1.2's StratifiedBootstrap draws its resamples from numpy's global generator
    # (np.random.choice), whatever random_state says: seed it here, and restore it after
    saved = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        point, interval = rly.get_interval_estimates(
            {"x": matrix}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps
        )
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def score_matrix(
    runs: Sequence[RunResult],
    value: Callable[[RunResult], float | None],
    baselines: Mapping[tuple[str, str], Mapping[str, Mapping[str, Any]]],
    *,
    normalised: bool = True,
    tier: str | None = None,
) -> tuple[np.ndarray, list[str]]:
    """Normalised scores, shape (n_seeds, n_objects), of runs of one label and task.

    Objects without a finite normalisation, and seeds that miss an object, are left out
    (so the matrix is complete and finite); returns the objects kept.

    :param normalised: False for the raw values (e.g. held success rates), not normalised.
    :param tier: normalise by the baselines' held success at this tolerance tier (None: at
        the env's tolerance); pair it with :func:`tier_held` of the same tier.
    """
    if not runs:
        return np.zeros((0, 0)), []
    task = runs[0].task
    objects = sorted({r.object for r in runs})
    seeds = sorted({r.seed for r in runs})
    table = np.full((len(seeds), len(objects)), np.nan)
    for r in runs:
        random, reference = (
            baseline_held(baselines, task, r.object, tier) if normalised else (0.0, 1.0)
        )
        table[seeds.index(r.seed), objects.index(r.object)] = normalise(value(r), random, reference)
    keep_objects = [j for j in range(len(objects)) if np.isfinite(table[:, j]).any()]
    table = table[:, keep_objects]
    table = table[np.isfinite(table).all(axis=1)]
    return table, [objects[j] for j in keep_objects]


def held_at(x: float, axis: str) -> Callable[[RunResult], float]:
    """A run's held success on its learning curve at ``x`` (NaN without a curve)."""

    def value(run: RunResult) -> float:
        return run.curve.at(x, axis) if run.curve is not None else math.nan

    return value


def final_held(run: RunResult) -> float | None:
    """A run's held success in its final evaluation on the training object."""
    return run.final["success_rate"]


def tier_held(tier: str) -> Callable[[RunResult], float]:
    """A run's held success at a tolerance tier in its final evaluation (NaN if missing)."""

    def value(run: RunResult) -> float:
        return held_of(run.tiers.get(tier))

    return value


def common_budget(runs: Sequence[RunResult], axis: str) -> float | None:
    """The largest env steps (or wall time) that every run's curve reached (None if a run
    has no curve)."""
    ends = []
    for r in runs:
        if r.curve is None:
            return None
        ends.append(float((r.curve.timesteps if axis == "timesteps" else r.curve.wall_time_s)[-1]))
    return min(ends) if ends else None


def curve_band(
    runs: Sequence[RunResult],
    baselines: Mapping[tuple[str, str], Mapping[str, Mapping[str, Any]]],
    axis: str,
    n_points: int = 20,
    reps: int = 500,
) -> dict[str, np.ndarray] | None:
    """IQM of the normalised held success and its 95 % CI along ``axis``, over runs.

    :return: ``{"x", "iqm", "low", "high"}`` arrays of length <= n_points (None without
        curves or without a finite normalisation).
    """
    end = common_budget(runs, axis)
    if end is None or end <= 0:
        return None
    xs = np.linspace(0.0, end, n_points)
    out: dict[str, list[float]] = {"x": [], "iqm": [], "low": [], "high": []}
    for x in xs:
        matrix, _ = score_matrix(runs, held_at(float(x), axis), baselines)
        if matrix.size == 0:
            continue
        iqm, low, high = iqm_ci(matrix, reps=reps)
        for key, v in zip(out, (x, iqm, low, high), strict=True):
            out[key].append(v)
    if not out["x"]:
        return None
    return {k: np.asarray(v) for k, v in out.items()}


def plot_curves(
    bands: Mapping[str, Mapping[str, Mapping[str, np.ndarray]]],
    path: str | Path,
    xlabel: str,
) -> Path:
    """One panel per task, one line + CI band per configuration; written atomically.

    :param bands: ``{task: {label: curve_band(...)}}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(bands)
    fig, axes = plt.subplots(1, max(len(tasks), 1), figsize=(5 * max(len(tasks), 1), 3.6))
    axes = np.atleast_1d(axes)
    for ax, task in zip(axes, tasks, strict=False):
        for label, band in bands[task].items():
            (line,) = ax.plot(band["x"], band["iqm"], label=label)
            ax.fill_between(
                band["x"], band["low"], band["high"], alpha=0.25, color=line.get_color()
            )
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.axhline(0.0, color="gray", lw=0.8, ls=":")
        ax.set_title(f'task "{task}"')
        ax.set_xlabel(xlabel)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))  # 1e6 steps stay legible
        ax.set_ylabel("held success, IQM (random 0, reference 1)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(handle: Any) -> None:
        fig.savefig(handle, format="png", dpi=110)

    artifacts.atomic_write(path, write)
    plt.close(fig)
    return path


def _lacks_tiers(path: Path) -> bool:
    """Whether an evaluation report exists, was not re-evaluated already (an env without
    tiers, e.g. not a rolling-contact id, gains none) and some object's summary has no
    tiers."""
    if not path.is_file() or _set_aside_path(path).is_file():
        return False
    results = artifacts.read_json(path)["results"]
    return any(not set(TIERS) <= set(summary.get("tiers", {})) for summary in results.values())


def _set_aside_path(path: Path) -> Path:
    """Where an evaluation made before the tiers is kept: ``<stem>.before-tiers.json``."""
    return path.with_name(f"{path.stem}.before-tiers{path.suffix}")


def _set_aside(path: Path) -> None:
    """Keep an evaluation made before the tiers (:func:`_set_aside_path`)."""
    path.replace(_set_aside_path(path))


def reevaluate_missing_tiers(
    sweep_dir: str | Path,
    trials: Sequence[Mapping[str, Any]],
    log: Callable[[str], None] = print,
    trust_pickle: bool = False,
) -> list[str]:
    """Add the tolerance-tier metrics to finished runs evaluated without them, retraining
    nothing: a training run's saved final model is evaluated again exactly as its final
    evaluation was (same objects, episodes, seed, VecNormalize statistics:
    :func:`agents.training.final_evaluation`); a baseline is evaluated again. The old
    report is kept as ``*.before-tiers.json``.

    :param trials: a sweep's plan (:attr:`agents.sweep.Sweep.trials`).
    :param log: called with one line per re-evaluated trial.
    :param trust_pickle: load final models that no recorded digest vouches for (runs of
        older versions; see ``train.py --trust-pickle``).
    :return: the keys of the trials re-evaluated.
    """
    from .sweep import evaluate_baseline
    from .training import final_evaluation, load_trained

    done = []
    for trial in trials:
        run_dir = Path(sweep_dir) / "runs" / trial["key"]
        if trial["kind"] == "baseline":
            report = run_dir / "evaluation.json"
            if not _lacks_tiers(report):
                continue
            _set_aside(report)
            evaluate_baseline(trial, run_dir)
        elif trial["kind"] == "train":
            report = run_dir / "eval_final.json"
            model_path = run_dir / artifacts.FINAL_MODEL
            summary_path = run_dir / artifacts.SUMMARY_FILE
            if not (_lacks_tiers(report) and model_path.is_file() and summary_path.is_file()):
                continue
            summary = artifacts.read_json(summary_path)
            if summary.get("status") != "finished":
                continue
            config, attach = load_trained(model_path, trust_pickle=trust_pickle)
            _set_aside(report)
            final_evaluation(
                attach,
                config,
                run_dir,
                model_path,
                int(trial["seed"]),
                int(summary.get("env_steps", 0)),
            )
        else:
            continue
        log(f"re-evaluated {trial['key']} at the tolerance tiers {list(TIERS)}")
        done.append(str(trial["key"]))
    return done


def check_sweep_dir(sweep_dir: str | Path) -> Path:
    """The sweep directory, which must exist."""
    sweep_dir = Path(sweep_dir)
    if not (sweep_dir / "runs").is_dir():
        raise RunDirectoryError(f"{str(sweep_dir)!r} holds no grid runs (no runs/ directory)")
    return sweep_dir


__all__ = [
    "FINAL_KEYS",
    "HELD_OUT",
    "TIERS",
    "Curve",
    "RunResult",
    "baseline_held",
    "common_budget",
    "curve_band",
    "final_held",
    "held_at",
    "held_of",
    "held_out_shapes",
    "iqm_ci",
    "load_baselines",
    "load_runs",
    "normalise",
    "plot_curves",
    "pool_summaries",
    "reevaluate_missing_tiers",
    "score_matrix",
    "tier_held",
    "with_held_out_pool",
]
