"""Command line of the SB3 baselines: ``rolling-env train`` / ``rolling-env evaluate``.

The same code runs as ``python train.py ...`` in a clone of the repository (train.py is a thin
front end of :func:`main`). Train (progress bar, TensorBoard + CSV logs, periodic evaluation,
checkpoints, final evaluation on every object)::

    rolling-env train --config configs/ppo.yaml --object carrot --seed 0
    rolling-env train --config quickstart          # a shipped config, by name; ~2 min on 2 cores
    rolling-env train --config sac --object egg --total-timesteps 20000 --n-envs 1
    rolling-env train --config ppo --object banana --env-kwarg task=contacts
    rolling-env train --config ppo --set hyperparams.learning_rate=3e-4 \
        env.kwargs.sphere_radius=0.015
    rolling-env train --resume runs/ppo/carrot/seed0/checkpoints/rl_model_50000_steps.zip
    rolling-env train --resume runs/ppo/carrot/seed0          # its latest complete checkpoint

Evaluate a saved model or the scripted controller (JSON + Markdown table, optional video)::

    rolling-env evaluate --model runs/ppo/carrot/seed0/final_model.zip --n-episodes 100
    rolling-env evaluate --scripted --config ppo --env-kwarg task=contacts
    rolling-env evaluate --model runs/.../final_model.zip --video

Run a sweep (grid or Optuna search) as Ray Tune trials, locally or on a cluster::

    rolling-env sweep --config configs/sweeps/baselines.yaml [--address HOST:PORT]
    rolling-env sweep --resume runs/sweeps/baselines

``--config`` takes a YAML file or the name of a config shipped with the package
(:func:`shipped_config_names`: quickstart, ppo, sac, sac_her, td3), so an installed wheel works
without the repository. See docs/training.md for the configuration format and the run-directory
layout. This module needs the ``[train]`` extra (Stable-Baselines3, torch, TensorBoard).
"""

from __future__ import annotations

import argparse
import contextlib
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import torch
import yaml

from rolling_env.errors import CheckpointError, ConfigError, RollingEnvError

from . import artifacts
from .config import (
    BUILTIN_OBJECTS,
    ExperimentConfig,
    absolute_object,
    apply_overrides,
    check_count,
    check_object,
    check_seed,
    did_you_mean,
    load_config,
    object_label,
    parse_config,
)
from .evaluation import write_report
from .training import (
    EVAL_SEED_OFFSET,
    TrainingInterrupted,
    TrainingResult,
    evaluate_policy_on_objects,
    evaluation_objects,
    load_trained,
    train,
)

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

    from .evaluation import Policy

_Value = TypeVar("_Value")

#: where the shipped configs live: the wheel installs the repository's configs/ folder as
#: rolling_env_baselines/configs/ beside this file (pyproject.toml maps it); a source checkout
#: reads configs/ directly.
_CONFIG_DIRS = (
    Path(__file__).resolve().parent / "configs",
    Path(__file__).resolve().parents[1] / "configs",
)


def _shipped_configs_dir() -> Path | None:
    return next((folder for folder in _CONFIG_DIRS if folder.is_dir()), None)


def shipped_config_names() -> list[str]:
    """Names of the configs shipped with the package (``--config NAME``), sorted."""
    folder = _shipped_configs_dir()
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder is not None else []


def resolve_config(value: str | Path) -> Path:
    """A ``--config`` value as a path: an existing file, else a shipped config of that name.

    :param value: a YAML path, or a shipped name such as ``"ppo"`` / ``"ppo.yaml"``.
    :return: the path; unchanged when it is neither (``load_config`` then says it is missing).
    """
    path = Path(value)
    folder = _shipped_configs_dir()
    if path.exists() or folder is None or path.parent != Path("."):
        return path
    candidate = folder / f"{path.stem}.yaml"
    return candidate if path.suffix in ("", ".yaml") and candidate.is_file() else path


