"""Demonstrations: the scripted reference's episodes as a Minari dataset.

Offline RL and imitation learning start from a dataset of good episodes. The scripted
controller (:mod:`agents.scripted`, held success 1.00 on every built-in object and task in
RESULTS.md) provides them: :func:`record_scripted_episodes` runs it on one env, episode ``i``
reset with seed ``seed + i`` (so any episode can be replayed from its seed and actions), and
:func:`create_dataset` writes the episodes with `Minari <https://minari.farama.org>`_ (the
``[data]`` extra: ``minari[hdf5]``), with the env's spec (``dataset.recover_environment()``
makes it again), reference scores (random actions and the scripted policy) and a dataset card
(``DATASET_CARD.md`` beside the data) that states what was recorded and how to load it.

Episodes are built as whole arrays and handed to ``minari.create_dataset_from_buffers``, which
needs no JAX (Minari's step-by-step ``DataCollector`` does). Command line::

    python train.py dataset --env-id RollingContactGoal-Carrot-v1 --episodes 100
"""

from __future__ import annotations

import argparse
import os
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from rolling_env._optional import require
from rolling_env.errors import ConfigError

from .scripted import ScriptedController

DEFAULT_ENV_ID = "RollingContactGoal-Carrot-v1"


@dataclass(frozen=True)
class RecordedEpisode:
    """One episode as arrays (``T`` steps).

    :ivar seed: the reset seed that replays it.
    :ivar observations: (T + 1, ...) per key for a Dict space, else an array.
    :ivar actions: (T, action_dim) float32, in [-1, 1].
    :ivar rewards: (T,).
    :ivar terminations: (T,) bool.
    :ivar truncations: (T,) bool.
    :ivar infos: (T + 1,) per numeric info key (the reset's info first).
    """

    seed: int
    observations: dict[str, np.ndarray] | np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray]

    @property
    def success(self) -> bool:
        """Whether the last step is within the goal tolerance (the held success)."""
        return bool(self.infos["is_success"][-1])


def _stack(items: list[Any]) -> dict[str, np.ndarray] | np.ndarray:
    if isinstance(items[0], dict):
        return {key: np.stack([item[key] for item in items]) for key in items[0]}
    return np.stack(items)


