"""Training callbacks: a plain-tqdm progress bar and a periodic evaluation that logs to CSV."""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization

from agents.evaluation import run_episodes, summarize

EVALUATION_FIELDS = (
    "timesteps",
    "wall_time_s",
    "success_rate",
    "final_distance_mean",
    "return_mean",
    "length_mean",
    "n_episodes",
)


class TqdmProgressBar(BaseCallback):
    """A progress bar over env steps (SB3's own needs ``rich``; this needs only ``tqdm``)."""

    def __init__(self) -> None:
        super().__init__()
        self._bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        total = self.locals["total_timesteps"] - self.model.num_timesteps
        self._bar = tqdm(total=total, unit="step", dynamic_ncols=True, smoothing=0.1)

    def _on_step(self) -> bool:
        self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self._bar.close()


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
    ) -> None:
        super().__init__()
        self._make_eval_env = make_eval_env
        self.eval_freq = eval_freq
        self.n_episodes = n_episodes
        self.csv_path = Path(csv_path)
        self.seed = seed
        self.best_model_path = Path(best_model_path) if best_model_path else None
        self.deterministic = deterministic
        self.eval_env: VecEnv | None = None
        self.best_score: tuple[float, float] = (-float("inf"), -float("inf"))
        self._last_eval = -1
        self._start_time = 0.0

    def _on_training_start(self) -> None:
        self.eval_env = self._make_eval_env()
        self._start_time = time.perf_counter()
        new_file = not self.csv_path.exists()
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        if new_file:
            with self.csv_path.open("w", newline="") as handle:
                csv.writer(handle).writerow(EVALUATION_FIELDS)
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
        wall = time.perf_counter() - self._start_time
        row = {
            "timesteps": self.num_timesteps,
            "wall_time_s": round(wall, 2),
            **{k: summary.get(k) for k in EVALUATION_FIELDS[2:]},
        }
        with self.csv_path.open("a", newline="") as handle:
            csv.writer(handle).writerow(
                ["" if row[k] is None else row[k] for k in EVALUATION_FIELDS]
            )
        self.logger.record("eval/success_rate", summary["success_rate"])
        self.logger.record("eval/mean_reward", summary["return_mean"])
        self.logger.record("eval/mean_ep_length", summary["length_mean"])
        if summary.get("final_distance_mean") is not None:
            self.logger.record("eval/final_distance", summary["final_distance_mean"])
        score = (summary["success_rate"], summary["return_mean"])
        if self.best_model_path is not None and score > self.best_score:
            self.best_score = score
            from agents.artifacts import save_model

            save_model(self.model, self.best_model_path)
