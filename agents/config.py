"""Loading and validation of the YAML training configurations in ``configs/``.

A configuration file is close to an RL Baselines3 Zoo hyperparameter file, with the
environment made explicit and per-object overrides::

    algo: ppo                       # one of ALGORITHMS
    env:
      id: RollingContact-v0         # any registered Gymnasium id
      kwargs: {task: object}        # keyword arguments of gymnasium.make
      vec_env: auto                 # auto | native | dummy
      residual: {scale: 0.3}        # optional: scripted action + learned correction
    hyperparams:                    # Zoo keys: n_envs, n_timesteps, policy, normalize,
      n_envs: 16                    # policy_kwargs, noise_type, noise_std, plus any
      n_timesteps: 1.0e5            # keyword argument of the SB3 algorithm class
      policy: MlpPolicy
      learning_rate: lin_3e-4       # "lin_<x>": linear decay from x to 0 (Zoo convention)
    eval:
      eval_freq: 10000              # env steps between periodic evaluations
      n_eval_episodes: 20
    objects:                        # optional, deep-merged over the above for --object NAME
      banana: {hyperparams: {n_timesteps: 2.0e5}}

Every unknown key raises :class:`ConfigError` naming the key, where it was found and the
allowed values, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import inspect
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from rolling_env.catalog import BUILTIN_OBJECTS, SET_PREFIX, is_object_name, parse_set_name
from rolling_env.errors import ConfigError, GeometryError

if TYPE_CHECKING:  # SB3 (and torch) load only when a class is asked for
    from stable_baselines3.common.base_class import BaseAlgorithm

    from .curriculum import Curriculum

ALGORITHMS = ("a2c", "ddpg", "ppo", "sac", "td3", "tqc")
OFF_POLICY = frozenset({"ddpg", "sac", "td3", "tqc"})
#: Algorithms of sb3-contrib (installed with the ``train`` extra), by key: their class names.
CONTRIB_ALGORITHMS = {"tqc": "TQC"}

TOP_LEVEL_KEYS = (
    "algo", "curriculum", "description", "env", "eval", "hyperparams", "name", "objects", "run",
)  # fmt: skip
ENV_KEYS = ("id", "kwargs", "vec_env", "residual")
RESIDUAL_KEYS = ("scale",)
VEC_ENV_KINDS = ("auto", "native", "dummy")
#: Zoo-style keys handled by this package rather than passed to the algorithm class.
ZOO_KEYS = ("n_envs", "n_timesteps", "noise_std", "noise_type", "normalize", "policy")
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")
REPLAY_BUFFER_CLASSES = ("GoalFrameHerReplayBuffer", "HerReplayBuffer", "ReplayBuffer")
#: The hindsight replay buffers (goal-conditioned env and MultiInputPolicy needed):
#: SB3's, and :class:`agents.her.GoalFrameHerReplayBuffer` (relabels the goal-frame block).
HER_BUFFER_CLASSES = ("GoalFrameHerReplayBuffer", "HerReplayBuffer")
ACTIVATIONS = ("elu", "gelu", "leaky_relu", "relu", "silu", "tanh")
#: Arguments of the SB3 algorithm classes that train.py sets itself.
_RESERVED_ALGO_ARGS = frozenset(
    {"self", "policy", "env", "tensorboard_log", "verbose", "seed", "device", "_init_setup_model"}
)


@dataclass(frozen=True)
class EvalSettings:
    """Periodic and final evaluation settings (all counts in env steps or episodes).

    :param eval_freq: env steps between periodic evaluations; 0 disables them.
    :param n_eval_episodes: episodes per periodic evaluation.
    :param n_eval_envs: parallel envs used by the evaluations.
    :param n_final_eval_episodes: episodes per object in the final evaluation.
    :param checkpoint_freq: env steps between checkpoints; 0 disables them.
    :param eval_objects: objects of the final (cross-object) evaluation.
    :param deterministic: evaluate the deterministic (mean) action.
    """

    eval_freq: int = 10_000
    n_eval_episodes: int = 20
    n_eval_envs: int = 10
    n_final_eval_episodes: int = 50
    checkpoint_freq: int = 50_000
    eval_objects: tuple[str, ...] = BUILTIN_OBJECTS
    deterministic: bool = True


#: The keys of the ``eval`` section: the fields of :class:`EvalSettings`, defined once there.
EVAL_KEYS = tuple(f.name for f in dataclasses.fields(EvalSettings))
#: ``eval`` keys that may be 0 (0 disables the periodic evaluation / the checkpoints).
_EVAL_ZERO_ALLOWED = frozenset({"eval_freq", "checkpoint_freq"})
#: Largest seed: seeds, plus the evaluation offset and the env index, stay below 2**32
#: (numpy's limit).
MAX_SEED = 2**31 - 1


@dataclass(frozen=True)
class EnvSpec:
    """The ``env`` section: which environment the run trains on.

    :param id: Gymnasium id (``RollingContact-v1``, ...).
    :param kwargs: keyword arguments of ``gymnasium.make`` (includes ``object`` once resolved).
    :param vec_env: vectorisation backend, one of :data:`VEC_ENV_KINDS`.
    :param residual: residual RL (``env.residual``): the scale of the learned correction
        added to the scripted reference action (:mod:`agents.residual`), or None (pure RL).
    """

    id: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    vec_env: str = "auto"
    residual: float | None = None


@dataclass(frozen=True)
class NormalizeSettings:
    """``hyperparams.normalize``: VecNormalize keyword arguments; None leaves SB3's default.

    :param norm_obs: normalise observations.
    :param norm_reward: normalise rewards (by the discounted return's running std).
    :param clip_obs: clip normalised observations to [-clip_obs, clip_obs] (> 0).
    :param clip_reward: clip normalised rewards likewise (> 0).
    :param gamma: discount of the reward normaliser, in [0, 1].
    :param epsilon: added to the variances (> 0).
    :param norm_obs_keys: Dict-observation keys to normalise.
    """

    norm_obs: bool | None = None
    norm_reward: bool | None = None
    clip_obs: float | None = None
    clip_reward: float | None = None
    gamma: float | None = None
    epsilon: float | None = None
    norm_obs_keys: tuple[str, ...] | None = None

    def to_kwargs(self) -> dict[str, Any]:
        """The VecNormalize keyword arguments that were set (what the YAML gave)."""
        kwargs = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if self.norm_obs_keys is not None:
            kwargs["norm_obs_keys"] = list(self.norm_obs_keys)
        return {key: value for key, value in kwargs.items() if value is not None}


#: The keys of ``hyperparams.normalize``: the fields of :class:`NormalizeSettings`.
NORMALIZE_KEYS = tuple(f.name for f in dataclasses.fields(NormalizeSettings))


@dataclass(frozen=True)
class AlgorithmSpec:
    """The learner: an SB3 algorithm, its policy and its keyword arguments.

    :param name: algorithm key, one of :data:`ALGORITHMS`.
    :param policy: SB3 policy alias (``MlpPolicy`` or ``MultiInputPolicy``).
    :param kwargs: the remaining ``hyperparams`` (keyword arguments of the SB3 class, YAML
        form: schedules as ``lin_<x>`` strings, activations and buffers by name; turned into
        SB3 objects by :func:`agents.models.algo_kwargs_from_config`).
    :param normalize: VecNormalize settings, or None for no normalisation.
    :param noise_type: action-noise type for off-policy algorithms, or None.
    :param noise_std: action-noise standard deviation (fraction of the action range),
        one value or one per action dimension.
    """

    name: str
    policy: str = "MlpPolicy"
    kwargs: dict[str, Any] = field(default_factory=dict)
    normalize: NormalizeSettings | None = None
    noise_type: str | None = None
    noise_std: float | list[float] = 0.1


@dataclass(frozen=True)
class Budget:
    """How much the run trains: ``hyperparams.n_timesteps`` and ``hyperparams.n_envs``.

    :param n_timesteps: training budget in env steps (>= 1).
    :param n_envs: number of parallel training envs (>= 1).
    """

    n_timesteps: int = 100_000
    n_envs: int = 1


@dataclass(frozen=True)
class RunSettings:
    """The optional ``run`` section: defaults of ``--seed`` and of the run directory's root.

    :param seed: training seed when ``--seed`` is not given, in [0, :data:`MAX_SEED`].
    :param output: root of the default run directory ``<output>/<config>/<object>/seed<N>``.
    """

    seed: int = 0
    output: str = "runs"


#: The keys of the ``run`` section: the fields of :class:`RunSettings`.
RUN_KEYS = tuple(f.name for f in dataclasses.fields(RunSettings))


@dataclass(frozen=True)
class ExperimentConfig:
    """A fully resolved configuration: one algorithm, one environment, one object.

    The sections are typed (:class:`EnvSpec`, :class:`AlgorithmSpec`, :class:`Budget`,
    :class:`EvalSettings`, :class:`~agents.curriculum.Curriculum`, :class:`RunSettings`);
    the flat properties (``algo``, ``env_id``, ``n_envs``, ...) read them.

    :param name: configuration name (the YAML file stem), used for run directories.
    :param env: the environment.
    :param algorithm: the SB3 algorithm and its arguments.
    :param budget: env steps and parallel envs.
    :param eval: evaluation settings.
    :param curriculum: the training envs' tolerance schedule (:mod:`.curriculum`), or None.
    :param run: default seed and output root.
    :param object_name: the object this configuration was resolved for, or None.
    :param source: file the configuration came from, or None.
    :param description: the configuration's free-text description, or None.
    """

    name: str
    env: EnvSpec
    algorithm: AlgorithmSpec
    budget: Budget = field(default_factory=Budget)
    eval: EvalSettings = field(default_factory=EvalSettings)
    curriculum: Curriculum | None = None
    run: RunSettings = field(default_factory=RunSettings)
    object_name: str | None = None
    source: str | None = None
    description: str | None = None

    @property
    def algo(self) -> str:
        """Algorithm key (``algorithm.name``)."""
        return self.algorithm.name

    @property
    def env_id(self) -> str:
        """Gymnasium id (``env.id``)."""
        return self.env.id

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gymnasium.make`` (``env.kwargs``)."""
        return self.env.kwargs

    @property
    def vec_env(self) -> str:
        """Vectorisation backend (``env.vec_env``)."""
        return self.env.vec_env

    @property
    def residual(self) -> float | None:
        """Scale of the residual correction (``env.residual``), None for pure RL."""
        return self.env.residual

    @property
    def n_envs(self) -> int:
        """Parallel training envs (``budget.n_envs``)."""
        return self.budget.n_envs

    @property
    def n_timesteps(self) -> int:
        """Training budget in env steps (``budget.n_timesteps``)."""
        return self.budget.n_timesteps

    @property
    def policy(self) -> str:
        """SB3 policy alias (``algorithm.policy``)."""
        return self.algorithm.policy

    @property
    def normalize(self) -> dict[str, Any] | None:
        """VecNormalize keyword arguments, or None for no normalisation."""
        settings = self.algorithm.normalize
        return None if settings is None else settings.to_kwargs()

    @property
    def noise_type(self) -> str | None:
        """Action-noise type (``algorithm.noise_type``)."""
        return self.algorithm.noise_type

    @property
    def noise_std(self) -> float | list[float]:
        """Action-noise standard deviation (``algorithm.noise_std``)."""
        return self.algorithm.noise_std

    @property
    def algo_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the SB3 class, YAML form (``algorithm.kwargs``)."""
        return self.algorithm.kwargs

    @property
    def uses_her(self) -> bool:
        """True if the replay buffer is a hindsight one (:data:`HER_BUFFER_CLASSES`:
        goal-conditioned env needed)."""
        return self.algo_kwargs.get("replay_buffer_class") in HER_BUFFER_CLASSES

    def with_env_kwargs(self, env_kwargs: dict[str, Any]) -> ExperimentConfig:
        """This configuration with ``env.kwargs`` replaced."""
        return dataclasses.replace(self, env=dataclasses.replace(self.env, kwargs=env_kwargs))

    def to_dict(self) -> dict[str, Any]:
        """The resolved configuration in the YAML schema (object overrides already applied)."""
        hyperparams: dict[str, Any] = {
            "n_envs": self.n_envs,
            "n_timesteps": self.n_timesteps,
            "policy": self.policy,
            "normalize": self.normalize if self.normalize is not None else False,
        }
        if self.noise_type is not None:
            hyperparams["noise_type"] = self.noise_type
            hyperparams["noise_std"] = self.noise_std
        hyperparams.update(copy.deepcopy(self.algo_kwargs))
        env: dict[str, Any] = {
            "id": self.env_id, "kwargs": dict(self.env_kwargs), "vec_env": self.vec_env,
        }  # fmt: skip
        if self.residual is not None:  # written only when set: run files stay as before
            env["residual"] = {"scale": self.residual}
        resolved = {
            "name": self.name,
            "algo": self.algo,
            "env": env,
            "hyperparams": hyperparams,
            "eval": {
                key: list(value) if isinstance(value, tuple) else value
                for key, value in dataclasses.asdict(self.eval).items()
            },
        }
        if self.curriculum is not None:
            resolved["curriculum"] = self.curriculum.to_dict()
        if self.run != RunSettings():  # written only when set: run files stay as before
            resolved["run"] = dataclasses.asdict(self.run)
        return resolved


def did_you_mean(word: str, choices: Mapping[str, str] | Sequence[str], n: int = 1) -> str:
    """A hint naming up to ``n`` of ``choices`` close to ``word`` (`` Did you mean 'a'?``,
    with a leading space), or ``""``. A mapping's keys are matched and its values named."""
    named = dict(choices) if isinstance(choices, Mapping) else {c: c for c in choices}
    close = difflib.get_close_matches(word, list(named), n=n, cutoff=0.6)
    if not close:
        return ""
    return " Did you mean " + " or ".join(repr(named[c]) for c in close) + "?"


def _unknown_key_error(key: str, where: str, allowed: tuple[str, ...] | list[str]) -> ConfigError:
    hint = did_you_mean(str(key), allowed)
    return ConfigError(
        f"unknown key {key!r} in {where}.{hint} Allowed keys: {', '.join(sorted(allowed))}"
    )


def _check_keys(section: Mapping[str, Any], where: str, allowed: tuple[str, ...]) -> None:
    for key in section:
        if key not in allowed:
            raise _unknown_key_error(key, where, allowed)


def _as_mapping(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {type(value).__name__}: {value!r}")
    return dict(value)


def _deep_merge(base: dict[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    merged = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = _deep_merge(dict(merged[key]), value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


_FLOAT_PATTERN = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def coerce_numbers(value: Any) -> Any:
    """Turn numeric strings such as ``"3e-4"`` into floats, recursively.

    PyYAML follows YAML 1.1, where ``3e-4`` and ``1.0e5`` (no dot or no exponent sign) are
    strings; Zoo files write ``!!float 1e5``. Accepting both keeps configs readable.
    """
    if isinstance(value, str) and _FLOAT_PATTERN.match(value.strip()):
        number = float(value)
        return (
            int(number)
            if number.is_integer() and "." not in value and "e" not in value.lower()
            else number
        )
    if isinstance(value, Mapping):
        return {k: coerce_numbers(v) for k, v in value.items()}
    if isinstance(value, list):
        return [coerce_numbers(v) for v in value]
    return value


def _positive_int(
    value: Any, where: str, *, allow_zero: bool = False, maximum: int | None = None
) -> int:
    """``value`` as an int >= 1 (>= 0 with ``allow_zero``; <= ``maximum`` if given)."""
    value = coerce_numbers(value)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite integer, got {value!r}")
    if float(value) != int(value):
        raise ConfigError(f"{where} must be an integer, got {value!r}")
    low = 0 if allow_zero else 1
    if int(value) < low:
        raise ConfigError(f"{where} must be >= {low}, got {value!r}")
    if maximum is not None and int(value) > maximum:
        raise ConfigError(f"{where} must be <= {maximum}, got {int(value)}")
    return int(value)


def check_seed(value: Any, where: str = "--seed") -> int:
    """A seed in [0, :data:`MAX_SEED`]."""
    return _positive_int(value, where, allow_zero=True, maximum=MAX_SEED)


def check_count(value: Any, where: str, *, allow_zero: bool = False) -> int:
    """A count given on the command line (``1e5`` accepted), >= 1 (or >= 0)."""
    return _positive_int(value, where, allow_zero=allow_zero)


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """The Stable-Baselines3 class of an algorithm key.

    :param algo: one of :data:`ALGORITHMS` (case-insensitive).
    :return: the SB3 class, e.g. ``stable_baselines3.PPO`` (``sb3_contrib.TQC`` for
        ``"tqc"``).
    :raises ConfigError: for an unknown algorithm, naming the allowed ones.
    """
    key = str(algo).lower()
    if key not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}; allowed values: {', '.join(ALGORITHMS)}")
    if key in CONTRIB_ALGORITHMS:
        import sb3_contrib

        return getattr(sb3_contrib, CONTRIB_ALGORITHMS[key])
    import stable_baselines3

    return getattr(stable_baselines3, key.upper())


def allowed_algo_kwargs(algo: str) -> tuple[str, ...]:
    """Keyword arguments of the SB3 class that a config may set under ``hyperparams``."""
    params = inspect.signature(algorithm_class(algo).__init__).parameters
    return tuple(sorted(p for p in params if p not in _RESERVED_ALGO_ARGS))


def _number(value: Any, where: str, *, low: float, high: float, low_open: bool) -> float:
    """``value`` as a finite float in ``(low, high]`` (``low_open``) or ``[low, high]``."""
    value = coerce_numbers(value)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite number, got {value!r}")
    if (value <= low if low_open else value < low) or value > high:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ConfigError(f"{where} must be a number in {interval}, got {value!r}")
    return float(value)


def _parse_normalize(value: Any) -> NormalizeSettings | None:
    """``hyperparams.normalize``: false/null (off), true (SB3's defaults) or a mapping."""
    if value is None or value is False:
        return None
    if value is True:
        return NormalizeSettings()
    if not isinstance(value, Mapping):
        raise ConfigError(
            f"hyperparams.normalize must be true, false or a mapping of VecNormalize "
            f"arguments ({', '.join(NORMALIZE_KEYS)}), got {value!r}"
        )
    _check_keys(value, "hyperparams.normalize", NORMALIZE_KEYS)
    kwargs: dict[str, Any] = {}
    for key, item in value.items():
        where = f"hyperparams.normalize.{key}"
        if key in ("norm_obs", "norm_reward"):
            if not isinstance(item, bool):
                raise ConfigError(f"{where} must be true or false, got {item!r}")
            kwargs[key] = item
        elif key == "norm_obs_keys":
            if (
                isinstance(item, str)
                or not isinstance(item, list | tuple)
                or not item
                or not all(isinstance(k, str) and k for k in item)
            ):
                raise ConfigError(f"{where} must be a non-empty list of key names, got {item!r}")
            kwargs[key] = tuple(item)
        elif key == "gamma":
            kwargs[key] = _number(item, where, low=0.0, high=1.0, low_open=False)
        else:  # clip_obs, clip_reward, epsilon
            kwargs[key] = _number(item, where, low=0.0, high=math.inf, low_open=True)
    return NormalizeSettings(**kwargs)


def _parse_residual(value: Any) -> float | None:
    """``env.residual``: absent, null or false (pure RL), true (scale 1) or ``{scale: x}``
    with a finite ``x > 0``; the scale of the correction (:mod:`agents.residual`)."""
    if value is None or value is False:
        return None
    if value is True:
        return 1.0
    section = _as_mapping(value, "env.residual")
    _check_keys(section, "env.residual", RESIDUAL_KEYS)
    scale = section.get("scale", 1.0)
    if (
        isinstance(scale, bool) or not isinstance(scale, int | float)
        or not math.isfinite(scale) or scale <= 0
    ):  # fmt: skip
        raise ConfigError(f"env.residual.scale must be a finite number > 0, got {scale!r}")
    return float(scale)


def _parse_run(section: Mapping[str, Any]) -> RunSettings:
    """The optional ``run`` section (``seed``, ``output``)."""
    _check_keys(section, "run", RUN_KEYS)
    kwargs: dict[str, Any] = {}
    if "seed" in section:
        kwargs["seed"] = check_seed(section["seed"], "run.seed")
    if "output" in section:
        output = section["output"]
        if not isinstance(output, str) or not output.strip():
            raise ConfigError(f"run.output must be a directory path, got {output!r}")
        kwargs["output"] = output
    return RunSettings(**kwargs)


def _optional_text(value: Any, where: str) -> str | None:
    if value is None or isinstance(value, str):
        return value
    raise ConfigError(f"{where} must be text, got {type(value).__name__}: {value!r}")


def _parse_eval(section: Mapping[str, Any]) -> EvalSettings:
    """The ``eval`` section, each key checked by the type of its :class:`EvalSettings` field."""
    _check_keys(section, "eval", EVAL_KEYS)
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(EvalSettings):
        if f.name not in section:
            continue
        value, where = section[f.name], f"eval.{f.name}"
        if f.type in ("int", int):
            kwargs[f.name] = _positive_int(value, where, allow_zero=f.name in _EVAL_ZERO_ALLOWED)
        elif f.type in ("bool", bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{where} must be true or false, got {value!r}")
            kwargs[f.name] = value
        else:  # tuple[str, ...]: object names or point-cloud files
            if isinstance(value, str) or not isinstance(value, list | tuple) or not value:
                raise ConfigError(f"{where} must be a non-empty list, got {value!r}")
            if not all(isinstance(o, str) and o.strip() for o in value):
                raise ConfigError(f"{where} must list object names or file paths, got {value!r}")
            kwargs[f.name] = tuple(value)
    return EvalSettings(**kwargs)


def is_path_like_object(name: str) -> bool:
    """True if an object argument names a file rather than an object the package resolves.

    Built-in names, ``"random"`` and ``"random-<seed>"`` win over same-named files in the
    working directory; a path is anything with a directory part (``./carrot``,
    ``scans/x.npy``, ``/abs/x.ply``, ``~/x.ply``) or any other name.
    """
    text = str(name)
    if parse_set_name(text) is not None:
        return False  # an object set is a name the package resolves (its folder is a path)
    explicit = "/" in text or os.sep in text or text.startswith((".", "~"))
    return explicit or not is_object_name(text)


def check_object(name: Any, where: str) -> str:
    """A built-in object name or an existing file (an explicit path for files named like one).

    :raises ConfigError: for an unknown name that is no file, naming the built-in objects.
    """
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{where} must be an object name or a file path, got {name!r}")
    if name.startswith(SET_PREFIX):
        from rolling_env.geometry.object_sets import set_objects

        try:
            set_objects(name)
        except GeometryError as exc:
            raise ConfigError(f"{where} {name!r}: {exc}") from None
        return name
    if not is_path_like_object(name):
        return name
    path = Path(name).expanduser()
    if path.is_file():
        return name
    hint = did_you_mean(name.lower(), BUILTIN_OBJECTS)
    state = "is a directory, not a point-cloud file" if path.is_dir() else "is no such file"
    raise ConfigError(
        f"{where} {name!r} is not a built-in object ({', '.join(BUILTIN_OBJECTS)}), "
        f"'random' or 'random-<seed>' and "
        f"{state}.{hint}"
    )


def object_label(name: str | None, fallback: str) -> str:
    """A run-directory component for an object: the name, or a file's stem.

    A file whose stem is a built-in name gets a ``file-`` prefix so it never shares a run
    directory with the built-in object.
    """
    from .artifacts import file_label

    if name is None:
        return file_label(fallback)
    parsed = parse_set_name(name)
    if parsed is not None:  # "set:<folder>@test" -> "set-<folder name>-test"
        folder, split = parsed
        label = f"set-{file_label(Path(folder).expanduser().resolve().name)}"
        return label if split == "all" else f"{label}-{split}"
    if not is_path_like_object(name):
        return name.lower()
    stem = file_label(Path(str(name)).stem)
    return f"file-{stem}" if stem.lower() in BUILTIN_OBJECTS else stem


def absolute_object(name: str | None) -> str | None:
    """A file object as an absolute path (so a run's config works from any directory)."""
    parsed = parse_set_name(name)
    if parsed is not None:
        folder, split = parsed
        absolute = f"set:{Path(folder).expanduser().resolve()}"
        return absolute if split == "all" else f"{absolute}@{split}"
    if name is None or not is_path_like_object(name):
        return name
    return str(Path(name).expanduser().resolve())


def apply_overrides(raw: Mapping[str, Any], assignments: Sequence[str]) -> dict[str, Any]:
    """``raw`` with ``KEY.PATH=VALUE`` assignments applied (values parsed as YAML).

    ``hyperparams.learning_rate=3e-4`` sets ``raw["hyperparams"]["learning_rate"]``; missing
    sections are created. The result is validated by :func:`parse_config` like the YAML.

    :raises ConfigError: for a malformed assignment or a path through a non-mapping value.
    """
    result = copy.deepcopy(dict(raw))
    for assignment in assignments:
        key, sep, text = str(assignment).partition("=")
        parts = [p.strip() for p in key.split(".")]
        if not sep or not all(parts):
            raise ConfigError(
                f"--set expects SECTION.KEY=VALUE (e.g. hyperparams.learning_rate=3e-4), "
                f"got {assignment!r}"
            )
        if parts[0] == "objects":
            raise ConfigError(
                f"--set {assignment!r}: command-line overrides apply to the resolved "
                f"configuration; set the key directly (per-object sections are selected "
                f"by --object)"
            )
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError(
                f"--set {assignment!r}: the value is not valid YAML ({exc})"
            ) from None
        node: Any = result
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                where = ".".join(parts[: depth + 1])
                raise ConfigError(
                    f"--set {assignment!r}: {where} is {child!r}, not a section with keys"
                )
            node = child
        node[parts[-1]] = value
    return result


def _validate_policy_kwargs(algo: str, policy: str, policy_kwargs: Any) -> None:
    where = "hyperparams.policy_kwargs"
    policy_kwargs = _as_mapping(policy_kwargs, where)
    policy_class = algorithm_class(algo).policy_aliases[policy]
    params = inspect.signature(policy_class.__init__).parameters
    allowed = tuple(
        sorted(p for p in params if p not in {"self", "observation_space", "action_space"})
    )
    allowed = tuple(p for p in allowed if p != "lr_schedule")
    _check_keys(policy_kwargs, f"{where} (of {policy_class.__name__})", allowed)
    activation = policy_kwargs.get("activation_fn")
    if activation is not None and str(activation).lower() not in ACTIVATIONS:
        raise ConfigError(
            f"{where}.activation_fn {activation!r} is not supported; "
            f"allowed values: {', '.join(ACTIVATIONS)}"
        )
    net_arch = policy_kwargs.get("net_arch")
    if net_arch is not None:
        layers = list(net_arch.values()) if isinstance(net_arch, Mapping) else [net_arch]
        for arch in layers:
            if not isinstance(arch, list) or not all(
                isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in arch
            ):
                raise ConfigError(
                    f"{where}.net_arch must be a list of positive layer sizes or a mapping "
                    f"such as {{pi: [64, 64], vf: [64, 64]}}, got {net_arch!r}"
                )


def _check_finite(value: Any, where: str) -> None:
    """Raise for NaN or infinity anywhere in a (nested) hyperparameter value."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite number, got {value}")
    if isinstance(value, Mapping):
        for key, item in value.items():
            _check_finite(item, f"{where}.{key}")
    elif isinstance(value, list | tuple):
        for item in value:
            _check_finite(item, where)


def _validate_algo_kwargs(algo: str, algo_kwargs: Mapping[str, Any]) -> None:
    allowed = allowed_algo_kwargs(algo)
    for key in algo_kwargs:
        if key not in allowed:
            raise _unknown_key_error(
                key, f"hyperparams (Zoo keys or {algo.upper()} arguments)", (*ZOO_KEYS, *allowed)
            )
        _check_finite(algo_kwargs[key], f"hyperparams.{key}")
    if "learning_rate" in algo_kwargs:
        from .schedules import parse_schedule

        parse_schedule(algo_kwargs["learning_rate"], "hyperparams.learning_rate")
    from .schemas import check_hyperparams  # pydantic: types and ranges per algorithm

    check_hyperparams(algo, algo_kwargs)
    buffer = algo_kwargs.get("replay_buffer_class")
    if buffer is not None and buffer not in REPLAY_BUFFER_CLASSES:
        raise ConfigError(
            f"hyperparams.replay_buffer_class {buffer!r} is not supported; "
            f"allowed values: {', '.join(REPLAY_BUFFER_CLASSES)}"
        )
    if "replay_buffer_kwargs" in algo_kwargs:
        _as_mapping(algo_kwargs["replay_buffer_kwargs"], "hyperparams.replay_buffer_kwargs")


def _resolve_object(
    env_id: str, env_kwargs: dict[str, Any], object_name: str | None
) -> tuple[str, dict[str, Any]]:
    """Put ``object_name`` into the env kwargs, mapping object-specific ids to the generic one."""
    if object_name is None:
        return env_id, env_kwargs
    prefix, sep, rest = env_id.partition("-")
    if prefix.startswith("RollingContact") and sep:
        suffix = rest.rsplit("-", 1)
        if len(suffix) == 2 and suffix[0].lower() in BUILTIN_OBJECTS:
            env_id = f"{prefix}-{suffix[1]}"  # RollingContact-Carrot-v0 -> RollingContact-v0
        env_kwargs = {**env_kwargs, "object": object_name}
        return env_id, env_kwargs
    raise ConfigError(
        f"--object {object_name!r} was given but env.id {env_id!r} is not a RollingContact "
        f"environment, which is the only family with an 'object' argument"
    )


def _object_of(env_kwargs: Mapping[str, Any]) -> str | None:
    value = env_kwargs.get("object")
    return value if isinstance(value, str) else None


def parse_config(
    raw: Mapping[str, Any],
    *,
    name: str = "config",
    object_name: str | None = None,
    total_timesteps: int | None = None,
    n_envs: int | None = None,
    source: str | None = None,
) -> ExperimentConfig:
    """Validate a configuration mapping and resolve it for one object.

    :param raw: the parsed YAML document.
    :param name: configuration name, used for run directories.
    :param object_name: object to resolve the configuration for (applies ``objects.<name>``
        overrides and sets ``env.kwargs.object``), or None to keep the env as configured.
    :param total_timesteps: overrides ``hyperparams.n_timesteps`` if given.
    :param n_envs: overrides ``hyperparams.n_envs`` if given.
    :param source: file name for messages and provenance.
    :return: the resolved, validated configuration.
    :raises ConfigError: on any unknown key, wrong type or invalid value, naming the key, the
        value and (with ``source``) the file.
    """
    try:
        return _parse_config(
            raw,
            name=name,
            object_name=object_name,
            total_timesteps=total_timesteps,
            n_envs=n_envs,
            source=source,
        )
    except ConfigError as exc:
        if source is None or source in str(exc):
            raise
        raise type(exc)(f"{source}: {exc}") from None


def _parse_config(
    raw: Mapping[str, Any],
    *,
    name: str,
    object_name: str | None,
    total_timesteps: int | None,
    n_envs: int | None,
    source: str | None,
) -> ExperimentConfig:
    """:func:`parse_config` without the file name added to its errors."""
    where = f" in {source}" if source else ""
    raw = _as_mapping(raw, f"the configuration{where}")
    _check_keys(raw, f"the top level of the configuration{where}", TOP_LEVEL_KEYS)
    overrides = _as_mapping(raw.get("objects"), "objects")
    base = {k: v for k, v in raw.items() if k != "objects"}
    override_keys = tuple(k for k in TOP_LEVEL_KEYS if k not in ("objects", "algo", "name"))
    for key, override in overrides.items():  # every entry, so a typo never waits for its object
        _check_keys(_as_mapping(override, f"objects.{key}"), f"objects.{key}", override_keys)
    if object_name is not None and object_name in overrides:
        base = _deep_merge(base, _as_mapping(overrides[object_name], f"objects.{object_name}"))

    if "algo" not in base:
        raise ConfigError(f"the configuration{where} has no 'algo'; allowed values: {ALGORITHMS}")
    algo = str(base["algo"]).lower()
    algorithm_class(algo)  # validates the name

    env = _as_mapping(base.get("env"), "env")
    _check_keys(env, "env", ENV_KEYS)
    if "id" not in env or not isinstance(env["id"], str):
        raise ConfigError(f"env.id (a registered Gymnasium id) is required{where}")
    env_kwargs = coerce_numbers(_as_mapping(env.get("kwargs"), "env.kwargs"))
    vec_env = env.get("vec_env", "auto")
    if vec_env not in VEC_ENV_KINDS:
        raise ConfigError(
            f"env.vec_env {vec_env!r} is not supported; allowed values: {', '.join(VEC_ENV_KINDS)}"
        )
    env_id, env_kwargs = _resolve_object(env["id"], env_kwargs, object_name)
    residual = _parse_residual(env.get("residual"))

    hyper = coerce_numbers(_as_mapping(base.get("hyperparams"), "hyperparams"))
    if total_timesteps is not None:
        hyper["n_timesteps"] = total_timesteps
    if n_envs is not None:
        hyper["n_envs"] = n_envs
    policy = hyper.pop("policy", "MlpPolicy")
    policy_aliases = tuple(algorithm_class(algo).policy_aliases)
    if policy not in policy_aliases:
        raise ConfigError(
            f"hyperparams.policy {policy!r} is not a {algo.upper()} policy; "
            f"allowed values: {', '.join(policy_aliases)}"
        )
    n_envs_value = _positive_int(hyper.pop("n_envs", 1), "hyperparams.n_envs")
    n_timesteps = _positive_int(hyper.pop("n_timesteps", 100_000), "hyperparams.n_timesteps")
    normalize = _parse_normalize(hyper.pop("normalize", False))
    noise_type = hyper.pop("noise_type", None)
    noise_std = hyper.pop("noise_std", 0.1)
    if noise_type is not None:
        if noise_type not in NOISE_TYPES:
            raise ConfigError(
                f"hyperparams.noise_type {noise_type!r} is not supported; "
                f"allowed values: {', '.join(NOISE_TYPES)}"
            )
        if algo not in OFF_POLICY:
            raise ConfigError(
                f"hyperparams.noise_type is only used by off-policy algorithms "
                f"({', '.join(sorted(OFF_POLICY))}), not {algo!r}"
            )
        stds = noise_std if isinstance(noise_std, list) else [noise_std]
        if not all(
            isinstance(s, int | float) and not isinstance(s, bool) and math.isfinite(s) and s > 0
            for s in stds
        ):
            raise ConfigError(f"hyperparams.noise_std must be positive, got {noise_std!r}")
    _validate_algo_kwargs(algo, hyper)
    if "policy_kwargs" in hyper:
        _validate_policy_kwargs(algo, policy, hyper["policy_kwargs"])
    buffer = hyper.get("replay_buffer_class")
    if buffer in HER_BUFFER_CLASSES and policy != "MultiInputPolicy":
        raise ConfigError(
            f"{buffer} needs a Dict observation and hyperparams.policy: MultiInputPolicy, "
            f"got policy {policy!r}"
        )

    if residual is not None and buffer in HER_BUFFER_CLASSES:
        raise ConfigError(
            f"env.residual cannot be combined with {buffer}: a relabelled goal changes the "
            "scripted reference action of a stored transition; use a ReplayBuffer or PPO"
        )
    env_section = EnvSpec(id=env_id, kwargs=env_kwargs, vec_env=vec_env, residual=residual)
    algorithm = AlgorithmSpec(
        name=algo,
        policy=policy,
        kwargs=hyper,
        normalize=normalize,
        noise_type=noise_type,
        noise_std=noise_std,
    )
    return ExperimentConfig(
        name=str(_optional_text(base.get("name", name), "name")),
        env=env_section,
        algorithm=algorithm,
        budget=Budget(n_timesteps=n_timesteps, n_envs=n_envs_value),
        eval=_parse_eval(_as_mapping(base.get("eval"), "eval")),
        curriculum=_parse_curriculum(base.get("curriculum")),
        run=_parse_run(_as_mapping(base.get("run"), "run")),
        object_name=object_name if object_name is not None else _object_of(env_kwargs),
        source=source,
        description=_optional_text(base.get("description"), "description"),
    )


def _parse_curriculum(raw: Any) -> Curriculum | None:
    """The ``curriculum`` section (:func:`.curriculum.parse_curriculum`; SB3 loads only
    for a configuration that has one)."""
    if raw is None:
        return None
    from .curriculum import parse_curriculum

    return parse_curriculum(raw)


def load_config(
    path: str | Path,
    *,
    object_name: str | None = None,
    total_timesteps: int | None = None,
    n_envs: int | None = None,
) -> ExperimentConfig:
    """Read a YAML configuration file and resolve it (see :func:`parse_config`).

    :param path: the YAML file, e.g. ``configs/ppo.yaml``.
    :raises ConfigError: if the file is missing, is not valid YAML or fails validation.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"configuration file {str(path)!r} is a directory, not a YAML file")
    if not path.is_file():
        raise ConfigError(f"configuration file {str(path)!r} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(
            f"configuration file {str(path)!r} is not a text file (not UTF-8); expected YAML"
        ) from None
    except OSError as exc:
        raise ConfigError(f"configuration file {str(path)!r} cannot be read: {exc}") from None
    if "\0" in text:
        raise ConfigError(f"configuration file {str(path)!r} is a binary file; expected YAML")
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"configuration file {str(path)!r} is not valid YAML: {exc}") from exc
    return parse_config(
        raw,
        name=path.stem,
        object_name=object_name,
        total_timesteps=total_timesteps,
        n_envs=n_envs,
        source=str(path),
    )
