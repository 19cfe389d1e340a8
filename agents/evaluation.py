"""Evaluation of a policy (SB3 model, scripted controller or random) over seeded episodes.

A policy is anything with SB3's ``predict(observation, state, episode_start, deterministic)``.
Episodes are counted per sub-env as in :func:`stable_baselines3.common.evaluation.evaluate_policy`
(env ``i`` runs ``(n + i) // n_envs`` episodes) so short episodes are not over-represented.

Metrics of an episode (issue 13), all from the env's per-step ``info["is_success"]`` (within
tolerance at that step):

- **held success** (the headline, ``success_rate``): within tolerance at the episode's last
  step. (With ``terminate_on_success=True`` the last step is the first one within tolerance,
  so held success equals the reach rate there: that variant measures "reach".)
- **reach rate**: within tolerance at some step;
- **time to reach**: the first step within tolerance, in steps and seconds (``control_dt``),
  averaged over the episodes that reach;
- **time in tolerance**: the fraction of the episode's steps within tolerance;
- **final distances**: the distance terms of the last step's ``info`` (:data:`DISTANCE_KEYS`).

The same success metrics are also recorded at each tolerance tier of
:data:`rolling_env.envs.arguments.TOLERANCE_TIERS` ("tight" = the v1 defaults, the headline
of the results; "loose"), scored per step from the info's per-term distances by
:func:`rolling_env.envs.tasks.within_tolerances`, whatever tolerances the env itself was
configured with (its ``is_success`` stays the env's own headline).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from rolling_env.envs.arguments import TOLERANCE_TIERS, tier_tolerances
from rolling_env.envs.tasks import Task, within_tolerances

DISTANCE_KEYS = ("distance", "distance_object", "distance_sphere", "spin_error")


class Policy(Protocol):
    """The part of SB3's model interface that evaluation uses."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]: ...


class RandomPolicy:
    """Uniformly random actions: the floor every learned policy must beat.

    :param action_space: the env's action space.
    :param seed: seed of the action sampler.
    """

    def __init__(self, action_space: spaces.Space, seed: int | None = None) -> None:
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, None]:
        first = next(iter(observation.values())) if isinstance(observation, dict) else observation
        n_envs = len(first)
        return np.stack([self.action_space.sample() for _ in range(n_envs)]), None


@dataclass(frozen=True)
class SuccessTrace:
    """Success of one episode at one tolerance tier.

    :param held: within tolerance at the last step.
    :param first_success_step: 1-based step of the first step within tolerance (None: never).
    :param steps_in_tolerance: number of steps within tolerance.
    :param length: number of steps of the episode.
    """

    held: bool
    first_success_step: int | None
    steps_in_tolerance: int
    length: int

    @property
    def reached(self) -> bool:
        """Within tolerance at some step of the episode (a held episode has reached)."""
        return self.first_success_step is not None or self.held

    @property
    def time_in_tolerance(self) -> float:
        """Fraction of the episode's steps within tolerance (0 for an empty episode)."""
        return self.steps_in_tolerance / self.length if self.length > 0 else 0.0


