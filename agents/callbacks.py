"""Training callbacks: progress bar, periodic evaluation to CSV, atomic checkpoints, stop flag.

Every file they write goes through :mod:`agents.artifacts` (temporary file + rename), so an
interrupted or failed write never leaves a partial file under a valid name.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization

from . import artifacts
from .evaluation import run_episodes, summarize

EVALUATION_FIELDS = (
    "timesteps",
    "wall_time_s",
    "success_rate",
    "final_distance_mean",
    "return_mean",
    "length_mean",
    "n_episodes",
    "reach_rate",
    "time_in_tolerance_mean",
)
"""Columns of ``evaluations.csv`` (``success_rate`` is held success; the last two were added
for issue 13: a curve written before them reads back with those cells empty)."""


@dataclass
class RunClock:
    """Training wall time of a run across resumes: ``offset_s`` plus this process's time."""

    offset_s: float = 0.0
    _start: float = field(default_factory=time.perf_counter)

    def restart(self) -> None:
        """Start counting this process's part now."""
        self._start = time.perf_counter()

    def session_s(self) -> float:
        """Seconds since :meth:`restart` (this process's part)."""
        return time.perf_counter() - self._start

    def total_s(self) -> float:
        """Wall time of the whole run so far (seconds)."""
        return self.offset_s + self.session_s()


def read_evaluation_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of an ``evaluations.csv`` (empty if the file does not exist)."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        return [row for row in csv.DictReader(handle) if row.get("timesteps")]


