"""Typed, ranged schemas (pydantic) of the values a run reads: hyperparameters and statistics.

:func:`check_hyperparams` validates the ``hyperparams`` section of a configuration against
the schema of its algorithm (:data:`HYPERPARAM_SCHEMAS`: one pydantic model per SB3 class,
with the types and ranges SB3 itself does not check, plus ``policy_kwargs`` and
``optimizer_kwargs``); :func:`check_vecnormalize` validates saved VecNormalize statistics
(:class:`VecNormalizeStats`). A value outside its schema raises the project's error naming
the key, the requirement and the value, never a torch or SB3 traceback later.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import annotated_types
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    ValidationError,
)
from pydantic.fields import FieldInfo

from rolling_env.errors import ConfigError


# ----------------------------------------------------------------------- value types
def _number(value: Any) -> Any:
    """A real number (bools and strings are no numbers here; YAML numbers already are)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError("not a number")
    if not math.isfinite(value):
        raise ValueError("not finite")
    return float(value)


def _integer(value: Any) -> Any:
    """An integer (an integral float such as ``1.0e5`` counts; a bool does not)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError("not an integer")
    if not math.isfinite(value) or float(value) != int(value):
        raise ValueError("not an integer")
    return int(value)


def _schedule(value: Any) -> Any:
    """A Zoo schedule string (``"lin_3e-4"``), checked by ``parse_schedule``."""
    from .schedules import parse_schedule

    if not isinstance(value, str):
        raise ValueError("not a schedule")
    parse_schedule(value, "value")
    return value


def _rate_or_schedule(high: float) -> Any:
    """A validator: a number in (0, high] or a schedule string."""

    def check(value: Any) -> Any:
        if isinstance(value, str):
            return _schedule(value)
        number = _number(value)
        if not 0.0 < number <= high:
            raise ValueError("out of range")
        return number

    return check


def _sac_ent_coef(value: Any) -> Any:
    """SAC's ``ent_coef``: a number > 0, ``"auto"`` or ``"auto_<initial value > 0>"``."""
    if isinstance(value, str):
        if value == "auto":
            return value
        if value.startswith("auto_"):
            try:
                initial = float(value[5:])
            except ValueError:
                raise ValueError("bad auto value") from None
            if math.isfinite(initial) and initial > 0:
                return value
        raise ValueError("bad ent_coef string")
    number = _number(value)
    if number <= 0:
        raise ValueError("not positive")
    return number


def _target_entropy(value: Any) -> Any:
    if value == "auto":
        return value
    return _number(value)


def _train_freq(value: Any) -> Any:
    """An int >= 1 or ``[n, "step" | "episode"]``."""
    if isinstance(value, list | tuple):
        if len(value) == 2 and value[1] in ("step", "episode"):
            count = _integer(value[0])
            if count >= 1:
                return list(value)
        raise ValueError("bad train_freq")
    count = _integer(value)
    if count < 1:
        raise ValueError("not >= 1")
    return count


def _gradient_steps(value: Any) -> Any:
    """An int >= 1, or -1 (as many gradient steps as env steps)."""
    count = _integer(value)
    if count < 1 and count != -1:
        raise ValueError("not >= 1 or -1")
    return count


#: ``policy_kwargs.optimizer_class`` values (with or without ``torch.optim.``).
OPTIMIZERS = ("Adam", "AdamW", "RMSprop", "SGD")


def _optimizer(value: Any) -> Any:
    name = value.removeprefix("torch.optim.") if isinstance(value, str) else None
    if name not in OPTIMIZERS:
        raise ValueError("unknown optimizer")
    return name


_Num = BeforeValidator(_number)
_Int = BeforeValidator(_integer)
#: Finite numbers and integers with their bounds (pydantic ``Field`` constraints).
Fraction = Annotated[float, _Num, Field(ge=0.0, le=1.0)]
NonNegative = Annotated[float, _Num, Field(ge=0.0)]
Positive = Annotated[float, _Num, Field(gt=0.0)]
SmallPositive = Annotated[float, _Num, Field(gt=0.0, le=1.0)]
Beta = Annotated[float, _Num, Field(ge=0.0, lt=1.0)]
LogStd = Annotated[float, _Num, Field(ge=-20.0, le=5.0)]
Count = Annotated[int, _Int, Field(ge=1)]
NonNegativeCount = Annotated[int, _Int, Field(ge=0)]
SdeFrequency = Annotated[int, _Int, Field(ge=-1)]
Rate = Annotated[Any, BeforeValidator(_rate_or_schedule(1.0))]
ValueClip = Annotated[Any, BeforeValidator(_rate_or_schedule(10.0))]

