"""Sweeps: many training runs (algorithms x seeds x objects x hyperparameters) as Ray Tune trials.

``train.py sweep --config configs/sweeps/baselines.yaml`` reads a sweep file, validates
every trial's configuration up front (a :class:`ConfigError` names the problem before Ray
starts), then runs each trial as a Ray Tune trial that calls the project's own
:func:`agents.training.train` with its :class:`ExperimentConfig`. Each trial writes the
run directory ``train.py`` writes (config, checkpoints, VecNormalize statistics, final
model, final evaluation) under ``<sweep dir>/runs/<task>/<label>/<object>/seed<N>``, so
``scripts/make_results.py`` and ``train.py evaluate --model`` work on it unchanged.

The sweep file (full reference in docs/training.md, section "Sweeps")::

    name: baselines                     # default: the file stem
    storage: runs/sweeps                # the sweep directory is <storage>/<name>
    search: grid                        # grid | optuna
    experiments:                        # each one is a cross product; the sweep is their union
      - config: configs/ppo.yaml
        objects: [carrot, banana, egg]
        seeds: [0, 1, 2]
        set: {env.kwargs.task: contacts, hyperparams.n_timesteps: 6.0e5}
        grid: {hyperparams.learning_rate: [3.0e-4, 1.0e-3]}

Ray is imported only when a sweep runs (``pip install -e ".[sweep]"``); the file format and
the trial plan are plain Python and are tested without it.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import os
import socket
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import yaml

from rolling_env._optional import require
from rolling_env.catalog import RANDOM_OBJECT
from rolling_env.errors import ArtifactWriteError, ConfigError, RunDirectoryError

from . import artifacts
from .config import (
    _as_mapping,
    _check_keys,
    _unknown_key_error,
    apply_overrides,
    check_count,
    check_object,
    check_seed,
    coerce_numbers,
    load_config,
    object_label,
    parse_config,
)

if TYPE_CHECKING:  # Ray is the [sweep] extra, imported only when a sweep runs
    from ray.tune import Callback, ResultGrid, Trainable, Tuner
    from ray.tune.experiment import Trial

REPO = Path(__file__).resolve().parents[1]

SWEEP_KEYS = (
    "baselines",
    "cpus_per_trial",
    "description",
    "experiments",
    "final_eval",
    "max_concurrent",
    "max_trials",
    "metric",
    "mode",
    "name",
    "num_samples",
    "search",
    "seed",
    "space",
    "storage",
)
EXPERIMENT_KEYS = ("config", "grid", "objects", "seeds", "set")
BASELINE_KEYS = ("config", "n_episodes", "policies")
BASELINE_POLICIES = ("random", "scripted")
SEARCHES = ("grid", "optuna")
MODES = ("max", "min")
#: Distributions of an Optuna ``space`` entry: ``{uniform: [low, high]}`` etc.
SPACE_KINDS = ("choice", "int", "loguniform", "uniform")
#: Final-evaluation statistics a search may optimise (keys of agents.evaluation.summarize).
METRICS = ("final_distance_mean", "length_mean", "return_mean", "success_rate")
#: Files the sweep writes into its directory.
SWEEP_FILE = "sweep.yaml"
RESULTS_STEM = "results"
TUNE_DIR = "tune"
RUNS_DIR = "runs"
#: Most trials a sweep file may plan unless it sets ``max_trials`` (each trial is a training
#: run; validating one takes a few milliseconds, running one minutes to hours).
MAX_TRIALS = 1000


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file.

    :param name: sweep name (the directory under ``storage``).
    :param raw: the sweep file as parsed YAML (copied into the sweep directory).
    :param trials: the trials of a grid, or the single base trial of an Optuna search; each
        a JSON-serialisable mapping (see :func:`plan_trials`).
    :param search: ``"grid"`` or ``"optuna"``.
    :param space: Optuna search space, dotted configuration key -> ``(kind, arguments)``.
    :param num_samples: trials of an Optuna search (1 for a grid).
    :param metric: final-evaluation statistic on the training object reported as the metric.
    :param mode: ``"max"`` or ``"min"``.
    :param max_concurrent: most trials running at once (None: as many as the CPUs allow).
    :param cpus_per_trial: CPUs reserved per trial (torch uses one thread).
    :param storage: the directory holding the sweep directory.
    :param search_seed: seed of the Optuna sampler.
    """

    name: str
    raw: dict[str, Any]
    trials: tuple[dict[str, Any], ...]
    search: str = "grid"
    space: tuple[tuple[str, str, tuple[Any, ...]], ...] = ()
    num_samples: int = 1
    metric: str = "success_rate"
    mode: str = "max"
    max_concurrent: int | None = None
    cpus_per_trial: float = 1.0
    storage: str = "runs/sweeps"
    search_seed: int = 0

    def directory(self, out: str | Path | None = None) -> Path:
        """The sweep directory (absolute: trials may run with another working directory)."""
        return Path(out if out is not None else Path(self.storage) / self.name).resolve()


def _where(source: str) -> str:
    return f"sweep file {source!r}"


def _resolve_config_path(text: Any, where: str) -> Path:
    """A configuration path: as given (from the working directory), else from the repository
    root (so the shipped sweeps work from any directory)."""
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{where}.config must be a configuration file path, got {text!r}")
    path = Path(text).expanduser()
    if not path.is_absolute() and not path.exists() and (REPO / path).exists():
        path = REPO / path
    if not path.is_file():
        raise ConfigError(f"{where}.config {text!r} is no such configuration file")
    return path.resolve()


def _list_of(value: Any, where: str) -> list[Any]:
    if isinstance(value, str) or not isinstance(value, list | tuple) or not value:
        raise ConfigError(f"{where} must be a non-empty list, got {value!r}")
    return list(value)