def _numeric_infos(infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """The info keys every step has, with a numeric value of one shape, stacked."""
    keys = [k for k in infos[0] if all(k in info for info in infos)]
    stacked = {}
    for key in keys:
        values = [np.asarray(info[key]) for info in infos]
        if all(v.dtype.kind in "biuf" and v.shape == values[0].shape for v in values):
            stacked[key] = np.stack(values)
    return stacked


def _engine_config(env: gym.Env) -> Any:
    """The one object's configuration of a RollingContact env.

    :raises ConfigError: not a RollingContact env, no spec, or several objects.
    """
    engine = getattr(env.unwrapped, "engine", None)
    if engine is None or env.spec is None:
        raise ConfigError(
            "demonstrations need a RollingContact env made with gymnasium.make, got "
            f"{type(env.unwrapped).__name__}"
        )
    if len(getattr(engine, "configs", (engine.config,))) != 1:
        raise ConfigError(
            "demonstrations record one object per dataset (the scripted controller plans on "
            "one surface): make the env with a single object"
        )
    return engine.config


def record_scripted_episodes(env: gym.Env, n_episodes: int, seed: int = 0) -> list[RecordedEpisode]:
    """Run the scripted controller for ``n_episodes`` episodes of ``env`` (one object).

    :param env: a RollingContact env from ``gymnasium.make`` (Box or Dict variant).
    :param n_episodes: episodes to record (>= 1).
    :param seed: episode ``i`` is reset with seed ``seed + i``.
    :raises ConfigError: not a RollingContact env, several objects, or ``n_episodes`` < 1.
    """
    if not (isinstance(n_episodes, int) and n_episodes >= 1):
        raise ConfigError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    _engine_config(env)
    controller = ScriptedController.for_vec_env(env.unwrapped)
    episodes = []
    for i in range(n_episodes):
        observation, info = env.reset(seed=seed + i)
        observations, infos = [observation], [info]
        actions, rewards, terminations, truncations = [], [], [], []
        terminated = truncated = False
        while not (terminated or truncated):
            action = controller.predict(observation)[0][0]
            observation, reward, terminated, truncated, info = env.step(action)
            observations.append(observation)
            infos.append(info)
            actions.append(action)
            rewards.append(reward)
            terminations.append(terminated)
            truncations.append(truncated)
        episodes.append(
            RecordedEpisode(
                seed=seed + i,
                observations=_stack(observations),
                actions=np.asarray(actions, dtype=np.float32),
                rewards=np.asarray(rewards, dtype=np.float64),
                terminations=np.asarray(terminations, dtype=bool),
                truncations=np.asarray(truncations, dtype=bool),
                infos=_numeric_infos(infos),
            )
        )
    return episodes


def random_action_return(env: gym.Env, n_episodes: int, seed: int) -> float:
    """Mean return of uniformly random actions (the dataset's ``ref_min_score``)."""
    env.action_space.seed(seed)
    total = 0.0
    for i in range(n_episodes):
        env.reset(seed=seed + i)
        done = False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total += float(reward)
            done = terminated or truncated
    return total / n_episodes


def default_dataset_id(env: gym.Env) -> str:
    """``rolling-env/<object>-<task>/scripted-v0``, e.g.
    ``rolling-env/carrot-contacts/scripted-v0``."""
    config = _engine_config(env)
    name = "".join(c if c.isalnum() else "-" for c in config.object_name.lower()).strip("-")
    return f"rolling-env/{name}-{config.task.name}/scripted-v0"


def create_dataset(
    env_id: str = DEFAULT_ENV_ID,
    n_episodes: int = 100,
    seed: int = 0,
    dataset_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    n_reference_episodes: int = 20,
    author: str = "rolling-env",
    author_email: str | None = None,
) -> Any:
    """Record the scripted controller on ``env_id`` and write a Minari dataset.

    :param env_id: a RollingContact id (one object).
    :param n_episodes: episodes to record.
    :param seed: first reset seed (episode ``i``: ``seed + i``).
    :param dataset_id: the Minari id; default :func:`default_dataset_id`.
    :param env_kwargs: keyword arguments of ``gymnasium.make``.
    :param n_reference_episodes: random-action episodes for ``ref_min_score`` (seeds from
        ``seed + n_episodes``, disjoint from the recorded ones).
    :param author: the dataset's author (Minari metadata).
    :param author_email: a contact for the dataset (Minari warns without one).
    :return: the ``minari.MinariDataset`` (stored under ``MINARI_DATASETS_PATH``, default
        ``~/.minari/datasets``).
    :raises MissingDependencyError: without the ``[data]`` extra.
    :raises ConfigError: see :func:`record_scripted_episodes`; a dataset of that id exists.
    """
    minari = require("minari", "writing demonstration datasets (the [data] extra)")
    from minari.data_collector import EpisodeBuffer

    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        dataset_id = dataset_id or default_dataset_id(env)
        if dataset_id in minari.list_local_datasets():
            raise ConfigError(
                f"a Minari dataset {dataset_id!r} exists already; delete it "
                f"(minari.delete_dataset({dataset_id!r})) or pass another --dataset-id"
            )
        episodes = record_scripted_episodes(env, n_episodes, seed)
        ref_min = random_action_return(env, n_reference_episodes, seed + n_episodes)
        buffers = [
            EpisodeBuffer(
                id=i,
                seed=e.seed,
                observations=e.observations,
                actions=e.actions,
                rewards=list(e.rewards),
                terminations=list(e.terminations),
                truncations=list(e.truncations),
                infos=e.infos,
            )
            for i, e in enumerate(episodes)
        ]
        returns = np.array([e.rewards.sum() for e in episodes])
        success = float(np.mean([e.success for e in episodes]))
        dataset = minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=env,
            eval_env=env.spec,
            algorithm_name="scripted reference controller (agents/scripted.py)",
            author=author,
            author_email=author_email,
            code_permalink=f"rolling-env {_version()}: agents/demonstrations.py",
            ref_min_score=ref_min,
            ref_max_score=float(returns.mean()),
            num_episodes_average_score=len(episodes),
            description=_description(env, episodes, success),
            data_format="hdf5",
        )
        _write_card(dataset, env, episodes, seed, success, ref_min)
        return dataset
    finally:
        env.close()


def _description(env: gym.Env, episodes: list[RecordedEpisode], success: float) -> str:
    config = _engine_config(env)
    return (
        f"The scripted reference controller of rolling-env on {_spec(env).id} "
        f"(object {config.object_name!r}, task {config.task.name!r}): {len(episodes)} episodes, "
        f"held success {success:.2f}."
    )