#: Requirements of the values checked by a validator function (no pydantic bounds to read).
_REQUIREMENTS = {
    "learning_rate": "a number in (0, 1] or a schedule such as 'lin_3e-4'",
    "clip_range": "a number in (0, 1] or a schedule such as 'lin_0.2'",
    "clip_range_vf": "None, a number in (0, 10] or a schedule such as 'lin_0.2'",
    "ent_coef": "a number > 0, 'auto' or 'auto_<initial value>' (SAC)",
    "target_entropy": "'auto' or a number",
    "train_freq": "an integer >= 1 or [n, 'step' | 'episode']",
    "gradient_steps": "an integer >= 1, or -1 (one per env step)",
    "optimizer_class": f"one of {', '.join(OPTIMIZERS)} (optionally 'torch.optim.<name>')",
    "betas": "two numbers in [0, 1)",
}


# ------------------------------------------------------------------------- schemas
class _Schema(BaseModel):
    """Only the given keys are validated (defaults are never checked); other keys pass (the
    configuration's key check names unknown keys)."""

    model_config = ConfigDict(extra="allow", arbitrary_types_allowed=True)


class OptimizerKwargs(_Schema):
    """``policy_kwargs.optimizer_kwargs`` (the keys of torch's Adam, AdamW, RMSprop, SGD)."""

    model_config = ConfigDict(extra="forbid")

    eps: SmallPositive = 1e-8
    weight_decay: NonNegative = 0.0
    betas: tuple[Beta, Beta] = (0.9, 0.999)
    momentum: NonNegative = 0.0
    alpha: Fraction = 0.99
    dampening: NonNegative = 0.0
    amsgrad: StrictBool = False
    nesterov: StrictBool = False
    centered: StrictBool = False


class PolicyKwargs(_Schema):
    """``hyperparams.policy_kwargs`` values of the SB3 actor-critic policies."""

    ortho_init: StrictBool = True
    log_std_init: LogStd = 0.0
    full_std: StrictBool = True
    use_expln: StrictBool = False
    squash_output: StrictBool = False
    share_features_extractor: StrictBool = True
    normalize_images: StrictBool = True
    n_critics: Count = 2
    n_quantiles: Count = 25
    clip_mean: Positive = 2.0
    use_sde: StrictBool = False
    optimizer_class: Annotated[Any, BeforeValidator(_optimizer)] = "Adam"
    optimizer_kwargs: OptimizerKwargs | None = None


class _Common(_Schema):
    learning_rate: Rate = 3e-4
    gamma: Fraction = 0.99
    use_sde: StrictBool = False
    sde_sample_freq: SdeFrequency = -1
    stats_window_size: Count = 100
    policy_kwargs: PolicyKwargs | None = None


class _OnPolicy(_Common):
    n_steps: Count = 2048
    gae_lambda: Fraction = 0.95
    ent_coef: NonNegative = 0.0
    vf_coef: NonNegative = 0.5
    max_grad_norm: NonNegative = 0.5
    normalize_advantage: StrictBool = True


class PPOHyperparams(_OnPolicy):
    """PPO (SB3 ``PPO.__init__``)."""

    batch_size: Count = 64
    n_epochs: Count = 10
    clip_range: Rate = 0.2
    clip_range_vf: ValueClip | None = None
    target_kl: Positive | None = None


class A2CHyperparams(_OnPolicy):
    """A2C (SB3 ``A2C.__init__``)."""

    rms_prop_eps: SmallPositive = 1e-5
    use_rms_prop: StrictBool = True


class _OffPolicy(_Common):
    buffer_size: Count = 1_000_000
    learning_starts: NonNegativeCount = 100
    batch_size: Count = 256
    tau: Fraction = 0.005
    train_freq: Annotated[Any, BeforeValidator(_train_freq)] = 1
    gradient_steps: Annotated[Any, BeforeValidator(_gradient_steps)] = 1
    optimize_memory_usage: StrictBool = False
    n_steps: Count = 1


class SACHyperparams(_OffPolicy):
    """SAC (SB3 ``SAC.__init__``)."""

    ent_coef: Annotated[Any, BeforeValidator(_sac_ent_coef)] = "auto"
    target_update_interval: Count = 1
    target_entropy: Annotated[Any, BeforeValidator(_target_entropy)] = "auto"
    use_sde_at_warmup: StrictBool = False


class TD3Hyperparams(_OffPolicy):
    """TD3 (SB3 ``TD3.__init__``)."""

    policy_delay: Count = 2
    target_policy_noise: NonNegative = 0.2
    target_noise_clip: NonNegative = 0.5


class TQCHyperparams(SACHyperparams):
    """TQC (sb3-contrib ``TQC.__init__``: SAC's arguments plus the quantiles dropped)."""

    top_quantiles_to_drop_per_net: NonNegativeCount = 2