def _dotted(section: Any, where: str) -> dict[str, Any]:
    """A mapping of dotted configuration keys (``hyperparams.learning_rate``)."""
    section = _as_mapping(section, where)
    for key in section:
        parts = str(key).split(".")
        if len(parts) < 2 or not all(p.strip() for p in parts):
            raise ConfigError(
                f"{where} key {key!r} must be a dotted configuration key such as "
                f"hyperparams.learning_rate or env.kwargs.task"
            )
        if parts[0] == "objects":
            raise ConfigError(f"{where} key {key!r}: per-object sections are chosen by 'objects'")
    return {str(k): coerce_numbers(v) for k, v in section.items()}


def _assignments(values: Mapping[str, Any]) -> list[str]:
    """``--set`` style assignments (JSON is YAML, so apply_overrides parses them back)."""
    return [f"{key}={json.dumps(value)}" for key, value in values.items()]


def _short_value(value: Any) -> str:
    """A grid value in a label: ``:g`` (``0.0003``) where that is exact, else the shortest
    round-trip text, so two different values never share a run directory."""
    if isinstance(value, float):
        short = f"{value:g}"
        return short if float(short) == value else repr(value)
    return json.dumps(value) if not isinstance(value, str) else value


def variant_label(name: str, varied: Mapping[str, Any]) -> str:
    """A run-directory component for a configuration and its grid values, e.g.
    ``ppo`` or ``ppo_learning_rate-0.0003_n_epochs-5`` (last key component only)."""
    parts = [name] + [f"{key.split('.')[-1]}-{_short_value(v)}" for key, v in varied.items()]
    return artifacts.file_label("_".join(parts))


def _resolve_trial(
    config_path: Path, object_name: str | None, seed: int, overrides: Mapping[str, Any]
) -> tuple[dict[str, Any], str]:
    """The validated, resolved configuration dict of one trial and its task."""
    from .training import validate_for_training

    config = load_config(config_path, object_name=object_name)
    if overrides:
        raw = apply_overrides(config.to_dict(), _assignments(overrides))
        config = parse_config(raw, name=config.name, source=config.source)
    config = validate_for_training(config)
    check_seed(seed, "seed")
    return config.to_dict(), str(config.env_kwargs.get("task", "default"))


def count_trials(
    experiments: Sequence[Mapping[str, Any]], source: str, max_trials: int = MAX_TRIALS
) -> int:
    """The number of trials the experiments expand to, counted before any is validated.

    :raises ConfigError: more than ``max_trials`` (the sweep file's ``max_trials`` raises it).
    """
    total = 0
    for entry in experiments:
        if not isinstance(entry, Mapping):
            continue  # plan_trials names the problem
        size = 1
        for key in ("objects", "seeds"):
            value = entry.get(key, [0])
            size *= len(value) if isinstance(value, list | tuple) and value else 1
        grid = entry.get("grid")
        for values in grid.values() if isinstance(grid, Mapping) else ():
            size *= len(values) if isinstance(values, list | tuple) and values else 1
        total += size
    if total > max_trials:
        raise ConfigError(
            f"{_where(source)}: the experiments expand to {total} trials, more than "
            f"max_trials = {max_trials} (each trial is a training run); set max_trials: "
            f"{total} in the sweep file to plan them anyway"
        )
    return total


def plan_trials(
    experiments: Sequence[Mapping[str, Any]], source: str, max_trials: int = MAX_TRIALS
) -> tuple[dict[str, Any], ...]:
    """Expand the ``experiments`` of a sweep file into trials, each validated.

    A trial is ``{"key", "config", "name", "label", "object", "seed", "task", "varied"}``:
    ``key`` is the run directory relative to ``<sweep dir>/runs``
    (``<task>/<label>/<object>/seed<N>``), ``config`` the resolved configuration (the YAML
    schema of the run's config.yaml), ``varied`` the grid values of the trial.

    :param max_trials: most trials (see :func:`count_trials`).
    :raises ConfigError: for any invalid entry, naming the experiment and key.
    """
    trials: list[dict[str, Any]] = []
    seen: dict[str, str] = {}
    count_trials(experiments, source, max_trials)
    for index, entry in enumerate(experiments):
        where = f"{_where(source)}: experiments[{index}]"
        entry = _as_mapping(entry, where)
        _check_keys(entry, where, EXPERIMENT_KEYS)
        if "config" not in entry:
            raise ConfigError(f"{where} has no 'config' (a configuration file such as ppo.yaml)")
        config_path = _resolve_config_path(entry["config"], where)
        objects: list[str | None] = [None]
        if "objects" in entry:
            objects = [
                check_object(o, f"{where}.objects entry")
                for o in _list_of(entry["objects"], f"{where}.objects")
            ]
        seeds = [
            check_seed(s, f"{where}.seeds entry")
            for s in _list_of(entry.get("seeds", [0]), f"{where}.seeds")
        ]
        fixed = _dotted(entry.get("set"), f"{where}.set")
        grid = _dotted(entry.get("grid"), f"{where}.grid")
        axes = [
            [(key, value) for value in _list_of(values, f"{where}.grid.{key}")]
            for key, values in grid.items()
        ]
        for combination in itertools.product(*axes):
            varied = dict(combination)
            for object_name in objects:
                for seed in seeds:
                    label_where = f"{where} ({config_path.name}"
                    label_where += f", object {object_name}" if object_name else ""
                    label_where += f", {varied})" if varied else ")"
                    try:
                        config, task = _resolve_trial(
                            config_path, object_name, seed, {**fixed, **varied}
                        )
                    except ConfigError as exc:
                        raise type(exc)(f"{label_where}: {exc}") from None
                    label = variant_label(config["name"], varied)
                    obj = object_label(config["env"]["kwargs"].get("object"), config["env"]["id"])
                    key = f"{artifacts.file_label(task)}/{label}/{obj}/seed{seed}"
                    if key in seen:
                        raise ConfigError(
                            f"{label_where}: trial {key!r} appears twice (also in "
                            f"{seen[key]}); every trial needs its own run directory"
                        )
                    seen[key] = where
                    trials.append(
                        {
                            "kind": "train",
                            "key": key,
                            "config": config,
                            "name": config["name"],
                            "label": label,
                            "object": object_name,
                            "seed": seed,
                            "task": task,
                            "varied": varied,
                        }
                    )
    return tuple(trials)


