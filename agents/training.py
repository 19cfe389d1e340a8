"""Training and evaluation workflows behind ``train.py``.

:func:`train` validates everything first (configuration, objects, the resume checkpoint, the
run directory and its lock), then builds the env and model, trains with atomic checkpoints
and periodic evaluation, saves the final model with its VecNormalize statistics and
evaluates it on every object; :func:`evaluate_policy_on_objects` is the evaluation used by
both training and ``train.py evaluate``.

Faults are handled so that nothing already written is lost: an existing run is never
overwritten silently, two processes never write one run directory, a failed check leaves
``config.yaml`` untouched, SIGINT/SIGTERM save a final checkpoint and report the resume
command (:class:`TrainingInterrupted`), and a resumed run continues its evaluation curve,
wall time and best model consistently.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import pickle
import platform
import re
import shlex
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv

from rolling_env.catalog import SET_PREFIX
from rolling_env.errors import (
    ArtifactWriteError,
    CheckpointError,
    EnvMismatchError,
    RunDirectoryError,
)

from . import artifacts
from .callbacks import (
    AtomicCheckpoint,
    PeriodicEvaluation,
    RunClock,
    StopFlag,
    StopOnFlag,
    TqdmProgressBar,
    read_evaluation_rows,
    write_evaluation_rows,
)
from .config import (
    OFF_POLICY,
    ExperimentConfig,
    absolute_object,
    check_object,
    check_seed,
    object_label,
    parse_config,
)
from .curves import learning_curve_skip_reason, write_learning_curve
from .envs import (
    check_env_kwargs,
    env_kwargs_for_object,
    is_rolling_contact,
    make_vec_env,
    wrap_normalize,
)
from .evaluation import Policy, control_dt_of, run_episodes, summarize, write_report
from .models import (
    build_model,
    check_model_algorithm,
    check_policy_matches_env,
    check_spaces_match,
    load_checkpoint,
    load_model,
    space_signature,
)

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
    :param wall_time_total_s: training wall time of the whole run, across resumes (seconds).
    :param learning_curve: ``learning_curve.png`` of the periodic evaluations, or None.
    :param learning_curve_note: why there is no learning curve (None if there is one).
    """

    run_dir: Path
    model_path: Path
    env_steps: int
    wall_time_s: float
    final_eval: dict[str, dict[str, Any]]
    wall_time_total_s: float = 0.0
    learning_curve: Path | None = None
    learning_curve_note: str | None = None


class TrainingInterrupted(Exception):
    """SIGINT or SIGTERM ended training; a final checkpoint was saved (if any steps ran).

    :param signal_number: the signal received.
    :param env_steps: env steps trained when training stopped.
    :param checkpoint: the checkpoint to resume from, or None.
    :param resume_command: the exact command that continues the run.
    """

    def __init__(
        self,
        signal_number: int,
        env_steps: int,
        checkpoint: Path | None,
        resume_command: str | None,
    ) -> None:
        self.signal_number = signal_number
        self.env_steps = env_steps
        self.checkpoint = checkpoint
        self.resume_command = resume_command
        name = signal.Signals(signal_number).name
        text = f"training interrupted by {name} at {env_steps} env steps"
        if checkpoint is not None:
            text += f"; saved checkpoint {str(checkpoint)!r}\nresume with: {resume_command}"
        else:
            text += "; no checkpoint to resume from"
        super().__init__(text)

    @property
    def exit_code(self) -> int:
        """The shell convention for a process ended by a signal: 128 + signal number."""
        return 128 + self.signal_number


def default_run_dir(config: ExperimentConfig, seed: int, root: str | Path = "runs") -> Path:
    """``runs/<config name>/<object>/seed<seed>``.

    ``<object>`` is the built-in name, a file's stem (``/data/scan.npy`` -> ``scan``;
    ``file-carrot`` for a file named like a built-in object) or the env id.
    """
    label = object_label(config.object_name, config.env_id)
    return Path(root) / artifacts.file_label(config.name) / label / f"seed{seed}"