class DDPGHyperparams(_OffPolicy):
    """DDPG (SB3 ``DDPG.__init__``)."""


HYPERPARAM_SCHEMAS: dict[str, type[_Schema]] = {
    "a2c": A2CHyperparams,
    "ddpg": DDPGHyperparams,
    "ppo": PPOHyperparams,
    "sac": SACHyperparams,
    "td3": TD3Hyperparams,
    "tqc": TQCHyperparams,
}


# ------------------------------------------------------------- error messages
def _bounds_text(info: FieldInfo | None) -> str | None:
    """``in [0.0, 1.0]``, ``>= 1``, ``in (0.0, 1.0]``, ... from a field's pydantic bounds."""
    if info is None:
        return None
    low: Any = None
    high: Any = None
    low_open = high_open = False
    for item in _metadata(info):
        if isinstance(item, annotated_types.Ge):
            low = item.ge
        elif isinstance(item, annotated_types.Gt):
            low, low_open = item.gt, True
        elif isinstance(item, annotated_types.Le):
            high = item.le
        elif isinstance(item, annotated_types.Lt):
            high, high_open = item.lt, True
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high}"
    return None


def _metadata(info: FieldInfo) -> list[Any]:
    """The constraint objects of a field, also those nested in its ``Annotated`` type."""
    found = list(info.metadata)
    annotation = info.annotation
    for arg in getattr(annotation, "__metadata__", ()):
        found.append(arg)
        found.extend(getattr(arg, "metadata", ()))
    return found


def _field_info(model: type[BaseModel], loc: tuple[Any, ...]) -> tuple[FieldInfo | None, str]:
    """The field of ``model`` at an error location (nested models followed) and its name."""
    info: FieldInfo | None = None
    current: Any = model
    name = ""
    for part in loc:
        if not isinstance(part, str):
            continue
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            return None, part
        info, name = fields[part], part
        annotation = info.annotation
        nested = [
            a
            for a in (*getattr(annotation, "__args__", ()), annotation)
            if isinstance(a, type) and issubclass(a, BaseModel)
        ]
        current = nested[0] if nested else None
    return info, name


def _kind(info: FieldInfo | None) -> str:
    """What a field holds, for the type half of a message."""
    text = repr(info.annotation) if info is not None else ""
    for item in _metadata(info) if info is not None else []:
        func = getattr(item, "func", None)
        if func is _integer:
            return "an integer"
        if func is _number:
            return "a number"
    if "bool" in text:
        return "true or false"
    if "OptimizerKwargs" in text:
        return "a mapping of optimizer arguments (eps, weight_decay, betas, ...)"
    return "a valid value"


def _message(model: type[BaseModel], where: str, error: Any) -> str:
    loc = tuple(error.get("loc", ()))
    info, name = _field_info(model, loc)
    key = ".".join(str(p) for p in loc if isinstance(p, str))
    value = error.get("input")
    got = value if isinstance(value, int | float) and not isinstance(value, bool) else repr(value)
    if error.get("type") == "extra_forbidden":
        allowed = ", ".join(sorted(OptimizerKwargs.model_fields))
        return (
            f"unknown key {loc[-1]!r} in {where}.{'.'.join(map(str, loc[:-1]))}; allowed: {allowed}"
        )
    kind = _kind(info)
    if kind not in ("a number", "an integer") and name in _REQUIREMENTS:
        return f"{where}.{key} must be {_REQUIREMENTS[name]}, got {got}"
    bounds = _bounds_text(info)
    numeric = isinstance(value, int | float) and not isinstance(value, bool)
    if kind == "an integer" and numeric and float(value) == int(value) and bounds:
        return f"{where}.{key} must be {bounds.removeprefix('in ')}, got {got}"
    if bounds and numeric and math.isfinite(value):
        if kind == "an integer" and float(value) != int(value):
            return f"{where}.{key} must be an integer, got {got}"
        return f"{where}.{key} must be in {bounds}, got {got}".replace("in in ", "in ")
    return f"{where}.{key} must be {kind}, got {got}"


def validate(model: type[BaseModel], data: Mapping[str, Any], where: str, error: type) -> Any:
    """``model`` validated from ``data``; the first failure as ``error`` naming the key.

    :param where: the prefix of the keys in messages (``hyperparams``).
    :param error: the project exception to raise (a :class:`ConfigError` subclass).
    """
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        raise error(_message(model, where, first)) from None


def check_hyperparams(algo: str, hyperparams: Mapping[str, Any]) -> None:
    """Check the algorithm arguments of ``hyperparams`` against :data:`HYPERPARAM_SCHEMAS`.

    :raises ConfigError: naming the key, what it must be and the value.
    """
    validate(HYPERPARAM_SCHEMAS[algo], hyperparams, "hyperparams", ConfigError)