def check_config_exists(path: Path) -> Path:
    """``path`` if it is a file; else a ConfigError with the closest shipped config names and
    YAML files beside it (``--config quickstrat``: "did you mean 'quickstart'?").

    :raises ConfigError: the configuration does not exist.
    """
    if path.is_file() or path.is_dir():  # a directory: load_config says what is wrong
        return path
    folder = path.parent if path.parent.is_dir() else Path(".")
    candidates = {p.stem: str(p) for p in folder.glob("*.yaml")} if folder != Path(".") else {}
    for name in shipped_config_names():  # a file beside the path is the closer suggestion
        candidates.setdefault(name, name)
    hint = did_you_mean(path.stem, candidates, n=3)
    shipped = ", ".join(shipped_config_names())
    raise ConfigError(
        f"configuration file {str(path)!r} does not exist (nor is it the name of a shipped "
        f"config: {shipped}).{hint}"
    )


def with_overrides(
    config: ExperimentConfig, env_kwargs: Sequence[str] = (), settings: Sequence[str] = ()
) -> ExperimentConfig:
    """``config`` with ``--env-kwarg KEY=VALUE`` and ``--set SECTION.KEY=VALUE`` applied.

    Values are parsed as YAML and the result is validated like a configuration file; the
    overrides apply to the resolved configuration (after the ``objects.<name>`` section),
    so the command line always wins.
    """
    assignments = []
    for assignment in env_kwargs:
        key, sep, value = assignment.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--env-kwarg expects KEY=VALUE, got {assignment!r}")
        assignments.append(f"env.kwargs.{key.strip()}={value}")
    assignments += list(settings)
    if not assignments:
        return config
    raw = apply_overrides(config.to_dict(), assignments)
    return parse_config(raw, name=config.name, source=config.source)


def _cli_type(check: Callable[[Any], _Value]) -> Callable[[str], _Value]:
    """An argparse type from a validator raising ConfigError (argparse then exits 2)."""

    def convert(text: str) -> _Value:
        try:
            value = yaml.safe_load(text) if text.strip() else text
            if isinstance(value, str):  # "inf", "nan", "1e5" (YAML 1.1 strings)
                with contextlib.suppress(ValueError):
                    value = float(value)
            return check(value)
        except (ConfigError, yaml.YAMLError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return convert


_seed = _cli_type(lambda v: check_seed(v, "the seed"))
_count = _cli_type(lambda v: check_count(v, "the value"))


def _train_parser(prog: str = "train.py") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Train an SB3 baseline (use the `evaluate` command for evaluation).",
    )
    parser.add_argument(
        "--config",
        type=resolve_config,
        help="YAML configuration (e.g. configs/ppo.yaml) or a shipped config name "
        f"({', '.join(shipped_config_names())})",
    )
    parser.add_argument(
        "--object",
        default=None,
        help=f"object to train on ({', '.join(BUILTIN_OBJECTS)} or a point-cloud file); "
        "default: the one in the config",
    )
    parser.add_argument(
        "--seed",
        type=_seed,
        default=None,
        help="0 .. 2**31-1 (default: the config's run.seed, 0 unless set; for --resume the "
        "checkpoint's seed)",
    )
    parser.add_argument(
        "--total-timesteps", type=_count, default=None, help="override n_timesteps (e.g. 2e5)"
    )
    parser.add_argument("--n-envs", type=_count, default=None, help="override n_envs")
    _add_env_kwarg_option(parser)
    parser.add_argument(
        "--set",
        nargs="+",
        action="extend",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override configuration keys (YAML values, validated like the file), e.g. "
        "--set hyperparams.learning_rate=3e-4 env.kwargs.sphere_radius=0.015",
    )
    parser.add_argument(
        "--run-dir",
        type=Path,
        default=None,
        help="default <run.output, runs>/<cfg>/<obj>/seed<N>",
    )
    existing = parser.add_mutually_exclusive_group()
    existing.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the files of an existing run in the run directory",
    )
    existing.add_argument(
        "--new-run-dir",
        action="store_true",
        help="if the run directory holds a run, write to <run-dir>-2, -3, ... instead",
    )
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        help="checkpoint .zip to continue from, or a run directory (its latest complete "
        "checkpoint); the config is taken from its run directory unless --config is given",
    )
    _add_trust_pickle_option(parser)
    parser.add_argument(
        "--allow-env-mismatch",
        action="store_true",
        help="--resume a checkpoint on another env id/version than the one it was trained on",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument("--no-final-eval", action="store_true", help="skip the final evaluation")
    parser.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (1: print logs)")
    return parser


def _add_trust_pickle_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="load pickle files that no digest recorded at save time vouches for (older runs, "
        "files from other tools); unpickling runs code stored in the file: only for files "
        "from a source you trust",
    )