def make_eval_env(
    config: ExperimentConfig,
    object_name: str | None,
    *,
    n_envs: int,
    seed: int | None,
    stats_path: str | Path | None = None,
    render_mode: str | None = None,
    trust_pickle: bool = False,
) -> VecEnv:
    """An evaluation VecEnv for ``config`` on ``object_name`` with frozen normalisation.

    :param trust_pickle: read the statistics from their pickle if the JSON twin is missing.
    """
    venv = make_vec_env(
        config.env_id,
        env_kwargs_for_object(config, object_name),
        n_envs,
        seed=seed,
        vec_env=config.vec_env,
        render_mode=render_mode,
        residual=config.residual,
    )
    gamma = float(config.algo_kwargs.get("gamma", 0.99))
    return wrap_normalize(
        venv,
        config.normalize,
        gamma=gamma,
        stats_path=stats_path,
        training=False,
        trust_pickle=trust_pickle,
    )


def evaluation_objects(config: ExperimentConfig) -> list[str | None]:
    """Objects of the final evaluation: the training object first (a scan given with
    ``--object`` is evaluated too), then ``eval.eval_objects`` (None: the env as configured,
    for non-RollingContact ids).

    The training object is added only when it is one shape (a name, ``random-<seed>`` or a
    file), never the bank of a multi-object env (``"random"``, an object set
    ``"set:<folder>@train"``: list its test split in ``eval.eval_objects`` to measure
    held-out objects).
    """
    if not is_rolling_contact(config.env_id):
        return [None]
    objects: list[str | None] = list(config.eval.eval_objects)
    trained_on = config.object_name
    if trained_on is None or trained_on.lower() == "random" or trained_on.startswith(SET_PREFIX):
        return objects
    same = {str(absolute_object(name) or name).lower() for name in config.eval.eval_objects}
    if str(absolute_object(trained_on) or trained_on).lower() not in same:
        objects.insert(0, trained_on)
    return objects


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
    trust_pickle: bool = False,
) -> dict[str, dict[str, Any]]:
    """Evaluate a policy on several objects; one summary (see :func:`summarize`) per object,
    with the per-episode rows (:meth:`EpisodeRecord.to_dict`) under ``"episodes"``.

    :param make_policy: returns the policy for a given evaluation env (an SB3 model ignores
        the env; the scripted controller reads the env's state).
    :param config: the configuration the policy was trained with (env id and kwargs).
    :param objects: objects to evaluate on (None: the env as configured).
    :param n_episodes: episodes per object.
    :param seed: reset seed; the same seed gives the same initial states and goals.
    :param stats_path: VecNormalize statistics of the policy, or None.
    :param n_envs: parallel evaluation envs (default ``config.eval.n_eval_envs``).
    :param trust_pickle: read VecNormalize statistics from their pickle if the JSON is missing.
    """
    results: dict[str, dict[str, Any]] = {}
    for object_name in objects:
        venv = make_eval_env(
            config,
            object_name,
            n_envs=min(n_envs or config.eval.n_eval_envs, n_episodes),
            seed=seed,
            stats_path=stats_path,
            trust_pickle=trust_pickle,
        )
        try:
            policy = make_policy(venv)
            records = run_episodes(policy, venv, n_episodes, seed=seed, deterministic=deterministic)
            dt = control_dt_of(venv)
        finally:
            venv.close()
        results[object_name or config.env_id] = {
            **summarize(records, dt),
            "episodes": [record.to_dict(dt) for record in records],
        }
    return results


def _machine() -> str:
    return f"{platform.node()} ({platform.processor() or platform.machine()}), torch threads 1"


#: the training command of a clone (``rolling-env train`` when installed; see :func:`train`).
DEFAULT_COMMAND = "python train.py"


def resume_command(checkpoint: Path, seed: int, command: str = DEFAULT_COMMAND) -> str:
    """The command line that continues a run from ``checkpoint``.

    :param command: the training command the run was started with, e.g. ``rolling-env train``.
    """
    return f"{command} --resume {shlex.quote(str(checkpoint))} --seed {seed}"


_ENV_VERSION = re.compile(r"-v(\d+)$")


def env_signature(env_id: str, venv: VecEnv) -> dict[str, Any]:
    """What a checkpoint records of its env: id, id version and the spaces (JSON data)."""
    match = _ENV_VERSION.search(env_id)
    return json.loads(
        json.dumps(
            {
                "id": env_id,
                "version": int(match.group(1)) if match else None,
                "observation_space": space_signature(venv.observation_space),
                "action_space": space_signature(venv.action_space),
            }
        )
    )


def _recorded_env(checkpoint: Path) -> dict[str, Any] | None:
    meta = artifacts.checkpoint_metadata(checkpoint) or {}
    env = meta.get("env")
    return env if isinstance(env, dict) else None