@dataclass(frozen=True)
class TierScorer:
    """Scores per-step success at the tolerance tiers from the info's per-term distances.

    :param task: the env's task (which terms count).
    :param sphere_radius: R_s (metres).
    :param tolerances: tier name -> ``(object, sphere, spin)`` thresholds in metres.
    """

    task: Task
    sphere_radius: float
    tolerances: dict[str, tuple[float, float, float]]

    @classmethod
    def standard(cls, task: Task, sphere_radius: float) -> TierScorer:
        """The tiers of :data:`TOLERANCE_TIERS` for this task and sphere."""
        return cls(
            task, sphere_radius, {t: tier_tolerances(t, sphere_radius) for t in TOLERANCE_TIERS}
        )

    def success(self, infos: Iterable[Mapping[str, Any]]) -> dict[str, np.ndarray]:
        """Tier name -> per-env boolean success of one step's infos.

        A distance missing from an info counts as infinitely far (never within tolerance).
        """
        infos = list(infos)
        d_obj, d_sph, spin = (
            np.array([float(info.get(key, math.inf)) for info in infos])
            for key in ("distance_object", "distance_sphere", "spin_error")
        )
        return {
            tier: within_tolerances(self.task, d_obj, d_sph, spin, tol, self.sphere_radius)
            for tier, tol in self.tolerances.items()
        }


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished episode.

    :param episode_return: undiscounted sum of the env's (unnormalised) rewards.
    :param length: number of steps.
    :param is_success: ``info["is_success"]`` at the last step (False if absent): held success.
    :param final: the distance terms of the last ``info`` (:data:`DISTANCE_KEYS`), NaN if absent.
    :param first_success_step: 1-based step of the first ``is_success`` (None: never reached).
    :param steps_in_tolerance: number of steps with ``is_success``.
    :param tiers: tier name -> the episode's success at that tolerance tier (empty when the
        env's task and sphere were unknown).
    """

    episode_return: float
    length: int
    is_success: bool
    final: dict[str, float] = field(default_factory=dict)
    first_success_step: int | None = None
    steps_in_tolerance: int = 0
    tiers: dict[str, SuccessTrace] = field(default_factory=dict)

    @property
    def trace(self) -> SuccessTrace:
        """The episode's success at the env's own tolerance (``is_success``)."""
        return SuccessTrace(
            self.is_success, self.first_success_step, self.steps_in_tolerance, self.length
        )

    @property
    def reached(self) -> bool:
        """Within tolerance at some step of the episode (a held episode has reached)."""
        return self.trace.reached

    @property
    def time_in_tolerance(self) -> float:
        """Fraction of the episode's steps within tolerance (0 for an empty episode)."""
        return self.trace.time_in_tolerance

    def to_dict(self, dt: float | None = None) -> dict[str, Any]:
        """A JSON-serialisable row; ``time_to_reach_s`` if the step length ``dt`` is known."""
        row: dict[str, Any] = {
            "return": self.episode_return,
            "length": self.length,
            "held": self.is_success,
            "reached": self.reached,
            "first_success_step": self.first_success_step,
            "time_in_tolerance": self.time_in_tolerance,
            **{f"final_{k}": v for k, v in self.final.items()},
        }
        for tier, trace in self.tiers.items():
            row[f"held_{tier}"] = trace.held
            row[f"reached_{tier}"] = trace.reached
            row[f"first_success_step_{tier}"] = trace.first_success_step
            row[f"time_in_tolerance_{tier}"] = trace.time_in_tolerance
        if dt is not None:
            row["time_to_reach_s"] = (
                self.first_success_step * dt if self.first_success_step is not None else None
            )
        return row


def _original_reward(venv: VecEnv, rewards: np.ndarray) -> np.ndarray:
    get = getattr(venv, "get_original_reward", None)
    return np.asarray(get() if get is not None else rewards, dtype=np.float64)