def plan_baselines(
    section: Any, trials: Sequence[Mapping[str, Any]], source: str
) -> tuple[dict[str, Any], ...]:
    """Evaluation-only trials of the scripted controller / random actions, once per task.

    ``baselines: {policies: [scripted, random], n_episodes: 100, config: configs/ppo.yaml}``
    evaluates each policy, per task, on every object trained on and every object a trial of
    the task is evaluated on (the bank ``"random"`` excepted); the reports go to
    ``<sweep dir>/runs/<task>/<policy>/evaluation.json`` (read by agents/results.py).
    """
    where = f"{_where(source)}: baselines"
    section = _as_mapping(section, where)
    _check_keys(section, where, BASELINE_KEYS)
    policies = _list_of(section.get("policies", list(BASELINE_POLICIES)), f"{where}.policies")
    for policy in policies:
        if policy not in BASELINE_POLICIES:
            raise ConfigError(
                f"{where}.policies entry {policy!r} is not supported; allowed values: "
                f"{', '.join(BASELINE_POLICIES)}"
            )
    n_episodes = check_count(section.get("n_episodes", 100), f"{where}.n_episodes")
    config_path = _resolve_config_path(section.get("config", "configs/ppo.yaml"), where)
    trained = [o for t in trials if (o := t["object"]) is not None and o != RANDOM_OBJECT]
    result = []
    for task in dict.fromkeys(t["task"] for t in trials):
        config, _ = _resolve_trial(config_path, None, 0, {"env.kwargs.task": task})
        # every object a trial of the task is evaluated on gets its 0 and 1 (a generalist's
        # zero-shot objects too); a bank ("random") is no single object
        evaluated = [o for t in trials if t["task"] == task for o in _eval_objects(t)]
        objects = [o for o in dict.fromkeys(trained + evaluated) if o != RANDOM_OBJECT]
        for policy in policies:
            result.append(
                {
                    "kind": "baseline",
                    "key": f"{artifacts.file_label(task)}/{policy}",
                    "config": config,
                    "name": policy,
                    "label": policy,
                    "object": None,
                    "objects": objects or list(config["eval"]["eval_objects"]),
                    "seed": 0,
                    "task": task,
                    "varied": {},
                    "n_episodes": n_episodes,
                }
            )
    return tuple(result)


def _eval_objects(trial: Mapping[str, Any]) -> list[str]:
    """The objects of a training trial's final evaluation (none for non-RollingContact ids)."""
    from .envs import is_rolling_contact

    if not is_rolling_contact(trial["config"]["env"]["id"]):
        return []
    return list(trial["config"]["eval"]["eval_objects"])


def _parse_space(section: Any, source: str) -> tuple[tuple[str, str, tuple[Any, ...]], ...]:
    where = f"{_where(source)}: space"
    entries = _dotted(section, where)
    if not entries:
        raise ConfigError(f"{where} must map at least one configuration key to a distribution")
    space = []
    for key, spec in entries.items():
        spec_where = f"{where}.{key}"
        if not isinstance(spec, Mapping) or len(spec) != 1:
            raise ConfigError(
                f"{spec_where} must be one distribution, e.g. {{loguniform: [1.0e-5, 1.0e-3]}} "
                f"({', '.join(SPACE_KINDS)}), got {spec!r}"
            )
        ((kind, args),) = spec.items()
        if kind not in SPACE_KINDS:
            raise _unknown_key_error(kind, spec_where, SPACE_KINDS)
        args = _list_of(args, f"{spec_where}.{kind}")
        if kind != "choice":
            if len(args) != 2 or not all(
                isinstance(a, int | float) and not isinstance(a, bool) and math.isfinite(a)
                for a in args
            ):
                raise ConfigError(
                    f"{spec_where}.{kind} must be [low, high] (finite numbers), got {args!r}"
                )
            low, high = args
            if not low < high:
                raise ConfigError(f"{spec_where}.{kind} needs low < high, got [{low}, {high}]")
            if kind == "loguniform" and low <= 0:
                raise ConfigError(f"{spec_where}.loguniform needs low > 0, got {low}")
            if kind == "int" and not (float(low).is_integer() and float(high).is_integer()):
                raise ConfigError(f"{spec_where}.int needs integer bounds, got [{low}, {high}]")
        space.append((key, str(kind), tuple(args)))
    return tuple(space)


def _space_extremes(space: Sequence[tuple[str, str, tuple[Any, ...]]]) -> list[dict[str, Any]]:
    """Values at the ends of every range (and every choice), to validate the space up front."""
    extremes: list[dict[str, Any]] = []
    for key, kind, args in space:
        values = list(args) if kind == "choice" else [args[0], args[1]]
        if kind == "int":
            values = [int(v) for v in values]
        extremes.extend({key: v} for v in values)
    return extremes


