"""Building, saving and loading SB3 models from an :class:`~agents.config.ExperimentConfig`."""

from __future__ import annotations

import copy
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import (
    ActionNoise,
    NormalActionNoise,
    OrnsteinUhlenbeckActionNoise,
)
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from rolling_env.errors import CheckpointError, ConfigError

from . import artifacts
from .config import ACTIVATIONS, ALGORITHMS, ExperimentConfig, algorithm_class
from .schedules import parse_schedule

_ACTIVATION_CLASSES: dict[str, type[nn.Module]] = {
    "elu": nn.ELU,
    "gelu": nn.GELU,
    "leaky_relu": nn.LeakyReLU,
    "relu": nn.ReLU,
    "silu": nn.SiLU,
    "tanh": nn.Tanh,
}
assert set(_ACTIVATION_CLASSES) == set(ACTIVATIONS)

GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")


def policy_kwargs_from_config(raw: dict[str, Any] | None) -> dict[str, Any] | None:
    """Turn YAML policy kwargs into SB3 ones (activation names become torch classes)."""
    if raw is None:
        return None
    kwargs = copy.deepcopy(dict(raw))
    if "activation_fn" in kwargs:
        kwargs["activation_fn"] = _ACTIVATION_CLASSES[str(kwargs["activation_fn"]).lower()]
    if isinstance(kwargs.get("optimizer_class"), str):  # validated: agents.schemas.OPTIMIZERS
        import torch

        name = kwargs["optimizer_class"].removeprefix("torch.optim.")
        kwargs["optimizer_class"] = getattr(torch.optim, name)
    if isinstance(kwargs.get("optimizer_kwargs"), dict) and "betas" in kwargs["optimizer_kwargs"]:
        kwargs["optimizer_kwargs"]["betas"] = tuple(kwargs["optimizer_kwargs"]["betas"])
    if isinstance(kwargs.get("net_arch"), dict):
        kwargs["net_arch"] = {str(k): list(v) for k, v in kwargs["net_arch"].items()}
    return kwargs


def make_action_noise(
    noise_type: str | None, noise_std: float | list[float], action_space: spaces.Space
) -> ActionNoise | None:
    """Exploration noise for off-policy algorithms, in units of the (normalised) action.

    :param noise_type: "normal", "ornstein-uhlenbeck" or None.
    :param noise_std: standard deviation, scalar or one per action dimension.
    :param action_space: the env's Box action space.
    """
    if noise_type is None:
        return None
    if not isinstance(action_space, spaces.Box):
        raise ConfigError(f"action noise needs a Box action space, got {action_space}")
    dim = int(np.prod(action_space.shape))
    sigma = np.broadcast_to(np.asarray(noise_std, dtype=np.float64), (dim,)).copy()
    mean = np.zeros(dim)
    if noise_type == "normal":
        return NormalActionNoise(mean=mean, sigma=sigma)
    return OrnsteinUhlenbeckActionNoise(mean=mean, sigma=sigma)


def is_goal_space(space: spaces.Space) -> bool:
    """True for a GoalEnv-style Dict space (observation / achieved_goal / desired_goal)."""
    return isinstance(space, spaces.Dict) and all(k in space.spaces for k in GOAL_KEYS)


def check_policy_matches_env(config: ExperimentConfig, env: VecEnv) -> None:
    """Fail early, with a clear message, on HER or policy choices the env cannot serve."""
    space = env.observation_space
    if config.uses_her and not is_goal_space(space):
        raise ConfigError(
            f"HerReplayBuffer needs a goal-conditioned env whose observation is a Dict with "
            f"keys {', '.join(GOAL_KEYS)}; env {config.env_id!r} has {space}. Use a "
            f"RollingContactGoal-* id for HER"
        )
    if isinstance(space, spaces.Dict) and config.policy != "MultiInputPolicy":
        raise ConfigError(
            f"env {config.env_id!r} has a Dict observation; set hyperparams.policy: "
            f"MultiInputPolicy (got {config.policy!r})"
        )
    if not isinstance(space, spaces.Dict) and config.policy == "MultiInputPolicy":
        raise ConfigError(
            f"env {config.env_id!r} has a {type(space).__name__} observation; "
            f"set hyperparams.policy: MlpPolicy"
        )


