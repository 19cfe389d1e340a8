"""Vectorised training and evaluation environments built from a configuration.

RollingContact ids use the native batched :class:`rolling_env.envs.RollingContactSB3VecEnv`
(one numpy call steps every env) unless ``env.vec_env: dummy``; any other Gymnasium id, and
rendering, uses SB3's DummyVecEnv of ``gymnasium.make`` envs. Every VecEnv is wrapped in a
VecMonitor so episode returns reach the logger, then optionally in VecNormalize.
"""

from __future__ import annotations

import importlib
import inspect
import pickle
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    VecEnv,
    VecMonitor,
    VecNormalize,
)

from rolling_env.errors import CheckpointError, ConfigError, UntrustedFileError

from . import artifacts
from .config import ExperimentConfig, _unknown_key_error

#: Keyword arguments train.py sets itself (not allowed under env.kwargs).
_RESERVED_ENV_KWARGS = frozenset({"self", "num_envs", "goal_conditioned", "seed", "render_mode"})


def is_rolling_contact(env_id: str) -> bool:
    """True for the ids registered by :mod:`rolling_env` (``RollingContact*``)."""
    return env_id.startswith("RollingContact")


def is_goal_env_id(env_id: str) -> bool:
    """True for the goal-conditioned (Dict observation) RollingContact ids."""
    return env_id.startswith("RollingContactGoal")


def _native_vec_env_class() -> type | None:
    try:
        from rolling_env.envs import RollingContactSB3VecEnv
    except ImportError:
        return None
    return RollingContactSB3VecEnv


def _check_env_id(env_id: str) -> None:
    if env_id not in gym.registry:
        import rolling_env  # noqa: F401  (registers the RollingContact ids)
    if env_id not in gym.registry:
        close = [i for i in gym.registry if i.split("-")[0] == env_id.split("-")[0]]
        hint = f"; similar ids: {', '.join(sorted(close))}" if close else ""
        raise ConfigError(f"env.id {env_id!r} is not a registered Gymnasium id{hint}")


def _entry_point_class(env_id: str) -> Any:
    entry = gym.registry[env_id].entry_point
    if isinstance(entry, str):
        module, _, name = entry.partition(":")
        try:
            return getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            return None
    return entry