def check_resume_env(
    checkpoint: Path, config: ExperimentConfig, *, allow_mismatch: bool = False
) -> None:
    """Refuse to resume ``checkpoint`` on another env id or version than it recorded.

    Checkpoints written before the env was recorded are resumed with a warning.

    :raises EnvMismatchError: naming both ids (unless ``allow_mismatch``, then a warning).
    """
    recorded = _recorded_env(checkpoint)
    if recorded is None:
        warnings.warn(
            f"{str(checkpoint)!r} records no env id (written by an older version): cannot "
            f"check that it resumes on the env it was trained on ({config.env_id!r} now)",
            UserWarning,
            stacklevel=2,
        )
        return
    if recorded.get("id") == config.env_id:
        return
    text = (
        f"{str(checkpoint)!r} was trained on {recorded.get('id')!r} (version "
        f"{recorded.get('version')}) but the configuration names {config.env_id!r}"
    )
    if allow_mismatch:
        warnings.warn(f"--allow-env-mismatch: {text}; resuming anyway", UserWarning, stacklevel=2)
        return
    raise EnvMismatchError(
        f"{text}; resume without --config (the run's config.yaml is used), with the "
        f"configuration it was trained with, or pass --allow-env-mismatch to continue it on "
        f"the other env on purpose"
    )


def check_resume_spaces(checkpoint: Path, venv: VecEnv, *, allow_mismatch: bool = False) -> None:
    """Refuse to resume ``checkpoint`` on an env whose spaces differ from the recorded ones
    (even with ``allow_mismatch``: a policy cannot act in other spaces).

    :raises EnvMismatchError: naming the recorded and the current spaces.
    """
    recorded = _recorded_env(checkpoint)
    if recorded is None:
        return
    current = env_signature(str(recorded.get("id", "")), venv)
    for key in ("observation_space", "action_space"):
        if recorded.get(key) != current[key]:
            raise EnvMismatchError(
                f"{str(checkpoint)!r} was trained with {key.replace('_', ' ')} "
                f"{recorded.get(key)} but this env has {current[key]}; resume it on the env "
                f"variant it was trained on (same id, task and slip setting)"
            )


def validate_for_training(config: ExperimentConfig) -> ExperimentConfig:
    """Check what static validation of the YAML cannot: env kwargs, objects (files exist).

    :return: ``config`` with file objects made absolute (the run's config.yaml then works
        from any directory).
    :raises ConfigError: naming the key and the allowed values.
    """
    check_env_kwargs(config.env_id, config.env_kwargs)
    env_kwargs = dict(config.env_kwargs)
    if isinstance(env_kwargs.get("object"), str):
        env_kwargs["object"] = absolute_object(
            check_object(env_kwargs["object"], "env.kwargs.object")
        )
    eval_objects = config.eval.eval_objects
    if is_rolling_contact(config.env_id):
        eval_objects = tuple(
            absolute_object(check_object(name, "eval.eval_objects entry")) or name
            for name in eval_objects
        )
    object_name = config.object_name
    if object_name is not None and isinstance(env_kwargs.get("object"), str):
        object_name = env_kwargs["object"]
    return dataclasses.replace(
        config.with_env_kwargs(env_kwargs),
        object_name=object_name,
        eval=dataclasses.replace(config.eval, eval_objects=eval_objects),
    )


def _refusal(run_dir: Path, state: str, command: str) -> RunDirectoryError:
    options = (
        "pass --overwrite to replace it, --new-run-dir to write to a new suffixed directory "
        "next to it, or choose another --run-dir"
    )
    if state == "finished":
        return RunDirectoryError(
            f"run directory {str(run_dir)!r} already holds a finished run; {options}"
        )
    with contextlib.suppress(Exception):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            latest = artifacts.latest_checkpoint(run_dir)
        if latest is not None:
            return RunDirectoryError(
                f"run directory {str(run_dir)!r} holds an unfinished run; continue it with "
                f"`{command} --resume {shlex.quote(str(latest))}`, or {options}"
            )
    return RunDirectoryError(f"run directory {str(run_dir)!r} holds an unfinished run; {options}")