def parse_sweep(raw: Any, *, source: str = "sweep", default_name: str = "sweep") -> Sweep:
    """Validate a sweep mapping and plan its trials (no Ray needed).

    :raises ConfigError: naming the first unknown key or bad value, before anything runs.
    """
    where = _where(source)
    raw = _as_mapping(raw, f"the top level of {where}")
    _check_keys(raw, f"the top level of {where}", SWEEP_KEYS)
    name = raw.get("name", default_name)
    if not isinstance(name, str) or artifacts.file_label(name) != name:
        raise ConfigError(
            f"{where}: name must be a plain directory name (letters, digits, '.', '_', '-'), "
            f"got {name!r}"
        )
    search = raw.get("search", "grid")
    if search not in SEARCHES:
        raise ConfigError(f"{where}: search {search!r} is not one of {', '.join(SEARCHES)}")
    if "experiments" not in raw:
        raise ConfigError(f"{where} has no 'experiments' (a list of config/objects/seeds)")
    experiments = _list_of(raw["experiments"], f"{where}: experiments")
    metric = raw.get("metric", "success_rate")
    if metric not in METRICS:
        raise ConfigError(f"{where}: metric {metric!r} is not one of {', '.join(METRICS)}")
    mode = raw.get("mode", "max")
    if mode not in MODES:
        raise ConfigError(f"{where}: mode {mode!r} is not one of {', '.join(MODES)}")
    max_concurrent = raw.get("max_concurrent")
    if max_concurrent is not None:
        max_concurrent = check_count(max_concurrent, f"{where}: max_concurrent")
    cpus = coerce_numbers(raw.get("cpus_per_trial", 1))
    if (
        isinstance(cpus, bool)
        or not isinstance(cpus, int | float)
        or not math.isfinite(cpus)
        or cpus <= 0
    ):
        raise ConfigError(f"{where}: cpus_per_trial must be a positive number, got {cpus!r}")
    storage = raw.get("storage", "runs/sweeps")
    if not isinstance(storage, str) or not storage.strip():
        raise ConfigError(f"{where}: storage must be a directory path, got {storage!r}")
    final_eval = raw.get("final_eval", True)
    if not isinstance(final_eval, bool):
        raise ConfigError(f"{where}: final_eval must be true or false, got {final_eval!r}")
    search_seed = check_seed(raw.get("seed", 0), f"{where}: seed")
    max_trials = check_count(raw.get("max_trials", MAX_TRIALS), f"{where}: max_trials")

    trials = plan_trials(experiments, source, max_trials)
    space: tuple[tuple[str, str, tuple[Any, ...]], ...] = ()
    num_samples = 1
    if search == "grid":
        for key in ("space", "num_samples"):
            if key in raw:
                raise ConfigError(f"{where}: {key!r} is only used by search: optuna")
    else:
        if len(trials) != 1 or trials[0]["varied"]:
            raise ConfigError(
                f"{where}: search: optuna tunes one configuration on one object with one seed "
                f"(no 'grid'), but the experiments give {len(trials)} trials; put the "
                f"searched keys under 'space'"
            )
        if "baselines" in raw:
            raise ConfigError(f"{where}: 'baselines' is only used by search: grid")
        if not final_eval:
            raise ConfigError(f"{where}: search: optuna needs final_eval: true (its metric)")
        base = trials[0]
        evaluated = base["config"]["eval"]["eval_objects"]
        if base["object"] is not None and base["config"]["env"]["kwargs"]["object"] not in (
            evaluated
        ):
            raise ConfigError(
                f"{where}: the training object {base['object']!r} is not in the final "
                f"evaluation's eval_objects {evaluated}; the metric is measured on it"
            )
        num_samples = check_count(raw.get("num_samples", 10), f"{where}: num_samples")
        space = _parse_space(raw.get("space"), source)
        for values in _space_extremes(space):  # e.g. a gamma range reaching past 1
            try:
                parse_config(apply_overrides(base["config"], _assignments(values)))
            except ConfigError as exc:
                raise ConfigError(f"{where}: space value {values}: {exc}") from None
    for trial in trials:
        trial["final_eval"] = final_eval
    if "baselines" in raw:
        trials = trials + plan_baselines(raw["baselines"], trials, source)
    return Sweep(
        name=name,
        raw=dict(raw),
        trials=trials,
        search=search,
        space=space,
        num_samples=num_samples,
        metric=metric,
        mode=mode,
        max_concurrent=max_concurrent,
        cpus_per_trial=float(cpus),
        storage=storage,
        search_seed=search_seed,
    )


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file (see :func:`parse_sweep`).

    :raises ConfigError: if the file is missing, not YAML, or invalid.
    """
    path = Path(path)
    if not path.is_file():
        state = "is a directory" if path.is_dir() else "does not exist"
        raise ConfigError(f"sweep file {str(path)!r} {state}")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(f"sweep file {str(path)!r} is not valid YAML: {exc}") from None
    return parse_sweep(raw, source=str(path), default_name=path.stem)


# --- running a trial (inside a Ray worker) ---------------------------------------------


def _placement() -> dict[str, Any]:
    """Where this trial runs: Ray node id, node IP, host name and process id."""
    import ray

    return {
        "node_id": ray.get_runtime_context().get_node_id(),
        "node_ip": ray.util.get_node_ip_address(),
        "hostname": socket.gethostname(),
        "pid": os.getpid(),
    }


def _final_metrics(run_dir: Path, trial: Mapping[str, Any], metric: str) -> dict[str, Any]:
    """The metrics of a finished run, read back from its run directory."""
    summary = artifacts.read_json(run_dir / artifacts.SUMMARY_FILE)
    metrics: dict[str, Any] = {
        "env_steps": int(summary.get("env_steps", 0)),
        "train_wall_time_s": float(summary.get("wall_time_total_s", 0.0)),
        "steps_per_s": summary.get("steps_per_s"),
    }
    eval_path = run_dir / "eval_final.json"
    results = artifacts.read_json(eval_path)["results"] if eval_path.is_file() else {}
    config = trial["config"]
    trained_on = config["env"]["kwargs"].get("object") or config["env"]["id"]
    for name, stats in results.items():
        metrics[f"success_rate/{object_label(name, name)}"] = stats["success_rate"]
    if trained_on in results:
        for key in METRICS:
            metrics[key] = results[trained_on].get(key)
    metrics.setdefault(metric, None)
    return metrics


def _train_trial(
    trial: Mapping[str, Any], run_dir: Path, metric: str, trust_pickle: bool = False
) -> dict[str, Any]:
    """Train (or continue, or read back) one trial's run in ``run_dir``.

    A finished run is read back, not retrained (a resumed sweep re-starts the trials that
    were running when it stopped); an unfinished one continues from its latest complete
    checkpoint, exactly like ``train.py --resume RUN_DIR``; one without a checkpoint starts
    over.
    """
    from .training import train

    config = parse_config(trial["config"], name=trial["name"])
    state = artifacts.run_state(run_dir)
    final_eval = bool(trial.get("final_eval", True))
    reused = state == "finished" and (not final_eval or (run_dir / "eval_final.json").is_file())
    if not reused:
        latest = artifacts.latest_checkpoint(run_dir) if state == "unfinished" else None
        train(
            config,
            seed=int(trial["seed"]),
            run_dir=run_dir,
            resume_from=latest,
            progress_bar=False,
            final_eval=final_eval,
            overwrite=latest is None and state != "absent",
            handle_signals=False,
            trust_pickle=trust_pickle,
        )
    return {**_final_metrics(run_dir, trial, metric), "reused": reused}


def evaluate_baseline(trial: Mapping[str, Any], run_dir: Path) -> dict[str, Any]:
    """Evaluate the scripted controller or random actions (``train.py evaluate``)."""
    from .evaluation import RandomPolicy, write_report
    from .scripted import ScriptedController
    from .training import EVAL_SEED_OFFSET, evaluate_policy_on_objects

    config = parse_config(trial["config"], name=trial["name"])
    report = run_dir / "evaluation.json"
    results: dict[str, Any] = artifacts.read_json(report)["results"] if report.is_file() else {}
    # a grid that adds objects evaluates only those; the finished ones are kept as they are
    missing = [o for o in trial["objects"] if o not in results]
    if missing:
        make_policy: Callable[[Any], Any]
        if trial["name"] == "scripted":
            make_policy = ScriptedController.for_vec_env
        else:

            def make_policy(venv: Any) -> RandomPolicy:
                return RandomPolicy(venv.action_space, seed=EVAL_SEED_OFFSET)

        new = evaluate_policy_on_objects(
            make_policy,
            config,
            objects=missing,
            n_episodes=int(trial["n_episodes"]),
            seed=EVAL_SEED_OFFSET,
        )
        metadata = {
            "policy": trial["name"],
            "env_id": config.env_id,
            "task": trial["task"],
            "seed": EVAL_SEED_OFFSET,
            "n_episodes": int(trial["n_episodes"]),
        }
        results = {**results, **new}
        write_report(results, run_dir, metadata=metadata)
    return {
        f"success_rate/{object_label(k, k)}": results[k]["success_rate"] for k in trial["objects"]
    }


def run_trial(
    params: dict[str, Any],
    sweep_dir: str,
    base: dict[str, Any] | None = None,
    metric: str = "success_rate",
    trust_pickle: bool = False,
) -> None:
    """The Ray Tune trainable: run one trial and report its metrics once, at the end.

    :param params: the Tune config: ``{"trial": <trial>}`` for a grid, or the sampled
        values (dotted keys) of an Optuna search applied over ``base``.
    :param sweep_dir: the sweep directory (shared by every node of a cluster).
    :param base: the base trial of an Optuna search.
    """
    import torch
    from ray import tune

    torch.set_num_threads(1)
    if "trial" in params:
        trial = dict(params["trial"])
    else:
        assert base is not None
        trial = dict(base)
        values = {k: params[k] for k in sorted(params)}
        trial["config"] = apply_overrides(base["config"], _assignments(values))
        trial["varied"] = values
        trial_id = tune.get_context().get_trial_id()
        trial["label"] = artifacts.file_label(f"{base['name']}-{trial_id}")
        task, _label, *rest = base["key"].split("/")  # <task>/<label>/<object>/seed<N>
        trial["key"] = "/".join([task, trial["label"], *rest])
    run_dir = Path(sweep_dir) / RUNS_DIR / trial["key"]
    started_at = time.time()
    start = time.perf_counter()
    placement = _placement()
    if trial["kind"] == "baseline":
        metrics = evaluate_baseline(trial, run_dir)
    else:
        metrics = _train_trial(trial, run_dir, metric, trust_pickle)
    tune.report(
        {
            **metrics,
            **placement,
            "key": trial["key"],
            "run_dir": str(run_dir),
            "varied": json.dumps(trial["varied"], sort_keys=True),
            "trial_wall_time_s": round(time.perf_counter() - start, 2),
            "started_at": started_at,  # epoch seconds: shows which trials ran concurrently
            "ended_at": time.time(),
        }
    )


# --- the driver ------------------------------------------------------------------------


def _import_ray() -> tuple[ModuleType, ModuleType]:
    """``ray`` and ``ray.tune``, or the error that names the [sweep] extra."""
    return require("ray", "sweeps"), require("ray.tune", "sweeps")


def _search_space(tune: ModuleType, sweep: Sweep) -> dict[str, Any]:
    """The Optuna search space of ``sweep.space`` as Tune sampling domains."""
    space: dict[str, Any] = {}
    for key, kind, args in sweep.space:
        if kind == "uniform":
            space[key] = tune.uniform(*args)
        elif kind == "loguniform":
            space[key] = tune.loguniform(*args)
        elif kind == "int":
            space[key] = tune.randint(int(args[0]), int(args[1]) + 1)  # high inclusive
        else:
            space[key] = tune.choice(list(args))
    return space


def _trainable(
    tune: ModuleType, sweep: Sweep, sweep_dir: Path, trust_pickle: bool = False
) -> type[Trainable] | Callable[..., Any]:
    """:func:`run_trial` with the sweep's fixed arguments and the CPUs of one trial."""
    base = sweep.trials[0] if sweep.search == "optuna" else None
    trainable = tune.with_parameters(
        run_trial,
        sweep_dir=str(sweep_dir),
        base=base,
        metric=sweep.metric,
        trust_pickle=trust_pickle,
    )
    return tune.with_resources(trainable, {"cpu": sweep.cpus_per_trial})