def allowed_env_kwargs(env_id: str) -> tuple[str, ...] | None:
    """Keyword arguments ``env.kwargs`` may set for ``env_id``, or None if not knowable.

    Read from the signatures of the env class and its bases (``**kwargs`` passed on to the
    next base); the RollingContact envs take the fields of
    :class:`rolling_env.envs.arguments.EnvArguments`
    (:func:`rolling_env.envs.arguments.argument_names`).
    ``max_episode_steps`` (an argument of ``gymnasium.make`` and of the native VecEnv) is
    always allowed.
    """
    _check_env_id(env_id)
    cls = _entry_point_class(env_id)
    if not inspect.isclass(cls):
        return None
    names: set[str] = {"max_episode_steps"}
    open_ended = True
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        names.update(p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            open_ended = False
            break
    if open_ended and is_rolling_contact(env_id):
        from rolling_env.envs.arguments import argument_names

        names.update(argument_names(goal_conditioned=is_goal_env_id(env_id)))
        open_ended = False
    if open_ended:
        return None
    return tuple(sorted(names - _RESERVED_ENV_KWARGS))


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Raise :class:`ConfigError` for an ``env.kwargs`` key ``env_id`` does not take.

    Runs before any env is built (so before a point cloud is fitted); values are checked by
    the env itself, which does so before fitting too.
    """
    allowed = allowed_env_kwargs(env_id)
    if allowed is not None:
        for key in env_kwargs:
            if key not in allowed:
                raise _unknown_key_error(key, f"env.kwargs (arguments of {env_id})", allowed)
    check_env_values(env_id, env_kwargs)


def check_env_values(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Check the values of ``env.kwargs`` the way the env will, without building it.

    ``max_episode_steps`` (an argument of ``gymnasium.make``) must be an integer >= 1 (a bool
    is no integer here); the RollingContact ids check every argument by
    :meth:`rolling_env.envs.arguments.EnvArguments.validated` (no object is fitted).

    :raises ConfigError: naming the argument, what it must be and the value.
    """
    if "max_episode_steps" in env_kwargs:
        steps = env_kwargs["max_episode_steps"]
        if steps is not None and (
            isinstance(steps, bool) or not isinstance(steps, int) or steps < 1
        ):
            raise ConfigError(
                f"env.kwargs.max_episode_steps must be an integer >= 1 or null, got {steps!r}"
            )
    if not is_rolling_contact(env_id):
        return
    from rolling_env.envs.arguments import EnvArguments, check_box_only
    from rolling_env.errors import EnvConfigurationError

    values = {**(gym.registry[env_id].kwargs or {}), **env_kwargs}
    values.pop("max_episode_steps", None)
    try:
        EnvArguments(**values).validated()
        check_box_only(values, goal_conditioned=is_goal_env_id(env_id))
    except (EnvConfigurationError, TypeError) as exc:
        raise ConfigError(f"env.kwargs of {env_id}: {exc}") from None


def make_vec_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    n_envs: int,
    *,
    seed: int | None,
    vec_env: str = "auto",
    render_mode: str | None = None,
    residual: float | None = None,
) -> VecEnv:
    """Build ``n_envs`` copies of an environment as one SB3 VecEnv (with a VecMonitor).

    :param env_id: Gymnasium id.
    :param env_kwargs: keyword arguments of ``gymnasium.make``.
    :param n_envs: number of parallel envs.
    :param seed: base seed (env ``i`` gets ``seed + i``), or None.
    :param vec_env: "auto" (native batched env for RollingContact ids), "native" or "dummy".
    :param render_mode: passed to the env (forces DummyVecEnv, which renders env 0).
    :param residual: the scale of a residual correction (``env.residual``): the env then
        executes the scripted reference plus it (:class:`agents.residual.ResidualVecEnv`,
        inside the VecMonitor); None for pure RL.
    :return: the monitored VecEnv, already seeded (call ``reset()`` to start).
    """
    _check_env_id(env_id)
    native = _native_vec_env_class() if is_rolling_contact(env_id) else None
    use_native = vec_env == "native" or (
        vec_env == "auto" and native is not None and render_mode is None
    )
    if use_native:
        if native is None or not is_rolling_contact(env_id):
            raise ConfigError(
                f"env.vec_env 'native' needs a RollingContact id and "
                f"rolling_env.envs.RollingContactSB3VecEnv, got {env_id!r}"
            )
        kwargs = {**(gym.registry[env_id].kwargs or {}), **env_kwargs}
        venv: VecEnv = native(n_envs, goal_conditioned=is_goal_env_id(env_id), seed=seed, **kwargs)
    else:
        make_kwargs = dict(env_kwargs)
        if render_mode is not None:
            make_kwargs["render_mode"] = render_mode

        def make_one() -> gym.Env:
            return gym.make(env_id, **make_kwargs)

        venv = DummyVecEnv([make_one] * n_envs)
        if seed is not None:
            venv.seed(seed)
    if residual is not None:
        from .residual import ResidualVecEnv

        venv = ResidualVecEnv(venv, residual)
    return VecMonitor(venv)


def wrap_normalize(
    venv: VecEnv,
    normalize: dict[str, Any] | None,
    *,
    gamma: float,
    stats_path: str | Path | None = None,
    training: bool = True,
    trust_pickle: bool = False,
) -> VecEnv:
    """Optionally wrap ``venv`` in VecNormalize, fresh or with saved statistics.

    :param venv: the env to wrap.
    :param normalize: VecNormalize kwargs from the config, or None for no normalisation.
    :param gamma: discount used by the reward normaliser (the algorithm's gamma by default).
    :param stats_path: a ``vecnormalize.pkl`` whose statistics to load, or None for fresh
        statistics. They are read from its pickle-free JSON twin (``vecnormalize.json``,
        written by train.py); the pickle itself only with ``trust_pickle`` (see
        docs/training.md, security).
    :param training: False freezes the statistics and disables reward normalisation (eval).
    :param trust_pickle: allow reading the pickle when there is no JSON twin.
    """
    if normalize is None:
        if stats_path is not None and (
            Path(stats_path).exists() or artifacts.stats_json_path_for(stats_path).exists()
        ):
            raise ConfigError(
                f"{stats_path} holds VecNormalize statistics but the config disables normalize"
            )
        return venv
    if stats_path is not None:
        wrapped = load_vecnormalize(stats_path, venv, trust_pickle=trust_pickle)
    else:
        kwargs = {"gamma": gamma, **normalize}
        wrapped = VecNormalize(venv, **kwargs)
    wrapped.training = training
    if not training:
        wrapped.norm_reward = False
    return wrapped