def card_text(
    dataset_id: str,
    env: gym.Env,
    episodes: list[RecordedEpisode],
    seed: int,
    success: float,
    ref_min: float,
) -> str:
    """The dataset card: what was recorded, with which env and policy, and how to load it."""
    config, spec = _engine_config(env), _spec(env)
    returns = np.array([e.rewards.sum() for e in episodes])
    lengths = np.array([e.actions.shape[0] for e in episodes])
    kwargs = dict(spec.kwargs)
    return textwrap.dedent(
        f"""\
        # Dataset card: {dataset_id}

        Demonstrations of the scripted reference controller of rolling-env
        (`agents/scripted.py`: a two-roll planner on the object plus a goal-frame spin law)
        on `{spec.id}` with `gymnasium.make` keyword arguments `{kwargs}`.

        | | |
        |---|---|
        | object | {config.object_name} |
        | task | {config.task.name} |
        | rolling model | {config.model} |
        | sphere radius | {config.sphere_radius} m |
        | episodes | {len(episodes)} (reset seeds {seed}..{seed + len(episodes) - 1}) |
        | steps | {int(lengths.sum())} (episode length {lengths.min()}-{lengths.max()}) |
        | held success | {success:.2f} (last step within the goal tolerance) |
        | return | {returns.mean():.2f} +- {returns.std():.2f} (ref_max_score) |
        | random actions' return | {ref_min:.2f} (ref_min_score) |
        | observation space | {env.observation_space} |
        | action space | {env.action_space} (angular velocity / max_angular_speed) |

        Episode `i` was reset with seed `{seed} + i`: `env.reset(seed=...)` and its recorded
        actions replay it exactly on the same machine (floats to ~1e-9 across CPUs). The
        infos hold the env's numeric diagnostics per step (the reset's first).

        ## Load

        ```python
        import minari

        dataset = minari.load_dataset("{dataset_id}")
        env = dataset.recover_environment()  # the recorded env id and arguments
        for episode in dataset.iterate_episodes():
            episode.observations, episode.actions, episode.rewards
        ```

        Made with `python train.py dataset --env-id {spec.id} --episodes {len(episodes)}
        --seed {seed}` (rolling-env {_version()}); the env id's version promises the same
        episodes for the same seeds and actions.
        """
    )


def _spec(env: gym.Env) -> EnvSpec:
    _engine_config(env)  # raises without a spec
    assert env.spec is not None
    return env.spec


def _version() -> str:
    from rolling_env import __version__

    return __version__


def _write_card(
    dataset: Any,
    env: gym.Env,
    episodes: list[RecordedEpisode],
    seed: int,
    success: float,
    ref_min: float,
) -> Path:
    folder = Path(dataset.spec.data_path).parent
    path = folder / "DATASET_CARD.md"
    path.write_text(
        card_text(dataset.spec.dataset_id, env, episodes, seed, success, ref_min),
        encoding="utf-8",
    )
    return path


def main(argv: Sequence[str] | None = None, prog: str = "train.py dataset") -> int:
    """``dataset``: record the scripted controller as a Minari dataset; returns the status."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Record the scripted reference controller's episodes as a Minari dataset "
        "(needs the [data] extra).",
    )
    parser.add_argument("--env-id", default=DEFAULT_ENV_ID, help=f"default {DEFAULT_ENV_ID}")
    parser.add_argument("--episodes", type=int, default=100, help="episodes to record")
    parser.add_argument("--seed", type=int, default=0, help="first reset seed")
    parser.add_argument(
        "--dataset-id", default=None, help="default rolling-env/<object>-<task>/scripted-v0"
    )
    parser.add_argument("--author", default="rolling-env", help="the dataset's author")
    parser.add_argument("--author-email", default=None, help="a contact for the dataset")
    parser.add_argument(
        "--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
        help="a gymnasium.make keyword argument (YAML value), e.g. task=contacts",
    )  # fmt: skip
    args = parser.parse_args(argv)
    import yaml

    env_kwargs: dict[str, Any] = {}
    for item in args.env_kwarg:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--env-kwarg takes KEY=VALUE, got {item!r}")
        env_kwargs[key] = yaml.safe_load(value)
    dataset = create_dataset(
        args.env_id,
        args.episodes,
        args.seed,
        args.dataset_id,
        env_kwargs=env_kwargs,
        author=args.author,
        author_email=args.author_email,
    )
    folder = Path(dataset.spec.data_path).parent
    print(
        f"wrote Minari dataset {dataset.spec.dataset_id!r}: {dataset.total_episodes} episodes, "
        f"{dataset.total_steps} steps -> {folder}{os.sep}\n"
        f"card: {folder / 'DATASET_CARD.md'}\n"
        f"load: minari.load_dataset({dataset.spec.dataset_id!r})"
    )
    return 0