def _claim_run_dir(
    run_dir: Path, *, in_place: bool, overwrite: bool, new_run_dir: bool, command: str
) -> tuple[Path, artifacts.RunLock, bool]:
    """Lock ``run_dir`` (or a suffixed sibling) and check that it may be written.

    :return: the directory, its held lock, and whether this call created the directory.
    """
    for _attempt in range(100):
        artifacts.run_state(run_dir)  # a file: RunDirectoryError
        created = not run_dir.exists()
        lock = artifacts.RunLock(run_dir)
        try:
            lock.acquire()
        except RunDirectoryError:
            if new_run_dir and not in_place:
                run_dir = artifacts.suffixed_run_dir(run_dir)
                continue
            raise
        state = artifacts.run_state(run_dir)
        if in_place or state in ("absent", "empty"):
            return run_dir, lock, created
        if overwrite:
            artifacts.clear_run_artifacts(run_dir)
            print(f"--overwrite: removed the previous run's files from {run_dir}", flush=True)
            return run_dir, lock, created
        lock.release()
        if not new_run_dir:
            raise _refusal(run_dir, state, command)
        run_dir = artifacts.suffixed_run_dir(run_dir)
        print(f"{state} run found; writing this run to {run_dir} instead", flush=True)
    raise RunDirectoryError(f"could not find a free run directory next to {str(run_dir)!r}")


@contextlib.contextmanager
def _stop_on_signals(flag: StopFlag, enabled: bool) -> Iterator[None]:
    """SIGINT/SIGTERM set ``flag`` (training stops after the current step); a second one
    raises KeyboardInterrupt. Only in the main thread (signal handlers live there)."""
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signal_number: int, _frame: Any) -> None:
        if flag:
            raise KeyboardInterrupt
        flag.set(signal_number)
        name = signal.Signals(signal_number).name
        print(
            f"\n{name} received: stopping after this step and saving a checkpoint "
            f"(send it again to stop at once)",
            file=sys.stderr,
            flush=True,
        )

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _prepare_resumed_curve(run_dir: Path, start_steps: int) -> float:
    """Keep ``evaluations.csv`` rows up to ``start_steps`` (a copy of the whole file is kept
    as ``evaluations_before_resume_<N>.csv`` if later rows are dropped); return the wall time
    of the last kept row (seconds)."""
    csv_path = run_dir / artifacts.EVALUATIONS_FILE
    rows = read_evaluation_rows(csv_path)
    kept = [r for r in rows if int(float(r["timesteps"])) <= start_steps]
    if len(kept) < len(rows):
        backup = run_dir / f"evaluations_before_resume_{start_steps}.csv"
        artifacts.atomic_write(backup, lambda handle: handle.write(csv_path.read_bytes()))
        write_evaluation_rows(csv_path, kept)
    walls = [float(r["wall_time_s"]) for r in kept if r.get("wall_time_s")]
    return max(walls) if walls else 0.0


