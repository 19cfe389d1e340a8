"""What every rolling-contact engine shares: autoreset, seeding, episode settings, factories.

An engine holds B episodes in arrays and steps them in compiled kernels; the single env, the
Gymnasium ``VectorEnv`` and the SB3 ``VecEnv`` are thin views over its public interface:

- :meth:`set_actions`, ``advance()`` (one step, no autoreset) and :meth:`step`
  (here: ``advance`` then autoreset in either Gymnasium 1.x convention);
- ``reset(rows, rng=, options=)``, :meth:`seed`, :meth:`seed_rows` (here);
- ``observations(rows)``, ``observation(row)``, ``infos(rows)``, ``info(row)``,
  :meth:`info_dicts`, ``state(row)``, ``states(rows)``, ``compute_reward``;
- the attributes ``num_envs``, ``config``, ``configs``, ``object_configs``, ``extras``
  (the ``kernels.X_*`` rows), ``single_action_space``, ``single_observation_space``,
  ``final_rows`` / ``final_observations`` / ``final_infos`` (``SAME_STEP``).

Two engines implement it: :class:`~rolling_env.envs.engine.RollingContactEngine` (the
paper's tube chart: v0, v1) and :class:`~rolling_env.envs.atlas_engine.AtlasEngine` (the
whole closed surface as an atlas of charts: v2, ``geometry="atlas"``). :func:`engine_type`
picks one from the env keyword arguments, :func:`single_engine` and :func:`batched_engine`
build it for the adapters.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from rolling_env.envs import kernels
from rolling_env.envs.arguments import check_box_only
from rolling_env.errors import EnvConfigurationError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Rows = NDArray[np.intp]


def row_dicts(columns: dict[str, Any]) -> list[dict[str, Any]]:
    """Per-row dicts of a dict of (n, ...) arrays (numpy scalars / row views)."""
    n = len(next(iter(columns.values()))) if columns else 0
    return [{key: values[k] for key, values in columns.items()} for k in range(n)]


def coerce_actions(action: Any, shape: tuple[int, ...], name: str = "action") -> NDArray[Any]:
    """``action`` as a real array of ``shape``, or :class:`EnvConfigurationError`.

    Non-finite values are reported by the engine's action kernel (which also clips).
    """
    array = np.asarray(action)
    if array.dtype.kind not in "fiu":
        raise EnvConfigurationError(
            f"{name} must be a real (float or int) array of shape {shape} in [-1, 1], got "
            f"dtype {array.dtype} ({action!r})"
        )
    if array.shape != shape:
        raise EnvConfigurationError(
            f"{name} must have shape {shape} (values in [-1, 1]), got shape {array.shape}"
        )
    return array


class EngineBase:
    """The shared part of the engines (module docstring). A subclass sets, in its
    constructor, ``num_envs``, ``goal_conditioned``, ``autoreset_mode``, ``extras``,
    ``rng``, ``row_rngs``, ``_pool``, ``_row_noise``, ``_autoreset_rows``,
    ``_max_episode_steps``, ``_terminate_on_success`` and the ``final_*`` attributes, and
    implements ``advance``, ``reset``, ``observations``, ``infos`` and ``_update_consts``
    (rebuilding whatever the episode settings enter)."""

    num_envs: int
    goal_conditioned: bool
    autoreset_mode: AutoresetMode | None
    extras: FloatArray
    rng: np.random.Generator
    row_rngs: list[np.random.Generator] | None
    _pool: Any
    _row_noise: list[np.random.Generator] | None
    _autoreset_rows: Rows
    _max_episode_steps: int | None
    _terminate_on_success: bool
    final_rows: Rows
    final_observations: Any
    final_infos: dict[str, Any] | None
    _actions: FloatArray
    _prepare_one: Callable[[Any], int]
    _prepare_batch: Callable[[Any], int]

    def _init_episodes(
        self,
        num_envs: int,
        goal_conditioned: bool,
        autoreset_mode: AutoresetMode | None,
        max_episode_steps: int | None,
        terminate_on_success: bool,
        seed: int | None,
    ) -> None:
        """Check and store the episode settings every engine takes, and start the samplers
        and the autoreset bookkeeping empty."""
        check_box_only({"terminate_on_success": terminate_on_success}, goal_conditioned)
        if autoreset_mode not in (None, AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise EnvConfigurationError(
                "autoreset_mode must be AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP or "
                f"None, got {autoreset_mode!r}"
            )
        self.num_envs = int(num_envs)
        self.goal_conditioned = bool(goal_conditioned)
        self.autoreset_mode = autoreset_mode
        self._max_episode_steps = max_episode_steps
        self._terminate_on_success = bool(terminate_on_success)
        self.rng = np.random.default_rng(seed)
        self.row_rngs = None
        self._row_noise = None
        self._pool = None
        self._autoreset_rows = np.zeros(0, dtype=np.intp)
        self.final_rows = np.zeros(0, dtype=np.intp)
        self.final_observations = None
        self.final_infos = None

    def advance(self) -> None:  # pragma: no cover - every engine implements it
        raise NotImplementedError

    def reset(
        self,
        rows: Rows | None = None,
        *,
        rng: np.random.Generator | None = None,
        options: dict[str, Any] | None = None,
    ) -> None:  # pragma: no cover - every engine implements it
        raise NotImplementedError

    def observations(self, rows: Any = slice(None)) -> Any:  # pragma: no cover
        raise NotImplementedError

    def infos(self, rows: Any = slice(None)) -> dict[str, Any]:  # pragma: no cover
        raise NotImplementedError

    def _update_consts(self) -> None:  # pragma: no cover
        raise NotImplementedError

    # ------------------------------------------------------------------ step
    def set_actions(self, actions: Any, name: str = "actions") -> None:
        """Check ``actions`` (B, A) (or (A,) for B = 1 when ``name == "action"``), clip and
        scale them (:func:`.kernels.prepare_actions`); :class:`EnvConfigurationError` names
        a bad shape, dtype or value."""
        single = name == "action"
        shape = self._actions.shape[1:] if single else self._actions.shape
        if not (
            type(actions) is np.ndarray and actions.shape == shape and actions.dtype.kind == "f"
        ):
            actions = coerce_actions(actions, shape, name)
        bad = (self._prepare_one if single else self._prepare_batch)(actions)
        if bad >= 0:
            values = np.asarray(actions, dtype=np.float64).reshape(self._actions.shape)[bad]
            raise EnvConfigurationError(
                f"{name} must be finite, values in [-1, 1], got {values.tolist()!r}"
            )
        self._after_actions()

    def _after_actions(self) -> None:
        """What an engine does with the prepared actions before a step (nothing here)."""

    def step(self) -> tuple[FloatArray, BoolArray, BoolArray]:
        """Step every row with the actions of ``set_actions``, then autoreset.

        :return: copies of (reward, terminated, truncated), each (B,); with ``SAME_STEP``
            the finished rows' last observation and info are in :attr:`final_observations`
            / :attr:`final_infos` (rows :attr:`final_rows`) and the rows are reset.
        """
        self.advance()
        mode = self.autoreset_mode
        if mode is AutoresetMode.NEXT_STEP and self._autoreset_rows.size:
            self.reset(self._autoreset_rows)  # were stepped with the others, result discarded
        reward = self.extras[kernels.X_REWARD].copy()
        terminated = self.extras[kernels.X_TERMINATED] > 0.0
        truncated = self.extras[kernels.X_TRUNCATED] > 0.0
        if mode is AutoresetMode.NEXT_STEP:
            self._autoreset_rows = np.flatnonzero(terminated | truncated)
        elif mode is AutoresetMode.SAME_STEP:
            done = np.flatnonzero(terminated | truncated)
            self.final_rows = done
            if done.size:
                self.final_observations = self.observations(done)
                self.final_infos = self.infos(done)
                self.reset(done)
        return reward, terminated, truncated

    def info_dicts(self, rows: Any = slice(None)) -> list[dict[str, Any]]:
        """Per-row info dicts of ``rows`` (numpy scalars: np.bool_, np.float64)."""
        return row_dicts(self.infos(rows))

    # ------------------------------------------------------------------ seeding
    def seed(self, seed: int | None) -> None:
        """Reseed the ahead-sampled pool (rows no longer keep generators of their own)."""
        self.rng = np.random.default_rng(seed)
        self.row_rngs = None
        self._pool = None
        self._row_noise = None

    def seed_rows(self, seeds: list[int | None]) -> None:
        """Give every row a generator of its own, seeded like a single env's ``reset(seed)``:
        from now on row ``i`` samples its episodes one at a time from ``seeds[i]``."""
        if len(seeds) != self.num_envs:
            raise EnvConfigurationError(
                f"seed must be an int, None or a list of {self.num_envs} seeds, got "
                f"{len(seeds)} seeds"
            )
        self.row_rngs = [np.random.default_rng(s) for s in seeds]
        self._pool = None
        self._row_noise = list(self.row_rngs)

    # ------------------------------------------------------------------ settings
    @property
    def max_episode_steps(self) -> int | None:
        """Truncation length (None: never truncates)."""
        return self._max_episode_steps

    @max_episode_steps.setter
    def max_episode_steps(self, value: int | None) -> None:
        from rolling_env import checks

        if value is not None:
            value = checks.integer(
                value, "max_episode_steps", "an integer >= 1", EnvConfigurationError, low=1
            )
        self._max_episode_steps = value
        self._update_consts()

    @property
    def terminate_on_success(self) -> bool:
        """Box variant: the episode ends when the goal is reached."""
        return self._terminate_on_success

    @terminate_on_success.setter
    def terminate_on_success(self, value: bool) -> None:
        from rolling_env import checks

        value = checks.boolean(value, "terminate_on_success", EnvConfigurationError)
        check_box_only({"terminate_on_success": value}, self.goal_conditioned)
        self._terminate_on_success = value
        self._update_consts()

    # ------------------------------------------------------------------ construction
    @classmethod
    def make_configs(cls, **env_kwargs: Any) -> Sequence[Any]:  # pragma: no cover
        """The validated configurations of the env keyword arguments (one per object)."""
        raise NotImplementedError

    @classmethod
    def batched(
        cls,
        num_envs: Any,
        *,
        goal_conditioned: Any,
        autoreset_mode: Any,
        max_episode_steps: Any,
        seed: int | None,
        **env_kwargs: Any,
    ) -> Any:
        """An engine for a vector adapter, from its (unchecked) arguments and the env's
        keyword arguments; every error names the argument."""
        from rolling_env import checks

        err = EnvConfigurationError
        num_envs = checks.integer(num_envs, "num_envs", "an integer >= 1", err, low=1)
        max_episode_steps = checks.integer(
            max_episode_steps, "max_episode_steps", "an integer >= 1", err, low=1
        )
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise err(
                "autoreset_mode must be AutoresetMode.NEXT_STEP or SAME_STEP, got "
                f"{autoreset_mode!r}"
            ) from None
        configs = cls.make_configs(**env_kwargs)
        return cls(  # type: ignore[call-arg]  # every engine takes these arguments
            configs,
            num_envs,
            goal_conditioned=checks.boolean(goal_conditioned, "goal_conditioned", err),
            autoreset_mode=mode,
            max_episode_steps=max_episode_steps,
            terminate_on_success=configs[0].terminate_on_success,
            seed=seed,
        )


def engine_type(env_kwargs: dict[str, Any]) -> type[EngineBase]:
    """The engine class of env keyword arguments: the atlas engine for
    ``geometry="atlas"`` (the v2 ids), else the tube engine."""
    if env_kwargs.get("geometry", "tube") == "atlas":
        from rolling_env.envs.atlas_engine import AtlasEngine

        return AtlasEngine
    from rolling_env.envs.engine import RollingContactEngine

    return RollingContactEngine


def single_engine(env_kwargs: dict[str, Any], goal_conditioned: bool) -> Any:
    """A B = 1 engine for a single env (no autoreset, no truncation: the env's user resets
    and ``TimeLimit`` truncates)."""
    klass = engine_type(env_kwargs)
    configs = klass.make_configs(**env_kwargs)
    return klass(  # type: ignore[call-arg]
        configs,
        1,
        goal_conditioned=goal_conditioned,
        terminate_on_success=configs[0].terminate_on_success,
    )


def batched_engine(num_envs: Any, **kwargs: Any) -> Any:
    """:meth:`EngineBase.batched` of the engine class of the env keyword arguments."""
    return engine_type(kwargs).batched(num_envs, **kwargs)
