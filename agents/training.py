"""Training and evaluation workflows behind ``train.py``.

:func:`train` builds the env and model from a configuration, trains with checkpoints and
periodic evaluation, saves the final model with its VecNormalize statistics and evaluates it
on every object; :func:`evaluate_policy_on_objects` is the evaluation used by both training
and ``train.py evaluate``.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv

from agents import artifacts
from agents.callbacks import PeriodicEvaluation, TqdmProgressBar
from agents.config import OFF_POLICY, ExperimentConfig, algorithm_class, parse_config
from agents.envs import env_kwargs_for_object, is_rolling_contact, make_vec_env, wrap_normalize
from agents.evaluation import Policy, run_episodes, summarize, write_report
from agents.models import build_model, check_policy_matches_env, check_spaces_match, load_model
from rolling_env.errors import ConfigError

#: Seed offset of evaluation episodes, so they never coincide with training resets.
EVAL_SEED_OFFSET = 1_000_000


@dataclass(frozen=True)
class TrainingResult:
    """What :func:`train` produced.

    :param run_dir: the run directory.
    :param model_path: the final model.
    :param env_steps: env steps trained in total (including a resumed run's earlier steps).
    :param wall_time_s: wall time of this call's ``learn`` (seconds).
    :param final_eval: per-object summaries of the final evaluation.
    """

    run_dir: Path
    model_path: Path
    env_steps: int
    wall_time_s: float
    final_eval: dict[str, dict[str, Any]]


def default_run_dir(config: ExperimentConfig, seed: int, root: str | Path = "runs") -> Path:
    """``runs/<config name>/<object or env id>/seed<seed>``."""
    return Path(root) / config.name / (config.object_name or config.env_id) / f"seed{seed}"


def make_eval_env(
    config: ExperimentConfig,
    object_name: str | None,
    *,
    n_envs: int,
    seed: int | None,
    stats_path: str | Path | None = None,
    render_mode: str | None = None,
) -> VecEnv:
    """An evaluation VecEnv for ``config`` on ``object_name`` with frozen normalisation."""
    venv = make_vec_env(
        config.env_id,
        env_kwargs_for_object(config, object_name),
        n_envs,
        seed=seed,
        vec_env=config.vec_env,
        render_mode=render_mode,
    )
    gamma = float(config.algo_kwargs.get("gamma", 0.99))
    return wrap_normalize(
        venv, config.normalize, gamma=gamma, stats_path=stats_path, training=False
    )


def evaluation_objects(config: ExperimentConfig) -> list[str | None]:
    """Objects of the final evaluation (None: the env as configured, for non-RollingContact ids)."""
    if not is_rolling_contact(config.env_id):
        return [None]
    return list(config.eval.eval_objects)


def evaluate_policy_on_objects(
    make_policy: Callable[[VecEnv], Policy],
    config: ExperimentConfig,
    *,
    objects: Sequence[str | None],
    n_episodes: int,
    seed: int,
    stats_path: str | Path | None = None,
    n_envs: int | None = None,
    deterministic: bool = True,
) -> dict[str, dict[str, Any]]:
    """Evaluate a policy on several objects; one summary (see :func:`summarize`) per object.

    :param make_policy: returns the policy for a given evaluation env (an SB3 model ignores
        the env; the scripted controller reads the env's state).
    :param config: the configuration the policy was trained with (env id and kwargs).
    :param objects: objects to evaluate on (None: the env as configured).
    :param n_episodes: episodes per object.
    :param seed: reset seed; the same seed gives the same initial states and goals.
    :param stats_path: VecNormalize statistics of the policy, or None.
    :param n_envs: parallel evaluation envs (default ``config.eval.n_eval_envs``).
    """
    results: dict[str, dict[str, Any]] = {}
    for object_name in objects:
        venv = make_eval_env(
            config,
            object_name,
            n_envs=min(n_envs or config.eval.n_eval_envs, n_episodes),
            seed=seed,
            stats_path=stats_path,
        )
        try:
            policy = make_policy(venv)
            records = run_episodes(policy, venv, n_episodes, seed=seed, deterministic=deterministic)
        finally:
            venv.close()
        results[object_name or config.env_id] = summarize(records)
    return results


def _machine() -> str:
    return f"{platform.node()} ({platform.processor() or platform.machine()}), torch threads 1"


def train(
    config: ExperimentConfig,
    *,
    seed: int,
    run_dir: str | Path | None = None,
    resume_from: str | Path | None = None,
    progress_bar: bool = True,
    verbose: int = 0,
    final_eval: bool = True,
) -> TrainingResult:
    """Train ``config`` with ``seed``; checkpoints, evaluations and logs go to ``run_dir``.

    :param config: resolved configuration.
    :param seed: seed of the env, the model and the evaluations.
    :param run_dir: output directory (default :func:`default_run_dir`).
    :param resume_from: a checkpoint ``.zip`` to continue from (its VecNormalize statistics
        and, for off-policy algorithms, replay buffer are loaded too); training continues up
        to ``config.n_timesteps`` env steps in total.
    :param progress_bar: show a tqdm progress bar.
    :param verbose: SB3 verbosity (1 also prints the logger table to stdout).
    :param final_eval: evaluate on every object of ``config.eval.eval_objects`` at the end.
    """
    torch.set_num_threads(1)
    run_dir = Path(run_dir) if run_dir is not None else default_run_dir(config, seed)
    set_random_seed(seed)
    venv = make_vec_env(  # before any file is written: bad env arguments leave no run dir
        config.env_id,
        config.env_kwargs,
        config.n_envs,
        seed=seed,
        vec_env=config.vec_env,
    )
    artifacts.save_config(config.to_dict(), run_dir)
    gamma = float(config.algo_kwargs.get("gamma", 0.99))
    if resume_from is not None:
        resume_from = Path(resume_from)
        if not resume_from.is_file():
            raise ConfigError(f"checkpoint {str(resume_from)!r} does not exist")
        venv = wrap_normalize(
            venv, config.normalize, gamma=gamma, stats_path=artifacts.stats_path_for(resume_from)
        )
        check_policy_matches_env(config, venv)
        model = algorithm_class(config.algo).load(str(resume_from), env=venv, device="cpu")
        check_spaces_match(model, venv, str(resume_from))
        buffer = artifacts.replay_buffer_path_for(resume_from)
        if config.algo in OFF_POLICY and buffer.is_file():
            model.load_replay_buffer(str(buffer))
        log_dir = run_dir / "logs" / f"resume_{model.num_timesteps}"
    else:
        venv = wrap_normalize(venv, config.normalize, gamma=gamma)
        model = build_model(config, venv, seed=seed, verbose=verbose)
        log_dir = run_dir / "logs"
    formats = ["csv", "tensorboard"] + (["stdout"] if verbose else [])
    model.set_logger(configure(str(log_dir), formats))

    n_envs = config.n_envs
    callbacks = []
    if progress_bar:
        callbacks.append(TqdmProgressBar())
    if config.eval.checkpoint_freq > 0:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(config.eval.checkpoint_freq // n_envs, 1),
                save_path=str(run_dir / artifacts.CHECKPOINT_DIR),
                name_prefix=artifacts.CHECKPOINT_PREFIX,
                save_vecnormalize=True,
                save_replay_buffer=config.algo in OFF_POLICY,
            )
        )
    eval_seed = EVAL_SEED_OFFSET + seed
    if config.eval.eval_freq > 0:
        callbacks.append(
            PeriodicEvaluation(
                lambda: make_eval_env(
                    config,
                    config.object_name,
                    n_envs=min(config.eval.n_eval_envs, config.eval.n_eval_episodes),
                    seed=eval_seed,
                ),
                eval_freq=config.eval.eval_freq,
                n_episodes=config.eval.n_eval_episodes,
                csv_path=run_dir / "evaluations.csv",
                seed=eval_seed,
                best_model_path=run_dir / artifacts.BEST_MODEL,
                deterministic=config.eval.deterministic,
            )
        )

    remaining = config.n_timesteps - model.num_timesteps
    start = time.perf_counter()
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=CallbackList(callbacks),
            reset_num_timesteps=resume_from is None,
        )
    wall = time.perf_counter() - start
    model_path = artifacts.save_model(model, run_dir / artifacts.FINAL_MODEL)
    summary = {
        "config": config.name,
        "algo": config.algo,
        "env_id": config.env_id,
        "env_kwargs": config.env_kwargs,
        "object": config.object_name,
        "seed": seed,
        "n_envs": n_envs,
        "env_steps": int(model.num_timesteps),
        "wall_time_s": round(wall, 2),
        "steps_per_s": round(max(remaining, 0) / wall, 1) if wall > 0 else None,
        "resumed_from": str(resume_from) if resume_from else None,
        "machine": _machine(),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (run_dir / "training_summary.json").write_text(json.dumps(summary, indent=2) + "\n")

    results: dict[str, dict[str, Any]] = {}
    if final_eval:
        results = evaluate_policy_on_objects(
            lambda _env: model,
            config,
            objects=evaluation_objects(config),
            n_episodes=config.eval.n_final_eval_episodes,
            seed=eval_seed,
            stats_path=artifacts.stats_path_for(model_path)
            if config.normalize is not None
            else None,
            deterministic=config.eval.deterministic,
        )
        write_report(
            results,
            run_dir,
            stem="eval_final",
            metadata={
                "policy": f"{config.algo} ({config.name})",
                "trained_on": config.object_name or config.env_id,
                "seed": seed,
                "env_steps": int(model.num_timesteps),
                "eval_seed": eval_seed,
            },
        )
    venv.close()
    return TrainingResult(run_dir, model_path, int(model.num_timesteps), wall, results)


def load_trained(model_path: str | Path) -> tuple[ExperimentConfig, Callable[[VecEnv], Policy]]:
    """The configuration of a saved model and a factory loading it for an evaluation env.

    :raises ConfigError: if the model or its config.yaml is missing, or the spaces differ.
    """
    model_path = Path(model_path)
    raw, config_path = artifacts.read_run_config(model_path)
    config = parse_config(raw, name=config_path.parent.name, source=str(config_path))

    def attach(venv: VecEnv) -> Policy:
        return load_model(model_path, config.algo, venv)

    return config, attach