def train(
    config: ExperimentConfig,
    *,
    seed: int,
    run_dir: str | Path | None = None,
    resume_from: str | Path | None = None,
    progress_bar: bool = True,
    verbose: int = 0,
    final_eval: bool = True,
    overwrite: bool = False,
    new_run_dir: bool = False,
    handle_signals: bool = True,
    command: str = DEFAULT_COMMAND,
    trust_pickle: bool = False,
    allow_env_mismatch: bool = False,
) -> TrainingResult:
    """Train ``config`` with ``seed``; checkpoints, evaluations and logs go to ``run_dir``.

    :param config: resolved configuration.
    :param seed: seed of the env, the model and the evaluations, in [0, 2**31 - 1].
    :param run_dir: output directory (default :func:`default_run_dir`; for a resume, the
        checkpoint's run directory).
    :param resume_from: a checkpoint ``.zip`` to continue from (its VecNormalize statistics
        and, for off-policy algorithms, replay buffer are loaded too); training continues up
        to ``config.n_timesteps`` env steps in total.
    :param progress_bar: show a tqdm progress bar.
    :param verbose: SB3 verbosity (1 also prints the logger table to stdout).
    :param final_eval: evaluate on every object of ``config.eval.eval_objects`` at the end.
    :param overwrite: replace the run files of an existing run in ``run_dir``.
    :param new_run_dir: if ``run_dir`` holds a run, write to ``run_dir-2``, ``-3``, ... instead.
    :param handle_signals: SIGINT/SIGTERM save a checkpoint and raise
        :class:`TrainingInterrupted` (main thread only).
    :param command: the training command, as the resume hints name it (``python train.py``
        in a clone, ``rolling-env train`` installed).
    :param trust_pickle: resume from files whose SHA-256 no checkpoint metadata records
        (they are unpickled: only for files from a trusted source).
    :param allow_env_mismatch: resume a checkpoint on another env id or version than the one
        its metadata records (the spaces must still match).
    :raises ConfigError: (and its subclasses RunDirectoryError, CheckpointError) before
        anything is written, for any invalid setting, run directory or checkpoint.
    :raises ArtifactWriteError: if a file cannot be written (the error names it).
    :raises TrainingInterrupted: after SIGINT/SIGTERM, with the resume command.
    """
    torch.set_num_threads(1)
    seed = check_seed(seed, "seed")
    config = validate_for_training(config)
    if resume_from is not None:
        resume_from = artifacts.check_model_file(resume_from)
        check_model_algorithm(resume_from, config.algo, trust_pickle=trust_pickle)
        check_resume_env(resume_from, config, allow_mismatch=allow_env_mismatch)
        run_dir = Path(run_dir) if run_dir is not None else artifacts.run_dir_for(resume_from)
    run_dir = (
        Path(run_dir) if run_dir is not None else default_run_dir(config, seed, config.run.output)
    )
    in_place = resume_from is not None and run_dir.resolve() == artifacts.run_dir_for(resume_from)
    run_dir, lock, created = _claim_run_dir(
        run_dir, in_place=in_place, overwrite=overwrite, new_run_dir=new_run_dir, command=command
    )
    say = _status_printer(progress_bar)
    try:
        for folder in (run_dir, run_dir / artifacts.CHECKPOINT_DIR):  # the lock is ours
            artifacts.remove_stale_temporaries(folder)
        set_random_seed(seed)
        detail = ""
        if is_rolling_contact(config.env_id):
            detail = (
                f", {object_label(config.object_name, config.env_id)}): fitting or loading the "
                "surface, compiling the env kernels (up to a minute on a first run, then cached"
            )
        say(f"preparing {config.n_envs} training envs ({config.env_id}{detail})")
        venv = make_vec_env(  # validates the env arguments, then fits/loads the object
            config.env_id,
            config.env_kwargs,
            config.n_envs,
            seed=seed,
            vec_env=config.vec_env,
            residual=config.residual,
        )
        try:
            return _train_with_env(
                config,
                venv,
                seed=seed,
                run_dir=run_dir,
                resume_from=resume_from,
                progress_bar=progress_bar,
                verbose=verbose,
                final_eval=final_eval,
                handle_signals=handle_signals,
                command=command,
                say=say,
                trust_pickle=trust_pickle,
                allow_env_mismatch=allow_env_mismatch,
            )
        finally:
            venv.close()
    finally:
        lock.release()
        if created and run_dir.is_dir() and not any(run_dir.iterdir()):
            run_dir.rmdir()  # a run that failed its checks leaves no empty directory