def write_evaluation_rows(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """Atomically (re)write ``evaluations.csv`` with the header and ``rows``."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(EVALUATION_FIELDS)
    for row in rows:
        writer.writerow(["" if row.get(k) is None else row[k] for k in EVALUATION_FIELDS])
    artifacts.atomic_write_text(path, buffer.getvalue())


def read_best_score(best_model_path: str | Path) -> tuple[float, float]:
    """(success rate, mean return) of the saved best model, or (-inf, -inf) if there is none."""
    meta = artifacts.checkpoint_metadata(best_model_path)
    if meta is None or not Path(best_model_path).is_file():
        return (-float("inf"), -float("inf"))
    try:
        ret = meta["return_mean"]
        return (float(meta["success_rate"]), float(ret) if ret is not None else -float("inf"))
    except (KeyError, TypeError, ValueError):
        return (-float("inf"), -float("inf"))


def planned_steps(model: Any, remaining: int) -> int:
    """The env steps ``model.learn`` really takes to do ``remaining`` more: SB3 stops only
    between rollouts, so it rounds up to whole rollouts of ``n_steps x n_envs`` (on-policy)
    or of ``train_freq x n_envs`` (off-policy, ``train_freq`` in steps).

    :param model: an SB3 algorithm with its env set.
    :param remaining: env steps still to train (``total_timesteps - num_timesteps``).
    """
    n_envs = int(model.n_envs)
    chunk = n_envs
    if isinstance(model, OnPolicyAlgorithm):
        chunk = int(model.n_steps) * n_envs
    elif isinstance(model, OffPolicyAlgorithm):
        frequency = model.train_freq
        if isinstance(frequency, TrainFreq) and frequency.unit == TrainFrequencyUnit.STEP:
            chunk = int(frequency.frequency) * n_envs
    return -(-max(remaining, 0) // chunk) * chunk


class TqdmProgressBar(BaseCallback):
    """A progress bar over env steps (SB3's own needs ``rich``; this needs only ``tqdm``);
    its total is what SB3 will train (:func:`planned_steps`), not the requested budget."""

    def __init__(self) -> None:
        super().__init__()
        self._bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        total = planned_steps(self.model, self.locals["total_timesteps"] - self.model.num_timesteps)
        self._bar = tqdm(
            total=total, desc="training", unit="step", dynamic_ncols=True, smoothing=0.1
        )

    def _on_step(self) -> bool:
        self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self._bar.close()


class StopFlag:
    """Set by a signal handler; :class:`StopOnFlag` ends ``learn`` at the next env step."""

    def __init__(self) -> None:
        self.signal_number: int | None = None

    def set(self, signal_number: int) -> None:
        self.signal_number = signal_number

    def __bool__(self) -> bool:
        return self.signal_number is not None


class StopOnFlag(BaseCallback):
    """Return False from ``on_step`` (SB3's way to end ``learn``) once ``flag`` is set."""

    def __init__(self, flag: StopFlag) -> None:
        super().__init__()
        self.flag = flag

    def _on_step(self) -> bool:
        return not self.flag


class AtomicCheckpoint(BaseCallback):
    """Checkpoints every ``save_freq`` calls (SB3 CheckpointCallback layout), all atomic.

    Each checkpoint is the model zip, its VecNormalize statistics (JSON and pickle), the
    replay buffer (off-policy) and, written last, ``rl_model_<N>_steps.json`` with the env
    steps, algorithm, seed and the run's wall time.

    :param save_freq: calls of ``on_step`` (one per vectorised step) between checkpoints.
    :param run_dir: the run directory.
    :param replay_buffer: also save the replay buffer.
    :param metadata: extra metadata (algo, seed, ...) stored with every checkpoint.
    :param clock: the run's wall-time clock.
    """

    def __init__(
        self,
        save_freq: int,
        run_dir: str | Path,
        *,
        replay_buffer: bool,
        metadata: dict[str, Any],
        clock: RunClock,
    ) -> None:
        super().__init__()
        self.save_freq = save_freq
        self.run_dir = Path(run_dir)
        self.replay_buffer = replay_buffer
        self.metadata = dict(metadata)
        self.clock = clock

    def _on_step(self) -> bool:
        if self.save_freq > 0 and self.n_calls % self.save_freq == 0:
            self.save(self.model)
        return True

    def save(self, model: Any) -> Path:
        """Save a checkpoint of ``model`` at its current env steps; return the zip's path."""
        steps = int(model.num_timesteps)
        meta = {
            **self.metadata,
            "env_steps": steps,
            "wall_time_s": round(self.clock.total_s(), 3),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        return artifacts.save_model(
            model,
            artifacts.checkpoint_path(self.run_dir, steps),
            replay_buffer=self.replay_buffer,
            metadata=meta,
        )


class PeriodicEvaluation(BaseCallback):
    """Evaluate every ``eval_freq`` env steps; log to SB3's logger and to ``evaluations.csv``.

    :param make_eval_env: builds the evaluation VecEnv (VecNormalize wrappers are synced from
        the training env before every evaluation).
    :param eval_freq: env steps between evaluations (also evaluates at the start).
    :param n_episodes: episodes per evaluation.
    :param csv_path: file the rows (:data:`EVALUATION_FIELDS`) are appended to.
    :param seed: reset seed of every evaluation (same episodes each time, comparable curves).
    :param best_model_path: where to save the model with the best success rate (and return),
        or None.
    :param deterministic: evaluate the deterministic action.
    :param clock: the run's wall-time clock (continues across resumes), default a new one.
    :param announce: called with a line saying what the first evaluation does (it runs
        before any training step), or None.

    Rows already in ``csv_path`` are kept (a resumed run continues the curve); if the last
    one is at the current env steps, the initial evaluation is skipped (no duplicate row).
    The best score starts from the saved best model's (``best_model.json``), so a resumed
    run never replaces the best model by a worse one.
    """

    def __init__(
        self,
        make_eval_env: Callable[[], VecEnv],
        *,
        eval_freq: int,
        n_episodes: int,
        csv_path: str | Path,
        seed: int,
        best_model_path: str | Path | None = None,
        deterministic: bool = True,
        clock: RunClock | None = None,
        announce: Callable[[str], None] | None = None,
    ) -> None:
        super().__init__()
        self._announce = announce
        self._make_eval_env = make_eval_env
        self.eval_freq = eval_freq
        self.n_episodes = n_episodes
        self.csv_path = Path(csv_path)
        self.seed = seed
        self.best_model_path = Path(best_model_path) if best_model_path else None
        self.deterministic = deterministic
        self.eval_env: VecEnv | None = None
        self.best_score: tuple[float, float] = (
            read_best_score(self.best_model_path)
            if self.best_model_path is not None
            else (-float("inf"), -float("inf"))
        )
        self._own_clock = clock is None
        self.clock = clock if clock is not None else RunClock()
        self._rows: list[dict[str, Any]] = []
        self._last_eval = -1

    def _on_training_start(self) -> None:
        if self._own_clock:
            self.clock.restart()
        self.eval_env = self._make_eval_env()
        self._rows = list(read_evaluation_rows(self.csv_path))
        if self._rows and int(float(self._rows[-1]["timesteps"])) == self.num_timesteps:
            self._last_eval = self.num_timesteps
        else:
            if self._announce is not None:
                self._announce(
                    f"evaluating the policy before training ({self.n_episodes} episodes), "
                    f"then every {self.eval_freq} env steps: the learning curve"
                )
            self._evaluate()

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last_eval >= self.eval_freq:
            self._evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.num_timesteps != self._last_eval:
            self._evaluate()
        if self.eval_env is not None:
            self.eval_env.close()

    def _evaluate(self) -> None:
        assert self.eval_env is not None
        if isinstance(self.eval_env, VecNormalize):
            sync_envs_normalization(self.training_env, self.eval_env)
        records = run_episodes(
            self.model,
            self.eval_env,
            self.n_episodes,
            seed=self.seed,
            deterministic=self.deterministic,
        )
        summary = summarize(records)
        self._last_eval = self.num_timesteps
        row = {
            "timesteps": self.num_timesteps,
            "wall_time_s": round(self.clock.total_s(), 2),
            **{k: summary.get(k) for k in EVALUATION_FIELDS[2:]},
        }
        self._rows.append(row)
        write_evaluation_rows(self.csv_path, self._rows)
        self.logger.record("eval/success_rate", summary["success_rate"])
        self.logger.record("eval/mean_reward", summary["return_mean"])
        self.logger.record("eval/mean_ep_length", summary["length_mean"])
        if summary.get("final_distance_mean") is not None:
            self.logger.record("eval/final_distance", summary["final_distance_mean"])
        ret = summary["return_mean"]
        score = (float(summary["success_rate"]), float(ret) if ret is not None else -float("inf"))
        if self.best_model_path is not None and score > self.best_score:
            artifacts.save_model(
                self.model,
                self.best_model_path,
                metadata={
                    "timesteps": int(self.num_timesteps),
                    "success_rate": score[0],
                    "return_mean": ret,
                },
            )
            self.best_score = score