def _add_env_kwarg_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one env keyword argument (YAML value), e.g. --env-kwarg task=contacts",
    )


def _evaluate_parser(prog: str = "train.py evaluate") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Evaluate a saved model (or the scripted controller) on several objects.",
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--model",
        type=Path,
        help="a model .zip saved by train.py, or a run directory (final model)",
    )
    source.add_argument(
        "--scripted", action="store_true", help="evaluate the model-based scripted controller"
    )
    source.add_argument("--random", action="store_true", help="evaluate uniformly random actions")
    parser.add_argument(
        "--config",
        type=resolve_config,
        default=None,
        help="configuration (file or shipped name) whose env section is used "
        "(--scripted/--random; default: quickstart); for --model the run's config.yaml is used",
    )
    _add_env_kwarg_option(parser)
    parser.add_argument(
        "--objects", nargs="+", default=None, help=f"default: {' '.join(BUILTIN_OBJECTS)}"
    )
    parser.add_argument("--n-episodes", type=_count, default=100)
    parser.add_argument("--n-envs", type=_count, default=None, help="parallel evaluation envs")
    parser.add_argument("--seed", type=_seed, default=EVAL_SEED_OFFSET, help="evaluation seed")
    parser.add_argument("--stochastic", action="store_true", help="sample actions")
    parser.add_argument("--output-dir", type=Path, default=None, help="default: next to model")
    parser.add_argument("--stem", default="evaluation", help="output file names <stem>.json/.md")
    parser.add_argument(
        "--video", action="store_true", help="also record one episode per object (rgb_array)"
    )
    _add_trust_pickle_option(parser)
    return parser


def _resume_checkpoint(path: Path) -> Path:
    """A checkpoint given to --resume: the file itself, or a run directory's latest one."""
    if path.is_dir():
        latest = artifacts.latest_checkpoint(path)
        if latest is None:
            raise CheckpointError(
                f"--resume {str(path)!r}: no complete checkpoint in "
                f"{str(path / artifacts.CHECKPOINT_DIR)!r}"
            )
        print(f"resuming from {latest}", flush=True)
        return latest
    return path


def run_train(argv: Sequence[str], prog: str = "train.py") -> int:
    """``train`` command: parse ``argv`` (without the command word), train, print a summary."""
    parser = _train_parser(prog)
    args = parser.parse_args(argv)
    command = "python train.py" if prog == "train.py" else prog
    if args.config is None and args.resume is None:
        parser.error("--config is required (or --resume CHECKPOINT)")
    object_name = args.object
    if object_name is not None:  # files keep working from any directory (config.yaml)
        object_name = absolute_object(check_object(object_name, "--object"))
    resume = _resume_checkpoint(args.resume) if args.resume is not None else None
    if args.config is not None:
        config = load_config(
            check_config_exists(args.config),
            object_name=object_name,
            total_timesteps=args.total_timesteps,
            n_envs=args.n_envs,
        )
    else:
        assert resume is not None  # checked above: --config or --resume
        raw, config_path = artifacts.read_run_config(resume)
        config = parse_config(
            raw,
            name=str(raw.get("name", config_path.parent.name))
            if isinstance(raw, dict)
            else "config",
            object_name=object_name,
            total_timesteps=args.total_timesteps,
            n_envs=args.n_envs,
            source=str(config_path),
        )
    config = with_overrides(config, args.env_kwarg, args.set)
    if args.trust_pickle:
        artifacts.warn_trusted_pickle("the checkpoint, its statistics and its replay buffer")
    seed = args.seed
    if seed is None:
        meta = artifacts.checkpoint_metadata(resume) if resume is not None else None
        recorded = meta.get("seed") if meta else None
        seed = recorded if isinstance(recorded, int) else config.run.seed
    result = train(
        config,
        seed=seed,
        run_dir=args.run_dir,
        resume_from=resume,
        progress_bar=not args.no_progress,
        verbose=args.verbose,
        final_eval=not args.no_final_eval,
        overwrite=args.overwrite,
        new_run_dir=args.new_run_dir,
        command=command,
        trust_pickle=args.trust_pickle,
        allow_env_mismatch=args.allow_env_mismatch,
    )
    print(
        f"trained {config.algo} on {config.object_name or config.env_id} for "
        f"{result.env_steps} env steps in {result.wall_time_s:.1f} s (run total "
        f"{result.wall_time_total_s:.1f} s) -> {result.model_path}"
    )
    for name, summary in result.final_eval.items():
        distance = summary.get("final_distance_mean")
        distance_text = f", final distance {distance:.4f}" if distance is not None else ""
        print(
            f"  eval on {name}: held success {summary['success_rate']:.2f}, reach "
            f"{summary.get('reach_rate', float('nan')):.2f}{distance_text}"
        )
    print(run_summary(config, result, seed, prog))
    return 0