def _train_with_env(
    config: ExperimentConfig,
    venv: VecEnv,
    *,
    seed: int,
    run_dir: Path,
    resume_from: Path | None,
    progress_bar: bool,
    verbose: int,
    final_eval: bool,
    handle_signals: bool,
    command: str,
    say: Callable[[str], None],
    trust_pickle: bool = False,
    allow_env_mismatch: bool = False,
) -> TrainingResult:
    eval_seed = EVAL_SEED_OFFSET + seed
    if final_eval:  # every evaluation object is built (and fitted) before training
        if is_rolling_contact(config.env_id):
            labels = [object_label(o, config.env_id) for o in evaluation_objects(config)]
            say(f"loading the evaluation objects ({', '.join(labels)})")
        for object_name in evaluation_objects(config):
            make_eval_env(config, object_name, n_envs=1, seed=eval_seed).close()
    gamma = float(config.algo_kwargs.get("gamma", 0.99))
    clock = RunClock()
    if resume_from is not None:
        venv = wrap_normalize(
            venv,
            config.normalize,
            gamma=gamma,
            stats_path=artifacts.stats_path_for(resume_from),
            trust_pickle=trust_pickle,
        )
        check_policy_matches_env(config, venv)
        check_resume_spaces(resume_from, venv, allow_mismatch=allow_env_mismatch)
        model = load_checkpoint(resume_from, config.algo, venv, trust_pickle=trust_pickle)
        check_spaces_match(model, venv, str(resume_from))
        buffer = artifacts.replay_buffer_path_for(resume_from)
        # OFF_POLICY algorithms are the OffPolicyAlgorithm subclasses (the isinstance narrows)
        if config.algo in OFF_POLICY and isinstance(model, OffPolicyAlgorithm) and buffer.is_file():
            artifacts.check_unpickle_allowed(buffer, resume_from, trust_pickle=trust_pickle)
            try:
                model.load_replay_buffer(str(buffer))  # digest verified (or --trust-pickle)
            except (EOFError, pickle.UnpicklingError, AttributeError, ValueError) as exc:
                raise CheckpointError(
                    f"the replay buffer {str(buffer)!r} of the checkpoint is truncated or "
                    f"unreadable: {exc!r}"
                ) from exc
        log_dir = run_dir / "logs" / f"resume_{model.num_timesteps}"
    else:
        venv = wrap_normalize(venv, config.normalize, gamma=gamma)
        model = build_model(config, venv, seed=seed, verbose=verbose)
        log_dir = run_dir / "logs"
    # every check passed: from here on the run directory is written
    start_steps = int(model.num_timesteps)
    if resume_from is not None:
        meta = artifacts.checkpoint_metadata(resume_from) or {}
        csv_wall = _prepare_resumed_curve(run_dir, start_steps)
        clock.offset_s = float(meta.get("wall_time_s", csv_wall))
    artifacts.save_config(config.to_dict(), run_dir)
    formats = ["csv", "tensorboard"] + (["stdout"] if verbose else [])
    model.set_logger(configure(str(log_dir), formats))

    n_envs = config.n_envs
    flag = StopFlag()
    checkpointer = AtomicCheckpoint(
        max(config.eval.checkpoint_freq // n_envs, 1) if config.eval.checkpoint_freq > 0 else 0,
        run_dir,
        replay_buffer=config.algo in OFF_POLICY,
        metadata={
            "algo": config.algo,
            "config": config.name,
            "seed": seed,
            "env": env_signature(config.env_id, venv),
        },
        clock=clock,
    )
    callbacks: list[BaseCallback] = [StopOnFlag(flag), checkpointer]
    if config.curriculum is not None:  # the training envs only; evaluation keeps env.kwargs
        from .curriculum import ToleranceCurriculum

        callbacks.append(ToleranceCurriculum(config.curriculum))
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
                csv_path=run_dir / artifacts.EVALUATIONS_FILE,
                seed=eval_seed,
                best_model_path=run_dir / artifacts.BEST_MODEL,
                deterministic=config.eval.deterministic,
                clock=clock,
                announce=say,
            )
        )
    if progress_bar:  # after the evaluation: the bar starts when the training steps do
        callbacks.append(TqdmProgressBar())

    remaining = config.n_timesteps - start_steps
    summary: dict[str, Any] = {
        "config": config.name,
        "algo": config.algo,
        "env_id": config.env_id,
        "env_kwargs": config.env_kwargs,
        "object": config.object_name,
        "seed": seed,
        "n_envs": n_envs,
        "resumed_from": str(resume_from) if resume_from else None,
        "machine": _machine(),
    }

    def write_summary(status: str, **extra: Any) -> None:
        wall = clock.session_s()
        summary.update(
            status=status,
            env_steps=int(model.num_timesteps),
            wall_time_s=round(wall, 2),
            wall_time_total_s=round(clock.total_s(), 2),
            steps_per_s=round((model.num_timesteps - start_steps) / wall, 1) if wall > 0 else None,
            date_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            **extra,
        )
        artifacts.write_json(run_dir / artifacts.SUMMARY_FILE, summary)

    hard_stop = False
    try:
        with _stop_on_signals(flag, handle_signals):
            clock.restart()
            if remaining > 0:
                try:
                    model.learn(
                        total_timesteps=remaining,
                        callback=CallbackList(callbacks),
                        reset_num_timesteps=resume_from is None,
                    )
                except KeyboardInterrupt:
                    hard_stop = True
                    if not flag:
                        flag.set(signal.SIGINT)
            wall = clock.session_s()
            if flag:
                if hard_stop:  # stopped inside an SB3 update: the model may be mid-step
                    checkpoint = artifacts.latest_checkpoint(run_dir)
                else:
                    checkpoint = checkpointer.save(model)
                write_summary("interrupted", checkpoint=str(checkpoint) if checkpoint else None)
                assert flag.signal_number is not None
                raise TrainingInterrupted(
                    flag.signal_number,
                    int(model.num_timesteps),
                    checkpoint,
                    resume_command(checkpoint, seed, command) if checkpoint else None,
                )
            model_path = artifacts.save_model(
                model,
                run_dir / artifacts.FINAL_MODEL,
                metadata={
                    **checkpointer.metadata,
                    "env_steps": int(model.num_timesteps),
                    "wall_time_s": round(clock.total_s(), 3),
                },
            )
            write_summary("finished")
    except ArtifactWriteError as exc:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            latest = artifacts.latest_checkpoint(run_dir)
        hint = (
            f"; the last complete checkpoint is {str(latest)!r}: after freeing space, "
            f"{resume_command(latest, seed, command)}"
            if latest is not None
            else ""
        )
        raise ArtifactWriteError(
            f"{exc}; training stopped at {int(model.num_timesteps)} env steps{hint}"
        ) from exc

    curve, curve_note = _learning_curve(config, run_dir, int(model.num_timesteps))
    results: dict[str, dict[str, Any]] = {}
    if final_eval:
        n_objects = len(evaluation_objects(config))
        say(
            f"final evaluation: {config.eval.n_final_eval_episodes} episodes on each of "
            f"{n_objects} objects"
        )
        results = final_evaluation(
            lambda _env: model, config, run_dir, model_path, seed, int(model.num_timesteps)
        )
    return TrainingResult(
        run_dir,
        model_path,
        int(model.num_timesteps),
        wall,
        results,
        round(clock.total_s(), 2),
        curve,
        curve_note,
    )