# ----------------------------------------------------------- VecNormalize statistics
#: Largest |mean| and variance accepted in saved statistics: observations and returns of a
#: real env are far smaller (float32 observations hold 7 digits; 1e9 is no running mean of
#: them), while 1e308 overflows the normalisation to inf/NaN.
MAX_STATISTIC = 1.0e9
Clip = Annotated[float, _Num, Field(gt=0.0, le=MAX_STATISTIC)]


def _statistics_array(value: Any) -> Any:
    """A (nested) list of finite numbers or one number, each |x| <= :data:`MAX_STATISTIC`."""
    import numpy as np

    def leaves(item: Any) -> list[Any]:
        if isinstance(item, list):
            return [leaf for sub in item for leaf in leaves(sub)]
        return [item]

    for leaf in leaves(value):
        number = _number(leaf)
        if abs(number) > MAX_STATISTIC:
            raise ValueError("out of range")
    try:
        return np.asarray(value, dtype=np.float64).tolist()
    except ValueError:
        raise ValueError("ragged") from None


Statistic = Annotated[Any, BeforeValidator(_statistics_array)]


class RunningStats(BaseModel):
    """One RunningMeanStd: mean, variance (>= 0) and the sample count (> 0)."""

    model_config = ConfigDict(extra="forbid")

    mean: Statistic
    var: Statistic
    count: Positive


class VecNormalizeStats(BaseModel):
    """The JSON written by :func:`agents.artifacts.vecnormalize_to_dict` (version 1)."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["rolling-env-vecnormalize"]
    version: Literal[1]
    norm_obs: StrictBool
    norm_reward: StrictBool
    clip_obs: Clip
    clip_reward: Clip
    gamma: Fraction
    epsilon: SmallPositive
    norm_obs_keys: list[str] | None
    obs_rms: RunningStats | dict[str, RunningStats] | None
    ret_rms: RunningStats


_STATS_REQUIREMENTS = {
    "format": "'rolling-env-vecnormalize'",
    "version": "1 (the only version this release reads)",
    "mean": f"finite numbers of magnitude <= {MAX_STATISTIC:g}",
    "var": f"finite numbers in [0, {MAX_STATISTIC:g}]",
    "obs_rms": "a mapping of mean, var and count (or one per observation key), or null",
    "ret_rms": "a mapping of mean, var and count",
    "norm_obs_keys": "a list of observation keys or null",
}


def check_vecnormalize(data: Any, where: str, error: type) -> VecNormalizeStats:
    """Validate statistics JSON; variances must also be >= 0 and ``obs_rms`` set if used.

    :param where: names the file in messages.
    :param error: the project exception to raise.
    """
    if not isinstance(data, dict):
        raise error(f"{where} is not a VecNormalize statistics file (not a JSON object)")
    try:
        stats = VecNormalizeStats.model_validate(data)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        loc = tuple(  # without the union branch names pydantic adds ("RunningStats", ...)
            p
            for p in first.get("loc", ())
            if isinstance(p, str) and p != "RunningStats" and "[" not in p
        )
        named = [p for p in loc if p in _STATS_REQUIREMENTS]
        key = ".".join(loc) or "?"
        if first.get("type") == "missing":
            raise error(f"{where} has no {key!r} (every statistics file has it)") from None
        if named and loc[-1] in _STATS_REQUIREMENTS:
            requirement = _STATS_REQUIREMENTS[loc[-1]]
        else:
            info = _field_info(VecNormalizeStats, loc)[0]
            bounds = _bounds_text(info)
            requirement = (
                (bounds if bounds.startswith("in") else f"a number {bounds}")
                if bounds
                else _kind(info)
            )
        value = first.get("input")
        raise error(f"{where}: {key} must be {requirement}, got {value!r}") from None
    for name, rms in _all_rms(stats):
        import numpy as np

        if (np.asarray(rms.var) < 0).any():
            raise error(f"{where}: {name}.var must be >= 0 (a variance), got {rms.var!r}")
    if stats.norm_obs and stats.obs_rms is None:
        raise error(f"{where}: norm_obs is true but obs_rms is null")
    return stats


def _all_rms(stats: VecNormalizeStats) -> list[tuple[str, RunningStats]]:
    found = [("ret_rms", stats.ret_rms)]
    if isinstance(stats.obs_rms, dict):
        found += [(f"obs_rms.{key}", rms) for key, rms in stats.obs_rms.items()]
    elif stats.obs_rms is not None:
        found.append(("obs_rms", stats.obs_rms))
    return found