def _evaluate_prog(prog: str) -> str:
    """The evaluate command beside a training command (``python train.py evaluate``)."""
    return (
        f"{prog.removesuffix(' train')} evaluate"
        if prog != "train.py"
        else "python train.py evaluate"
    )


#: tolerance keys of the env kwargs named in the summary, with their units.
_TOLERANCES = (
    ("goal_tolerance", "m"),
    ("object_tolerance", "m"),
    ("sphere_tolerance", "rad"),
    ("spin_tolerance", "rad"),
)


def _held_success_text(config: ExperimentConfig) -> str:
    """What held success means for ``config`` (its episodes and tolerances)."""
    kwargs = config.env_kwargs
    given = [
        f"{key}={kwargs[key]:g} {unit}"
        for key, unit in _TOLERANCES
        if isinstance(kwargs.get(key), int | float) and not isinstance(kwargs.get(key), bool)
    ]
    tolerance = f" ({', '.join(given)}; the terms of the task count)" if given else ""
    if kwargs.get("terminate_on_success"):
        episodes = "episodes end at the first success here, so held success equals reach"
    else:
        episodes = "episodes run their full length, so the agent must reach the goal and stay"
    return (
        "Held success: the fraction of evaluation episodes whose last step is within the goal "
        f"tolerance{tolerance}; {episodes}; 'reach' counts any step within tolerance."
    )


def run_summary(
    config: ExperimentConfig, result: TrainingResult, seed: int, prog: str = "train.py"
) -> str:
    """The closing lines of a training run: what was trained, what held success means, where
    the report, model and learning curve are and how to look at them (and make a video).

    :param seed: the training seed.
    :param prog: the training program (``train.py`` or ``rolling-env train``).
    """
    run_dir = result.run_dir
    trained_on = object_label(config.object_name, config.env_id)
    task = config.env_kwargs.get("task", "the id's default")
    asked = config.n_timesteps
    rounded = f" ({asked} asked, rounded up to whole rollouts)" if result.env_steps > asked else ""
    lines = [
        f"What was trained: {config.algo.upper()} ({config.name}) on {trained_on}, task {task!r} "
        f"of {config.env_id}, seed {seed}, {result.env_steps} env steps"
        f"{rounded}.",
        _held_success_text(config),
    ]
    where = []
    if result.final_eval:
        where.append(f"report {run_dir / 'eval_final.md'} (every episode: eval_final.json)")
    where.append(f"model {result.model_path}")
    if result.learning_curve is not None:
        where.append(f"learning curve {result.learning_curve}")
    lines.append("Files: " + ", ".join(where) + ".")
    if result.learning_curve_note:
        lines.append(f"({result.learning_curve_note}.)")
    model = shlex.quote(str(result.model_path))
    lines.append(
        f"Look at them: cat {shlex.quote(str(run_dir / 'eval_final.md'))}; a video of one "
        f"episode per object: {_evaluate_prog(prog)} --model {model} --video (the [render] "
        f"extra); training curves: tensorboard --logdir {shlex.quote(str(run_dir / 'logs'))}"
    )
    return "\n".join(lines)