def _status_printer(enabled: bool) -> Callable[[str], None]:
    """Print what training is doing (to stderr, beside the progress bar), if ``enabled``."""

    def say(text: str) -> None:
        if enabled:
            print(f"[rolling-env] {text} ...", file=sys.stderr, flush=True)

    return say


def _learning_curve(
    config: ExperimentConfig, run_dir: Path, env_steps: int
) -> tuple[Path | None, str | None]:
    """Write ``learning_curve.png`` from the run's evaluations; (path, None) or (None, why)."""
    if config.eval.eval_freq <= 0:
        return None, "no learning curve: periodic evaluation is off (eval.eval_freq: 0)"
    note = learning_curve_skip_reason()
    if note is not None:
        return None, note
    title = (
        f"{config.algo} ({config.name}) on {object_label(config.object_name, config.env_id)}, "
        f"{env_steps} env steps: held success on the training object"
    )
    path = write_learning_curve(run_dir, title)
    return path, None if path is not None else "no learning curve: no evaluations recorded"


def final_evaluation(
    make_policy: Callable[[VecEnv], Policy],
    config: ExperimentConfig,
    run_dir: Path,
    model_path: Path,
    seed: int,
    env_steps: int,
) -> dict[str, dict[str, Any]]:
    """A run's final evaluation on every evaluation object, written to ``eval_final.json``
    / ``.md`` in ``run_dir`` (also what re-evaluating a saved final model writes).

    :param make_policy: the trained policy for an evaluation env.
    :param model_path: the saved final model (its VecNormalize statistics sit beside it).
    :param seed: the training seed; episodes use ``EVAL_SEED_OFFSET + seed``.
    :param env_steps: env steps the model was trained for (report metadata).
    """
    eval_seed = EVAL_SEED_OFFSET + seed
    results = evaluate_policy_on_objects(
        make_policy,
        config,
        objects=evaluation_objects(config),
        n_episodes=config.eval.n_final_eval_episodes,
        seed=eval_seed,
        stats_path=artifacts.stats_path_for(model_path) if config.normalize is not None else None,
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
            "env_steps": env_steps,
            "eval_seed": eval_seed,
        },
    )
    return results


def load_trained(
    model_path: str | Path, *, trust_pickle: bool = False
) -> tuple[ExperimentConfig, Callable[[VecEnv], Policy]]:
    """The configuration of a saved model and a factory loading it for an evaluation env.

    :param trust_pickle: load a model zip whose SHA-256 no metadata records.
    :raises ConfigError: if the model or its config.yaml is missing, or the spaces differ.
    :raises UntrustedFileError: the zip is not vouched for by a recorded digest.
    """
    model_path = Path(model_path)
    raw, config_path = artifacts.read_run_config(model_path)
    config = parse_config(raw, name=config_path.parent.name, source=str(config_path))

    def attach(venv: VecEnv) -> Policy:
        return load_model(model_path, config.algo, venv, trust_pickle=trust_pickle)

    return config, attach