def run_episodes(
    policy: Policy,
    venv: VecEnv,
    n_episodes: int,
    *,
    seed: int | None = None,
    deterministic: bool = True,
    tiers: TierScorer | None = None,
) -> list[EpisodeRecord]:
    """Run ``n_episodes`` episodes of ``policy`` in ``venv`` and record each one.

    :param policy: object with SB3's ``predict``.
    :param venv: the evaluation VecEnv (VecNormalize with ``training=False`` if used).
    :param n_episodes: total number of episodes across the sub-envs.
    :param seed: reset seed (sub-env ``i`` gets ``seed + i``) or None to keep the env's seeding.
    :param deterministic: use the deterministic action of stochastic policies.
    :param tiers: scores the tolerance tiers; None: the standard tiers of the venv's task
        and sphere (:func:`tier_scorer_of`; no tiers if the venv has no rolling engine).
    :return: the episode records, in completion order.
    """
    if tiers is None:
        tiers = tier_scorer_of(venv)
    tier_names = tuple(tiers.tolerances) if tiers is not None else ()
    n_envs = venv.num_envs
    targets = np.array([(n_episodes + i) // n_envs for i in range(n_envs)], dtype=int)
    counts = np.zeros(n_envs, dtype=int)
    returns = np.zeros(n_envs)
    lengths = np.zeros(n_envs, dtype=int)
    first_success = np.zeros(n_envs, dtype=int)  # 0: not within tolerance yet
    in_tolerance = np.zeros(n_envs, dtype=int)
    tier_first = {t: np.zeros(n_envs, dtype=int) for t in tier_names}
    tier_in = {t: np.zeros(n_envs, dtype=int) for t in tier_names}
    records: list[EpisodeRecord] = []
    if seed is not None:
        venv.seed(seed)
    observations = venv.reset()
    state = None
    episode_starts = np.ones(n_envs, dtype=bool)
    while (counts < targets).any():
        actions, state = policy.predict(
            observations, state=state, episode_start=episode_starts, deterministic=deterministic
        )
        observations, rewards, dones, infos = venv.step(actions)
        returns += _original_reward(venv, rewards)
        lengths += 1
        # the info of a done step is the episode's last step (SB3 VecEnvs put the reset
        # observation in the observations, not in the info)
        success = np.array([bool(info.get("is_success", False)) for info in infos])
        in_tolerance += success
        first_success = np.where((first_success == 0) & success, lengths, first_success)
        tier_success = tiers.success(infos) if tiers is not None else {}
        for t, hits in tier_success.items():
            tier_in[t] += hits
            tier_first[t] = np.where((tier_first[t] == 0) & hits, lengths, tier_first[t])
        for i in range(n_envs):
            if not dones[i]:
                continue
            if counts[i] < targets[i]:
                info = infos[i]
                final = {k: float(info[k]) for k in DISTANCE_KEYS if k in info}
                records.append(
                    EpisodeRecord(
                        episode_return=float(returns[i]),
                        length=int(lengths[i]),
                        is_success=bool(success[i]),
                        final=final,
                        first_success_step=int(first_success[i]) if first_success[i] else None,
                        steps_in_tolerance=int(in_tolerance[i]),
                        tiers={
                            t: SuccessTrace(
                                held=bool(tier_success[t][i]),
                                first_success_step=int(tier_first[t][i]) or None,
                                steps_in_tolerance=int(tier_in[t][i]),
                                length=int(lengths[i]),
                            )
                            for t in tier_names
                        },
                    )
                )
                counts[i] += 1
            returns[i] = 0.0
            lengths[i] = 0
            first_success[i] = 0
            in_tolerance[i] = 0
            for t in tier_names:
                tier_first[t][i] = 0
                tier_in[t][i] = 0
        episode_starts = np.asarray(dones, dtype=bool)
    return records


def _mean_std(values: Iterable[float]) -> tuple[float | None, float | None]:
    array = np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64)
    if array.size == 0:
        return None, None
    return float(array.mean()), float(array.std())


def _success_summary(traces: list[SuccessTrace], dt: float | None) -> dict[str, Any]:
    """Held success, reach rate, time to reach (steps, and seconds if ``dt``) and time in
    tolerance of episodes at one tolerance."""
    reach_steps = np.array(
        [t.first_success_step for t in traces if t.first_success_step is not None], float
    )
    summary: dict[str, Any] = {
        "success_rate": float(np.mean([t.held for t in traces])),
        "reach_rate": float(np.mean([t.reached for t in traces])),
        "time_to_reach_steps_mean": float(reach_steps.mean()) if reach_steps.size else None,
        "time_to_reach_steps_median": float(np.median(reach_steps)) if reach_steps.size else None,
        "time_in_tolerance_mean": float(np.mean([t.time_in_tolerance for t in traces])),
    }
    if dt is not None:
        for stat in ("mean", "median"):
            steps = summary[f"time_to_reach_steps_{stat}"]
            summary[f"time_to_reach_s_{stat}"] = steps * dt if steps is not None else None
    return summary


def summarize(records: list[EpisodeRecord], dt: float | None = None) -> dict[str, Any]:
    """Held success, reach, time to reach and in tolerance, final distances, return, length.

    :param records: the episodes.
    :param dt: seconds per env step (``control_dt``); adds ``time_to_reach_s_*`` if given.
    :return: a JSON-serialisable mapping with keys ``n_episodes``, ``success_rate`` (held
        success), ``reach_rate``, ``time_to_reach_steps_mean``/``_median`` (over the episodes
        that reach; None if none does), ``time_in_tolerance_mean``,
        ``return_mean``/``return_std``, ``length_mean`` and ``final_<distance key>_mean``/
        ``_std`` for every distance the env reported; ``tiers``: tier name -> the same
        success keys at that tolerance tier (tiers every record has).
    """
    if not records:
        raise ValueError("summarize needs at least one episode record")
    summary: dict[str, Any] = {
        "n_episodes": len(records),
        **_success_summary([r.trace for r in records], dt),
    }
    summary["return_mean"], summary["return_std"] = _mean_std(r.episode_return for r in records)
    summary["length_mean"], summary["length_std"] = _mean_std(float(r.length) for r in records)
    for key in DISTANCE_KEYS:
        if any(key in r.final for r in records):
            mean, std = _mean_std(r.final.get(key, math.nan) for r in records)
            summary[f"final_{key}_mean"], summary[f"final_{key}_std"] = mean, std
    tiers = [t for t in records[0].tiers if all(t in r.tiers for r in records)]
    if tiers:
        summary["tiers"] = {t: _success_summary([r.tiers[t] for r in records], dt) for t in tiers}
    return summary


def _fmt(mean: float | None, std: float | None, digits: int = 3) -> str:
    if mean is None:
        return "n/a"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _engine_configs(venv: VecEnv) -> list[Any]:
    """The engine configs of a RollingContact VecEnv (through wrappers); [] if none."""
    inner: Any = venv
    while hasattr(inner, "venv"):
        inner = inner.venv
    engine = getattr(inner, "engine", None)
    engines = [engine] if engine is not None else []
    if engine is None:
        try:  # single envs in a DummyVecEnv: each holds a one-row engine
            engines = inner.get_attr("engine")
        except AttributeError:
            return []
    # every object and domain-randomisation variant (sphere radius, object scale) of each
    return [c for e in engines if hasattr(e, "config") for c in getattr(e, "configs", [e.config])]


def control_dt_of(venv: VecEnv) -> float | None:
    """Seconds per step of a RollingContact VecEnv (through wrappers), None if unknown."""
    dts = {float(c.control_dt) for c in _engine_configs(venv)}
    return dts.pop() if len(dts) == 1 else None


def tier_scorer_of(venv: VecEnv) -> TierScorer | None:
    """The standard tolerance tiers of a RollingContact VecEnv's task and sphere (None if
    unknown or not the same in every sub-env)."""
    configs = _engine_configs(venv)
    kinds = {(c.task, float(c.sphere_radius)) for c in configs}
    if len(kinds) != 1:
        return None
    task, sphere_radius = kinds.pop()
    return TierScorer.standard(task, sphere_radius)


def markdown_table(results: Mapping[str, Mapping[str, Any]], title: str | None = None) -> str:
    """A Markdown table of per-object summaries (rows: objects)."""
    lines = [f"### {title}", ""] if title else []
    lines += [
        "| object | episodes | held success | reach rate | time in tol. | final distance "
        "| final distance on object (m) | return | episode length |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in results.items():
        reach = s.get("reach_rate")
        in_tol = s.get("time_in_tolerance_mean")
        lines.append(
            f"| {name} | {s['n_episodes']} | {s['success_rate']:.2f} "
            f"| {'n/a' if reach is None else f'{reach:.2f}'} "
            f"| {'n/a' if in_tol is None else f'{in_tol:.2f}'} "
            f"| {_fmt(s.get('final_distance_mean'), s.get('final_distance_std'), 4)} "
            f"| {_fmt(s.get('final_distance_object_mean'), s.get('final_distance_object_std'), 4)} "
            f"| {_fmt(s['return_mean'], s['return_std'], 1)} "
            f"| {_fmt(s['length_mean'], s['length_std'], 1)} |"
        )
    return "\n".join(lines) + "\n"


def write_report(
    results: Mapping[str, Mapping[str, Any]],
    output_dir: str | Path,
    *,
    stem: str = "evaluation",
    metadata: Mapping[str, Any] | None = None,
) -> tuple[Path, Path]:
    """Write ``<stem>.json`` (results + metadata) and ``<stem>.md`` (a table) to ``output_dir``.

    :param stem: a plain file name (no directory part: the reports never leave
        ``output_dir``).
    :return: the JSON and Markdown paths (written atomically).
    """
    from . import artifacts

    stem = artifacts.safe_file_stem(stem)
    output_dir = Path(output_dir)
    json_path = output_dir / f"{stem}.json"
    md_path = output_dir / f"{stem}.md"
    payload = {
        "metadata": dict(metadata or {}),
        "results": {k: dict(v) for k, v in results.items()},
    }
    artifacts.atomic_write_text(json_path, json.dumps(payload, indent=2, default=str) + "\n")
    title = None
    if metadata:
        title = ", ".join(f"{k}={v}" for k, v in metadata.items() if isinstance(v, str | int))
    artifacts.atomic_write_text(md_path, markdown_table(results, title))
    return json_path, md_path


__all__ = [
    "DISTANCE_KEYS",
    "EpisodeRecord",
    "Policy",
    "RandomPolicy",
    "SuccessTrace",
    "TierScorer",
    "control_dt_of",
    "markdown_table",
    "run_episodes",
    "summarize",
    "tier_scorer_of",
    "write_report",
]