def algo_kwargs_from_config(config: ExperimentConfig, env: VecEnv) -> dict[str, Any]:
    """The keyword arguments of the SB3 class: schedules, noise, replay buffer, policy kwargs."""
    kwargs = copy.deepcopy(config.algo_kwargs)
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if isinstance(kwargs.get(key), str):
            kwargs[key] = parse_schedule(kwargs[key], f"hyperparams.{key}")
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = policy_kwargs_from_config(kwargs["policy_kwargs"])
    if kwargs.get("replay_buffer_class") == "HerReplayBuffer":
        from stable_baselines3 import HerReplayBuffer

        kwargs["replay_buffer_class"] = HerReplayBuffer
    elif kwargs.get("replay_buffer_class") == "GoalFrameHerReplayBuffer":
        from .her import GoalFrameHerReplayBuffer

        kwargs["replay_buffer_class"] = GoalFrameHerReplayBuffer
    elif kwargs.get("replay_buffer_class") == "ReplayBuffer":
        kwargs.pop("replay_buffer_class")
    if "train_freq" in kwargs and isinstance(kwargs["train_freq"], list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    noise = make_action_noise(config.noise_type, config.noise_std, env.action_space)
    if noise is not None:
        kwargs["action_noise"] = noise
    return kwargs


def build_model(
    config: ExperimentConfig,
    env: VecEnv,
    *,
    seed: int | None,
    verbose: int = 0,
) -> BaseAlgorithm:
    """A fresh SB3 model for ``config`` on ``env`` (CPU).

    :param config: resolved configuration.
    :param env: training VecEnv (from :func:`agents.envs.make_training_env`).
    :param seed: seed of the model's random generators.
    :param verbose: SB3 verbosity.
    :raises ConfigError: if the policy, HER setting or a hyperparameter does not fit the env.
    """
    check_policy_matches_env(config, env)
    cls = algorithm_class(config.algo)
    kwargs = algo_kwargs_from_config(config, env)
    try:
        return cls(config.policy, env, seed=seed, verbose=verbose, device="cpu", **kwargs)
    except (TypeError, AssertionError) as exc:
        raise ConfigError(
            f"{config.algo.upper()} rejected the hyperparameters of {config.source or config.name}"
            f": {exc}"
        ) from exc


def load_model(
    path: str | Path, algo: str, env: VecEnv | None = None, *, trust_pickle: bool = False
) -> BaseAlgorithm:
    """Load a saved model, checking the file and, if ``env`` is given, the spaces.

    Observation spaces are compared by shape and dtype only (bounds may differ between
    objects), so a policy trained on one object loads for evaluation on another. The env is
    attached only where SB3 needs it (HER models).

    :param path: the ``.zip`` written by ``model.save``.
    :param algo: algorithm key of the model.
    :param env: evaluation env whose spaces must match the model's, or None.
    :param trust_pickle: load a zip whose SHA-256 no metadata records (SB3 zips hold
        cloudpickled objects: loading one runs code stored in it).
    :raises ConfigError: if the file is missing or is not a model, or the spaces do not match.
    :raises UntrustedFileError: the zip is not vouched for by a recorded digest.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"model file {str(path)!r} does not exist")
    cls = algorithm_class(algo)
    data = _read_model_data(path, trust_pickle=trust_pickle)
    check_model_algorithm(path, algo, data)
    if env is not None:
        check_spaces_match(SimpleNamespace(**data), env, str(path))
    needs_env = data.get("replay_buffer_class") is not None and "Her" in getattr(
        data["replay_buffer_class"], "__name__", ""
    )
    try:
        return cls.load(str(path), env=env if needs_env else None, device="cpu")
    except (KeyError, AttributeError, ValueError, RuntimeError, EOFError) as exc:
        raise CheckpointError(f"cannot load {str(path)!r} as {algo.upper()}: {exc!r}") from exc


def _read_model_data(path: Path, *, trust_pickle: bool = False) -> dict[str, Any]:
    """The archive's data; unpickled only for a zip vouched for by its recorded SHA-256
    (:func:`agents.artifacts.check_unpickle_allowed`) or with ``trust_pickle``."""
    from stable_baselines3.common.save_util import load_from_zip_file

    artifacts.check_model_file(path)
    artifacts.check_unpickle_allowed(path, path, trust_pickle=trust_pickle)
    try:
        data, _, _ = load_from_zip_file(str(path), device="cpu", load_data=True)
    except Exception as exc:  # zipfile, pickle and torch errors of a corrupt file
        raise CheckpointError(
            f"{str(path)!r} is not a Stable-Baselines3 model file: {exc}"
        ) from exc
    if not data or "observation_space" not in data:
        raise CheckpointError(f"{str(path)!r} is not a Stable-Baselines3 model file")
    return data


def model_algorithms(
    path: str | Path, data: dict[str, Any] | None = None, *, trust_pickle: bool = False
) -> frozenset[str]:
    """The algorithm keys a saved model can belong to.

    From the metadata train.py writes next to it, else from the archive: the policy class
    (PPO/A2C share one: ``n_epochs`` tells them apart; DDPG and TD3 share everything, so both
    are returned).

    :param data: the archive's data if already read (see :func:`_read_model_data`).
    :raises CheckpointError: for a missing, partial or corrupt file.
    """
    path = Path(path)
    meta = artifacts.checkpoint_metadata(path)
    if meta is not None and meta.get("algo") in ALGORITHMS:
        if data is None:
            artifacts.check_model_file(path)
        return frozenset({meta["algo"]})
    if data is None:
        data = _read_model_data(path, trust_pickle=trust_pickle)
    policy_class = data.get("policy_class")
    found = {
        algo for algo in ALGORITHMS if policy_class in algorithm_class(algo).policy_aliases.values()
    }
    if {"ppo", "a2c"} <= found:
        found.discard("a2c" if "n_epochs" in data else "ppo")
    return frozenset(found)


def check_model_algorithm(
    path: str | Path,
    algo: str,
    data: dict[str, Any] | None = None,
    *,
    trust_pickle: bool = False,
) -> None:
    """Raise :class:`CheckpointError` if the model at ``path`` was not trained with ``algo``."""
    found = model_algorithms(path, data, trust_pickle=trust_pickle)
    if found and algo not in found:
        raise CheckpointError(
            f"{str(path)!r} was trained with {'/'.join(sorted(a.upper() for a in found))} but "
            f"the configuration says algo: {algo}; resume without --config (the run's "
            f"config.yaml is used) or with the configuration it was trained with"
        )


def load_checkpoint(
    path: str | Path, algo: str, env: VecEnv, *, trust_pickle: bool = False
) -> BaseAlgorithm:
    """Load a checkpoint to continue training on ``env``.

    :param trust_pickle: load a zip whose SHA-256 no metadata records (see :func:`load_model`).
    :raises CheckpointError: if the file is partial, corrupt or of another algorithm.
    :raises UntrustedFileError: the zip is not vouched for by a recorded digest.
    """
    path = Path(path)
    check_model_algorithm(path, algo, trust_pickle=trust_pickle)
    artifacts.check_unpickle_allowed(path, path, trust_pickle=trust_pickle)
    try:
        return algorithm_class(algo).load(str(path), env=env, device="cpu")
    except (KeyError, AttributeError, ValueError, RuntimeError, EOFError) as exc:
        raise CheckpointError(
            f"cannot load checkpoint {str(path)!r} as {algo.upper()}: {exc!r}"
        ) from exc


def space_signature(space: spaces.Space) -> Any:
    """Shape and dtype of a space (nested for Dict); bounds may differ between objects."""
    if isinstance(space, spaces.Dict):
        return {key: space_signature(sub) for key, sub in space.spaces.items()}
    return (type(space).__name__, tuple(space.shape or ()), str(space.dtype))


def check_spaces_match(model: Any, env: VecEnv, what: str) -> None:
    """Raise :class:`ConfigError` if ``model`` cannot act in ``env`` (observation or action)."""
    if space_signature(model.observation_space) != space_signature(env.observation_space):
        raise ConfigError(
            f"observation space of {what} {model.observation_space} does not match the "
            f"evaluation env's {env.observation_space}; evaluate it on the env variant it was "
            f"trained on (same id, task and slip setting)"
        )
    if space_signature(model.action_space) != space_signature(env.action_space):
        raise ConfigError(
            f"action space of {what} {model.action_space} does not match the evaluation env's "
            f"{env.action_space} (slip setting?)"
        )