def run_evaluate(argv: Sequence[str], prog: str = "train.py evaluate") -> int:
    """``evaluate`` command: parse ``argv`` (without the command word), evaluate, write reports."""
    args = _evaluate_parser(prog).parse_args(argv)
    artifacts.safe_file_stem(args.stem)  # before any work: outputs never leave --output-dir
    if args.objects is not None:
        args.objects = [check_object(name, "--objects entry") for name in args.objects]
    stats_path = None
    if args.model is not None and args.model.is_dir():
        run_dir, args.model = args.model, args.model / artifacts.FINAL_MODEL
        if not args.model.is_file():
            latest = artifacts.latest_checkpoint(run_dir)
            hint = f"; evaluate a checkpoint instead: --model {latest}" if latest else ""
            raise ConfigError(f"run directory {str(run_dir)!r} has no final model{hint}")
    if args.trust_pickle:
        artifacts.warn_trusted_pickle("the model and its statistics")
    if args.model is not None:
        config, make_policy = load_trained(args.model, trust_pickle=args.trust_pickle)
        stats = artifacts.stats_path_for(args.model)
        stats_path = stats if config.normalize is not None else None
        label = str(args.model)
        output_dir = args.output_dir or args.model.resolve().parent
    else:
        config_path = args.config or resolve_config("quickstart")
        config = load_config(check_config_exists(config_path))
        if args.scripted:
            from .scripted import ScriptedController

            def make_policy(venv: VecEnv) -> Policy:
                return ScriptedController.for_vec_env(venv)

            label = "scripted"
        else:
            from .evaluation import RandomPolicy

            def make_policy(venv: VecEnv) -> Policy:
                return RandomPolicy(venv.action_space, seed=args.seed)

            label = "random"
        output_dir = args.output_dir or Path("runs") / "evaluate" / label
    config = with_overrides(config, args.env_kwarg)
    objects = args.objects or evaluation_objects(config)
    results = evaluate_policy_on_objects(
        make_policy,
        config,
        objects=objects,
        n_episodes=args.n_episodes,
        seed=args.seed,
        stats_path=stats_path,
        n_envs=args.n_envs,
        deterministic=not args.stochastic,
        trust_pickle=args.trust_pickle,
    )
    metadata = {
        "policy": label,
        "env_id": config.env_id,
        "task": str(config.env_kwargs.get("task", "default")),
        "seed": args.seed,
        "n_episodes": args.n_episodes,
    }
    json_path, md_path = write_report(results, output_dir, stem=args.stem, metadata=metadata)
    print(md_path.read_text())
    print(f"wrote {json_path} and {md_path}")
    if args.video:
        from .video import record_videos

        for path in record_videos(
            make_policy,
            config,
            objects,
            output_dir,
            seed=args.seed,
            stats_path=stats_path,
            trust_pickle=args.trust_pickle,
        ):
            print(f"wrote {path}")
    return 0


def main(argv: Sequence[str] | None = None, prog: str = "train.py") -> int:
    """``[train] ARGS`` trains, ``evaluate ARGS`` evaluates, ``sweep ARGS`` sweeps, ``dataset
    ARGS`` records demonstrations; returns the exit status.

    :param argv: arguments without the program name (default ``sys.argv[1:]``).
    :param prog: program name shown in usage messages (``rolling-env`` for the console script).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    torch.set_num_threads(1)  # several times faster than 2 threads for these small networks
    try:
        if argv and argv[0] == "evaluate":
            return run_evaluate(argv[1:], prog=f"{prog} evaluate")
        if argv and argv[0] == "dataset":  # Minari demonstrations: agents/demonstrations.py
            from .demonstrations import main as dataset_main

            return dataset_main(argv[1:], prog=f"{prog} dataset")
        if argv and argv[0] == "sweep":  # Ray Tune sweeps: agents/sweep.py
            from .sweep import main as sweep_main

            return sweep_main(argv[1:])
        if argv and argv[0] == "train":
            argv = argv[1:]
        return run_train(argv, prog=f"{prog} train" if prog != "train.py" else prog)
    except TrainingInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return exc.exit_code
    except RollingEnvError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "interrupted; every file already written is complete (writes are atomic); "
            "a run can be continued from its latest checkpoint with --resume RUN_DIR",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