def _progress_callback(total: int) -> Callback:
    """A Tune callback printing one line per finished or failed trial."""
    from ray.tune import Callback

    class TrialLines(Callback):
        done = 0

        def on_trial_complete(
            self, iteration: int, trials: list[Trial], trial: Trial, **info: Any
        ) -> None:
            self.done += 1
            result = trial.last_result or {}
            print(
                f"[{self.done}/{total}] {result.get('key', trial.trial_id)}: "
                "success_rate "
                f"{_cell(result.get('success_rate'))} on node {result.get('node_ip')} "
                f"pid {result.get('pid')} ({_cell(result.get('trial_wall_time_s'))} s)",
                flush=True,
            )

        def on_trial_error(
            self, iteration: int, trials: list[Trial], trial: Trial, **info: Any
        ) -> None:
            self.done += 1
            print(f"[{self.done}/{total}] trial {trial.trial_id} FAILED", flush=True)

    return TrialLines()


def _tuner(tune: ModuleType, sweep: Sweep, sweep_dir: Path, trust_pickle: bool = False) -> Tuner:
    """The Tune ``Tuner`` of a sweep: a grid over its trials or an Optuna search."""
    from ray.tune import CheckpointConfig, FailureConfig, RunConfig, TuneConfig

    search_alg = None
    metric: str | None
    mode: str | None
    if sweep.search == "optuna":
        from ray.tune.search.optuna import OptunaSearch

        search_alg = OptunaSearch(seed=sweep.search_seed)
        param_space = _search_space(tune, sweep)
        metric, mode = sweep.metric, sweep.mode
    else:
        param_space = {"trial": tune.grid_search(list(sweep.trials))}
        metric = mode = None
    return tune.Tuner(
        _trainable(tune, sweep, sweep_dir, trust_pickle),
        param_space=param_space,
        tune_config=TuneConfig(
            metric=metric,
            mode=mode,
            search_alg=search_alg,
            num_samples=sweep.num_samples,
            max_concurrent_trials=sweep.max_concurrent,
            # A worker process runs trial after trial: imports, numba compilation and the
            # placement group are paid once per CPU, not once per trial (the gaps between
            # trials halved the use of 2 CPUs without it; benchmarks/results/sweep.md).
            reuse_actors=True,
            trial_dirname_creator=lambda trial: trial.trial_id,
        ),
        run_config=RunConfig(
            name=TUNE_DIR,
            storage_path=str(sweep_dir),
            failure_config=FailureConfig(max_failures=0),
            checkpoint_config=CheckpointConfig(num_to_keep=None),
            callbacks=[
                _progress_callback(
                    len(sweep.trials) if sweep.search == "grid" else sweep.num_samples
                )
            ],
            verbose=0,  # Tune's tables print every config key; one line per trial instead
        ),
    )