def load_vecnormalize(
    stats_path: str | Path, venv: VecEnv, *, trust_pickle: bool = False
) -> VecNormalize:
    """Saved VecNormalize statistics around ``venv``, from the JSON twin of ``stats_path``.

    The pickle ``stats_path`` is never read unless ``trust_pickle`` (unpickling runs code
    stored in the file); then with a warning naming the risk.

    :raises ConfigError: if no statistics file exists or the statistics do not fit ``venv``.
    :raises UntrustedFileError: only the pickle exists and ``trust_pickle`` is False.
    :raises CheckpointError: if the file is truncated, corrupt or outside its schema.
    """
    stats_path = Path(stats_path)
    json_path = artifacts.stats_json_path_for(stats_path)
    if json_path.is_file():
        return artifacts.vecnormalize_from_dict(
            artifacts.read_json(json_path), venv, repr(str(json_path))
        )
    if not stats_path.is_file():
        raise ConfigError(
            f"the config normalises observations but the statistics file {str(json_path)!r} "
            f"(or {str(stats_path)!r}) does not exist (it is saved next to the model as "
            f"vecnormalize.json/.pkl)"
        )
    if not trust_pickle:
        raise UntrustedFileError(
            f"refusing to load the VecNormalize statistics {str(stats_path)!r}: its pickle-free "
            f"JSON twin {str(json_path)!r} is missing and {artifacts.PICKLE_RISK}; restore the "
            f"JSON file, or pass --trust-pickle (trust_pickle=True) only if the file comes "
            f"from a source you trust"
        )
    warnings.warn(
        f"--trust-pickle: unpickling the VecNormalize statistics {str(stats_path)!r} (no JSON "
        f"twin); {artifacts.PICKLE_RISK}",
        UserWarning,
        stacklevel=2,
    )
    try:
        return VecNormalize.load(str(stats_path), venv)  # trusted: --trust-pickle
    except AssertionError as exc:  # SB3 checks the spaces with assert
        raise ConfigError(
            f"the observation statistics {str(stats_path)!r} do not fit this env ({exc}); "
            f"evaluate the model on the env variant it was trained on (same id, task and "
            f"slip setting)"
        ) from exc
    except (EOFError, pickle.UnpicklingError, AttributeError, ValueError, TypeError) as exc:
        raise CheckpointError(
            f"the statistics file {str(stats_path)!r} is truncated or not a VecNormalize "
            f"pickle: {exc!r}"
        ) from exc


def make_training_env(config: ExperimentConfig, *, seed: int | None) -> VecEnv:
    """The training VecEnv of a configuration, with fresh VecNormalize statistics if enabled."""
    venv = make_vec_env(
        config.env_id,
        config.env_kwargs,
        config.n_envs,
        seed=seed,
        vec_env=config.vec_env,
        residual=config.residual,
    )
    gamma = float(config.algo_kwargs.get("gamma", 0.99))
    return wrap_normalize(venv, config.normalize, gamma=gamma)


def env_kwargs_for_object(config: ExperimentConfig, object_name: str | None) -> dict[str, Any]:
    """The config's env kwargs with ``object`` replaced (for cross-object evaluation)."""
    kwargs = dict(config.env_kwargs)
    if object_name is not None:
        if not is_rolling_contact(config.env_id):
            raise ConfigError(
                f"cannot evaluate {config.env_id!r} on object {object_name!r}: only "
                f"RollingContact environments take an object"
            )
        kwargs["object"] = object_name
    return kwargs