#: The node address of a local Ray on Linux. Ray replaces 127.0.0.1 by the machine's network
#: address (so that other machines could join); any other loopback address is kept, and keeps
#: a local sweep's traffic on the loopback interface. (On macOS and Windows Ray uses
#: 127.0.0.1 for a local Ray itself.)
LOCAL_NODE_IP = "127.0.0.2" if sys.platform.startswith("linux") else None


def _start_ray(
    ray: ModuleType, address: str | None, num_cpus: int | None, node_ip_address: str | None = None
) -> bool:
    """Connect to ``address`` or start a local Ray (at most 2 CPUs by default).

    :param node_ip_address: this machine's address as the cluster knows it (only needed when
        the nodes were started with ``--node-ip-address``).
    :return: True if this call started Ray (and the caller shuts it down).
    """
    if ray.is_initialized():
        return False
    env_vars = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    if address is None:  # local workers import agents/ from this checkout
        path = os.environ.get("PYTHONPATH", "")
        env_vars["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), path) if p)
        ray.init(
            num_cpus=num_cpus or min(2, os.cpu_count() or 1),
            _node_ip_address=node_ip_address or LOCAL_NODE_IP,
            include_dashboard=False,
            object_store_memory=200 * 1024**2,
            runtime_env={"env_vars": env_vars},
            log_to_driver=False,
        )
    else:
        if num_cpus is not None:
            raise ConfigError("--num-cpus applies to a local Ray only; a cluster has its own")
        ray.init(
            address=address,
            _node_ip_address=node_ip_address,
            runtime_env={"env_vars": env_vars},
            log_to_driver=False,
        )
    return True


def run_sweep(
    sweep: Sweep,
    *,
    out: str | Path | None = None,
    address: str | None = None,
    resume: bool = False,
    num_cpus: int | None = None,
    node_ip_address: str | None = None,
    trust_pickle: bool = False,
) -> list[dict[str, Any]]:
    """Run (or, with ``resume``, continue) a sweep; write and return its results table.

    :param sweep: a validated sweep (:func:`load_sweep`).
    :param out: the sweep directory (default ``<storage>/<name>``).
    :param address: an existing Ray cluster (``host:port``); None starts Ray in-process.
    :param resume: continue the interrupted sweep in the sweep directory (finished trials
        are kept; trials that were running continue from their latest checkpoint).
    :param num_cpus: CPUs of a local Ray (default min(2, CPUs of the machine)).
    :param node_ip_address: this machine's address in the cluster (see :func:`_start_ray`).
    :param trust_pickle: continue trial runs from checkpoints that no recorded digest
        vouches for (runs of older versions; see ``train.py --trust-pickle``).
    :return: one row per trial (see :func:`result_rows`).
    :raises RunDirectoryError: for a new sweep in a directory that holds one, or a resume
        where there is none.
    """
    sweep_dir = sweep.directory(out)
    tune_dir = sweep_dir / TUNE_DIR
    stored = sweep_dir / SWEEP_FILE
    if resume:
        if not tune_dir.is_dir():
            raise RunDirectoryError(
                f"--resume: {str(sweep_dir)!r} holds no sweep to continue (no {TUNE_DIR}/)"
            )
        previous = yaml.safe_load(stored.read_text()) if stored.is_file() else None
        if previous is not None and previous != sweep.raw:
            raise ConfigError(
                f"--resume: the sweep file differs from the one the sweep in "
                f"{str(sweep_dir)!r} was started with ({str(stored)!r}); resume without "
                f"--config, or start it in another directory (--out)"
            )
    elif tune_dir.exists():
        raise RunDirectoryError(
            f"sweep directory {str(sweep_dir)!r} already holds a sweep; continue it with "
            f"`python train.py sweep --resume {sweep_dir}`, or choose another --out"
        )
    loaded = sys.modules.get("ray")  # None also when imports of ray are blocked
    ray_running = loaded is not None and loaded.is_initialized()
    if address is None and not ray_running:  # a local Ray's CPUs are known before it starts
        check_resources(sweep, num_cpus or min(2, os.cpu_count() or 1), "this machine's Ray")
    try:
        sweep_dir.mkdir(parents=True, exist_ok=True)
        if not resume:
            artifacts.atomic_write_text(stored, yaml.safe_dump(sweep.raw, sort_keys=False))
    except (OSError, ArtifactWriteError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise RunDirectoryError(
            f"sweep directory {str(sweep_dir)!r} cannot be created or written ({reason}); "
            f"set storage in the sweep file, or --out, to a writable directory"
        ) from None
    ray, tune = _import_ray()
    started = _start_ray(ray, address, num_cpus, node_ip_address)
    try:
        where = "the Ray cluster" if address is not None else "the running Ray"
        check_resources(sweep, float(ray.cluster_resources().get("CPU", 0)), where)
        if resume:
            tuner = tune.Tuner.restore(
                str(tune_dir),
                trainable=_trainable(tune, sweep, sweep_dir, trust_pickle),
                resume_unfinished=True,
                resume_errored=True,
            )
        else:
            tuner = _tuner(tune, sweep, sweep_dir, trust_pickle)
        grid = tuner.fit()
        rows = result_rows(grid)
    finally:
        if started:
            ray.shutdown()
    write_results(rows, sweep_dir)
    return rows


def check_resources(sweep: Sweep, cpus: float, where: str) -> None:
    """Refuse a sweep whose trials need more CPUs than Ray has: none could ever start (Ray
    would wait and print "insufficient resources" forever).

    :raises ConfigError: naming ``cpus_per_trial`` and the CPUs available.
    """
    if sweep.cpus_per_trial > cpus:
        raise ConfigError(
            f"cpus_per_trial: {sweep.cpus_per_trial:g} but {where} has {cpus:g} CPU(s): no "
            f"trial could ever start; lower cpus_per_trial to at most {cpus:g}, start a "
            f"local Ray with more CPUs (--num-cpus), or use a bigger cluster (--address)"
        )


def load_stored_sweep(sweep_dir: str | Path) -> Sweep:
    """The sweep a sweep directory was started with (its ``sweep.yaml``)."""
    sweep_dir = Path(sweep_dir)
    stored = sweep_dir / SWEEP_FILE
    if not stored.is_file():
        raise RunDirectoryError(
            f"--resume {str(sweep_dir)!r}: not a sweep directory (no {SWEEP_FILE})"
        )
    sweep = parse_sweep(
        yaml.safe_load(stored.read_text()), source=str(stored), default_name=sweep_dir.name
    )
    return dataclasses.replace(sweep, storage=str(sweep_dir.resolve().parent))


# --- results ---------------------------------------------------------------------------

#: Columns of the results table (then ``success_rate/<object>`` per evaluated object).
RESULT_COLUMNS = (
    "key",
    "status",
    "varied",
    "success_rate",
    "final_distance_mean",
    "env_steps",
    "train_wall_time_s",
    "trial_wall_time_s",
    "reused",
    "node_id",
    "node_ip",
    "pid",
    "trial_id",
)


def result_rows(grid: ResultGrid) -> list[dict[str, Any]]:
    """One row per trial of a Ray Tune ``ResultGrid``, sorted by run key."""
    rows = []
    for i in range(len(grid)):  # ResultGrid is indexed (old-style), not an Iterable
        result = grid[i]
        metrics = dict(result.metrics or {})
        row = {
            k: v
            for k, v in metrics.items()
            if k in RESULT_COLUMNS
            or k in METRICS
            or "/" in k
            or k in ("started_at", "ended_at", "run_dir")
        }
        reported = "key" in metrics  # run_trial reports once, when the trial has finished
        if result.error is not None:
            row["status"] = "error"
        else:
            row["status"] = "finished" if reported else "unfinished"
        if result.error is not None:
            row["error"] = str(result.error).strip().splitlines()[-1][:300]
        if not reported:
            params = result.config or {}
            trial = params.get("trial")
            key = trial.get("key") if isinstance(trial, dict) else None
            row.setdefault("key", key or f"(search sample {i})")
        row["trial_id"] = metrics.get("trial_id", "")
        if row.get("node_id"):
            row["node_id"] = str(row["node_id"])[:12]
        rows.append(row)
    return sorted(rows, key=lambda r: str(r.get("key")))


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    extra = sorted({k for row in rows for k in row if "/" in k})
    errors = ["error"] if any("error" in row for row in rows) else []
    return [*RESULT_COLUMNS, *extra, *errors]


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def results_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The results table as Markdown (one row per trial)."""
    columns = _columns(rows)
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = [_cell(row.get(c)).replace("|", "\\|") for c in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_results(rows: Sequence[Mapping[str, Any]], sweep_dir: str | Path) -> tuple[Path, ...]:
    """Write ``results.csv``, ``results.md`` and ``results.json`` into the sweep directory."""
    sweep_dir = Path(sweep_dir)
    columns = _columns(rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    writer.writerows([{c: _cell(row.get(c)) for c in columns} for row in rows])
    paths = (
        artifacts.atomic_write_text(sweep_dir / f"{RESULTS_STEM}.csv", buffer.getvalue()),
        artifacts.atomic_write_text(sweep_dir / f"{RESULTS_STEM}.md", results_markdown(rows)),
        artifacts.atomic_write_text(
            sweep_dir / f"{RESULTS_STEM}.json", json.dumps(list(rows), indent=2, default=str)
        ),
    )
    return paths


# --- command line (``train.py sweep``) ---------------------------------------------------


def main(argv: Sequence[str]) -> int:
    """``train.py sweep --config SWEEP.yaml [--address HOST:PORT] [--out DIR] [--resume]``."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="train.py sweep",
        description="Run a sweep file (grid or Optuna search) as Ray Tune trials; see "
        "docs/training.md, section Sweeps.",
    )
    parser.add_argument(
        "--config", type=Path, help="sweep file, e.g. configs/sweeps/baselines.yaml"
    )
    parser.add_argument("--out", type=Path, default=None, help="sweep directory "
                        "(default <storage>/<name> of the sweep file)")  # fmt: skip
    parser.add_argument(
        "--resume",
        nargs="?",
        const=True,
        default=None,
        metavar="SWEEP_DIR",
        help="continue an interrupted sweep (its directory, or the one of --config/--out)",
    )
    parser.add_argument("--address", default=None, help="an existing Ray cluster (HOST:PORT); "
                        "default: start Ray in this process")  # fmt: skip
    parser.add_argument(
        "--node-ip-address",
        default=None,
        help="this machine's address in the cluster (nodes started with --node-ip-address)",
    )
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of a local Ray "
                        "(default min(2, CPUs); one trial per CPU)")  # fmt: skip
    parser.add_argument("--dry-run", action="store_true", help="validate and list the trials")
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="continue trial runs from checkpoints without a recorded digest (older runs); "
        "unpickling runs code stored in the file: only for files from a source you trust",
    )
    args = parser.parse_args(argv)
    if args.num_cpus is not None:
        check_count(args.num_cpus, "--num-cpus")
    out = args.out
    if args.config is not None:
        sweep = load_sweep(args.config)
        if isinstance(args.resume, str):
            out = Path(args.resume)
    elif isinstance(args.resume, str):
        out = Path(args.resume)
        sweep = load_stored_sweep(out)
    elif args.resume and out is not None:
        sweep = load_stored_sweep(out)
    else:
        parser.error("--config SWEEP.yaml is required (or --resume SWEEP_DIR)")
    if args.dry_run:
        for trial in sweep.trials:
            print(f"{trial['kind']:8s} {trial['key']}  {json.dumps(trial['varied'])}")
        extra = f", {sweep.num_samples} Optuna samples" if sweep.search == "optuna" else ""
        print(f"{len(sweep.trials)} trials{extra} -> {sweep.directory(out)}")
        return 0
    start = time.perf_counter()
    rows = run_sweep(
        sweep,
        out=out,
        address=args.address,
        resume=bool(args.resume),
        num_cpus=args.num_cpus,
        node_ip_address=args.node_ip_address,
        trust_pickle=args.trust_pickle,
    )
    sweep_dir = sweep.directory(out)
    print(results_markdown(rows))
    print(summary_line(rows, time.perf_counter() - start, sweep_dir))
    return 1 if any(r.get("status") != "finished" for r in rows) else 0


def summary_line(rows: Sequence[Mapping[str, Any]], seconds: float, sweep_dir: Path) -> str:
    """``N of M trials finished ...``, naming failed and unfinished trials and the resume."""
    finished = sum(r.get("status") == "finished" for r in rows)
    failed = sum(r.get("status") == "error" for r in rows)
    unfinished = len(rows) - finished - failed
    text = f"{finished} of {len(rows)} trials finished in {seconds:.1f} s"
    if failed:
        text += f", {failed} failed"
    if unfinished:
        text += (
            f", {unfinished} unfinished (stopped or never started; continue with "
            f"`python train.py sweep --resume {sweep_dir}`)"
        )
    return f"{text}; results in {sweep_dir / RESULTS_STEM}.csv/.md"
