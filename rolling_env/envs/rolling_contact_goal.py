"""RollingContactGoal: the goal-conditioned (Dict observation) twin for HER."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from rolling_env.envs import _kernels, core
from rolling_env.envs.base import RollingContactBase
from rolling_env.envs.core import RollingContactConfig
from rolling_env.errors import EnvConfigurationError

FloatArray = NDArray[np.float64]


def _info_field(info: Any, key: str, shape: tuple[int, ...]) -> FloatArray:
    """``info[key]`` as a float array of ``shape``.

    ``info`` may be None, one dict (values scalars, or arrays broadcastable to ``shape``, as
    the batched envs keep them) or a sequence/array of dicts (as SB3's HerReplayBuffer
    passes).
    """
    if info is None:
        return np.zeros(shape)
    if isinstance(info, dict):
        return np.broadcast_to(np.asarray(info.get(key, 0.0), dtype=np.float64), shape)
    items = np.asarray(info, dtype=object)
    values = np.array(
        [float(item.get(key, 0.0)) if isinstance(item, dict) else 0.0 for item in items.ravel()]
    ).reshape(items.shape)
    return np.broadcast_to(values, shape)


def goal_distances(
    config: RollingContactConfig, achieved_goal: ArrayLike, desired_goal: ArrayLike
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Task distance (metres) and success of goal encodings of any broadcastable shape.

    Runs the compiled per-row kernel, so a batch reproduces single calls bit for bit;
    :meth:`GoalSpace.distances` is the numpy reference (and the fallback without numba).
    """
    goals = config.goals
    a = np.asarray(achieved_goal, dtype=np.float64)
    d = np.asarray(desired_goal, dtype=np.float64)
    if a.ndim == 0 or d.ndim == 0 or a.shape[-1] != goals.goal_dim or d.shape[-1] != goals.goal_dim:
        raise EnvConfigurationError(
            f"goals must have last dimension {goals.goal_dim} for task {goals.task.name!r}, "
            f"got shapes {a.shape} and {d.shape}"
        )
    if not (np.isfinite(a).all() and np.isfinite(d).all()):
        raise EnvConfigurationError("achieved_goal and desired_goal must be finite")
    if _kernels.numba is None:  # pragma: no cover - numba comes with the kinematics
        total, d_obj, d_sph, spin = goals.distances(a, d)
        return total, goals.success(d_obj, d_sph, spin)
    shape = np.broadcast_shapes(a.shape[:-1], d.shape[:-1])
    full = (*shape, goals.goal_dim)
    a2 = np.ascontiguousarray(np.broadcast_to(a, full).reshape(-1, goals.goal_dim))
    d2 = np.ascontiguousarray(np.broadcast_to(d, full).reshape(-1, goals.goal_dim))
    out = np.empty((a2.shape[0], 5))
    metric = config.metric
    _kernels.goal_distances(a2, d2, metric.arc_length, metric.perimeter, config.kernel_consts, out)
    return out[:, 0].reshape(shape), (out[:, 4] > 0.0).reshape(shape)


def _single_pair_reward(
    config: RollingContactConfig, achieved_goal: Any, desired_goal: Any, info: Any
) -> float | None:
    """Fast path of :func:`goal_reward` for one pair of goals and a dict info.

    The same compiled distance kernel and the same float operations as the batched path,
    so the result is bit for bit the batch's; None if the inputs are not a single pair.
    """
    g = config.goals.goal_dim
    if not (
        type(achieved_goal) is np.ndarray
        and type(desired_goal) is np.ndarray
        and achieved_goal.shape == (g,)
        and desired_goal.shape == (g,)
        and (info is None or type(info) is dict)
        and _kernels.numba is not None
    ):
        return None
    pair = np.empty((2, g))
    pair[0] = achieved_goal
    pair[1] = desired_goal
    # A NaN or inf makes the sum non-finite (so may an overflow: the general path then
    # checks properly); cheaper than np.isfinite for a dozen values.
    if not math.isfinite(sum(pair.ravel().tolist())):
        return None  # the general path reports it
    out = np.empty((1, 5))
    metric = config.metric
    _kernels.goal_distances(
        pair[:1], pair[1:], metric.arc_length, metric.perimeter, config.kernel_consts, out
    )
    info = {} if info is None else info
    if config.reward_type == "dense":
        reward = -out.item(0) / config.distance_scale - float(info.get("action_cost", 0.0))
    else:
        reward = 0.0 if out.item(4) > 0.0 else -1.0
    failed = max(float(info.get("left_surface", 0.0)), float(info.get("singular", 0.0)))
    return reward - config.off_surface_penalty * failed


def goal_reward(
    config: RollingContactConfig, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
) -> FloatArray:
    """Reward of goal encodings of any leading shape (see :class:`RollingContactGoalEnv`)."""
    single = _single_pair_reward(config, achieved_goal, desired_goal, info)
    if single is not None:
        return np.asarray(single)
    return _batch_reward(config, achieved_goal, desired_goal, info)


def _batch_reward(
    config: RollingContactConfig, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
) -> FloatArray:
    """The general path of :func:`goal_reward` (any shapes, any info; checks the input)."""
    total, success = goal_distances(config, achieved_goal, desired_goal)
    shape = total.shape
    if config.reward_type == "dense":
        reward = -total / config.distance_scale - _info_field(info, "action_cost", shape)
    else:
        reward = np.where(success, 0.0, -1.0)
    failed = np.maximum(
        _info_field(info, "left_surface", shape), _info_field(info, "singular", shape)
    )
    return reward - config.off_surface_penalty * failed


class RollingContactGoalEnv(RollingContactBase):
    """
    ## Description

    The goal-conditioned variant of :class:`~rolling_env.envs.RollingContactEnv` in the
    Gymnasium-Robotics ``GoalEnv`` layout, for Hindsight Experience Replay: the same
    dynamics, actions, arguments, starts, goals and episode ends (except that reaching the
    goal never ends the episode, the HER convention).

    ## Observation Space

    ``Dict`` of float32 boxes in [-1, 1]:

    | Key             | Shape          | Content                                          |
    |-----------------|----------------|--------------------------------------------------|
    | ``observation`` | ``(12,)``      | configuration and geometry features 0-11 of       |
    |                 |                | :class:`~rolling_env.envs.RollingContactEnv`      |
    | ``achieved_goal``| ``(goal_dim,)``| goal encoding of the current configuration       |
    | ``desired_goal``| ``(goal_dim,)``| goal encoding of the target                      |

    ``goal_dim`` is 3 (``task="object"``: ``cos u_g, sin u_g, v_n``), 6 (``"contacts"``:
    ``+ n_s``) or 8 (``"full"``: ``+ cos psi, sin psi``).

    ## Rewards

    ``compute_reward(achieved_goal, desired_goal, info)`` works on any leading batch shape,
    with ``info`` a dict, a list/array of dicts (as SB3's ``HerReplayBuffer`` passes) or None:

    - ``dense``: ``-d / d_max - info["action_cost"]``;
    - ``sparse``: ``-1`` unless every task distance term is within ``goal_tolerance``, else
      ``0``;
    - minus ``off_surface_penalty`` where ``info["left_surface"]`` or ``info["singular"]``.

    ``step`` returns exactly ``compute_reward(obs["achieved_goal"], obs["desired_goal"],
    info)``. ``compute_terminated`` is true where the info flags a failure (left the surface,
    singular); ``compute_truncated`` is always false (the ``TimeLimit`` wrapper truncates).

    ## Arguments

    As :class:`~rolling_env.envs.RollingContactEnv`, without ``terminate_on_success``.
    """

    _goal_conditioned = True

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        cfg = self.config
        goal_box = spaces.Box(-1.0, 1.0, shape=(cfg.task.goal_dim,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, shape=(core.N_FEATURES,), dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )
        self._reward_consts = (
            cfg.reward_type == "dense",
            cfg.distance_scale,
            cfg.off_surface_penalty,
        )

    def _make_views(self) -> None:
        super()._make_views()
        cfg = self.config
        task = cfg.task
        g = task.goal_dim
        n = core.N_FEATURES
        # the achieved goal is made of features: cos/sin u_g, v_n (+ n_s) (+ cos/sin psi)
        achieved = [0, 1, 2]
        if task.uses_sphere:
            achieved += [3, 4, 5]
        if task.uses_spin:
            achieved += [6, 7]
        # one gather from the kernel row: [features | achieved goal | desired goal]
        self._row_view = self._row[0]
        self._gather_index = np.array([*range(n), *achieved, *range(n, n + g)])
        self._goal_split = (n, n + g)
        # goal distance and success of the float32 observation, written by the kernel
        first = self._extras + _kernels.X_GOAL_DISTANCE
        self._goal_view = self._row[0, first : first + 2]
        self._pending: dict[str, np.ndarray] | None = None

    def _update(self, cost: float, singular: bool, left: bool) -> dict[str, Any]:
        # The row changes: the observation of the previous update is stale.
        self._pending = None
        return RollingContactBase._update(self, cost, singular, left)

    def _build_observation(self) -> dict[str, np.ndarray]:
        """The observation of the current row.

        One float32 gather, so the three arrays are fresh (later steps never overwrite
        them) and do not overlap.
        """
        values = self._row_view[self._gather_index].astype(np.float32)
        i, j = self._goal_split
        return {
            "observation": values[:i],
            "achieved_goal": values[i:j],
            "desired_goal": values[j:],
        }

    def _observation(self) -> dict[str, np.ndarray]:
        obs = self._pending
        if obs is None:
            obs = self._build_observation()
        self._pending = None  # hand each observation out once
        return obs

    def _reward(self, info: dict[str, Any]) -> float:
        # compute_reward on the float32 goals the agent sees is the definition, so that
        # relabelled HER rewards match step rewards exactly. The observation kernel has
        # evaluated it already (the goal distance of the float32-rounded encodings, by the
        # code goal_distances runs); this is its single-pair arithmetic on that result.
        obs = self._pending
        if obs is None:
            obs = self._pending = self._build_observation()
        if self._kernel_args is None:  # surfaces without coefficient tables: numpy path
            return float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        distance, success = self._goal_view.tolist()
        dense, scale, penalty = self._reward_consts
        if dense:
            reward = -distance / scale - info["action_cost"]
        else:
            reward = 0.0 if success > 0.0 else -1.0
        if info["left_surface"] or info["singular"]:
            reward -= penalty  # penalty * 1.0; the batch's penalty * 0.0 is a no-op
        if not math.isfinite(reward):  # pragma: no cover - observations are finite
            return float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        return reward

    # ------------------------------------------------------------------ GoalEnv API
    def compute_reward(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
    ) -> FloatArray | float:
        """Reward for goal encodings of any leading shape (float for a single pair)."""
        single = _single_pair_reward(self.config, achieved_goal, desired_goal, info)
        if single is not None:
            return single
        reward = _batch_reward(self.config, achieved_goal, desired_goal, info)
        return float(reward) if reward.ndim == 0 else reward

    def compute_terminated(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
    ) -> NDArray[np.bool_] | bool:
        """True where ``info`` flags leaving the surface or the singularity."""
        shape = np.broadcast_shapes(np.shape(achieved_goal)[:-1], np.shape(desired_goal)[:-1])
        failed = (_info_field(info, "left_surface", shape) > 0) | (
            _info_field(info, "singular", shape) > 0
        )
        return bool(failed) if failed.ndim == 0 else failed

    def compute_truncated(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
    ) -> NDArray[np.bool_] | bool:
        """Always false: truncation is the ``TimeLimit`` wrapper's job."""
        shape = np.broadcast_shapes(np.shape(achieved_goal)[:-1], np.shape(desired_goal)[:-1])
        out = np.zeros(shape, dtype=bool)
        return bool(out) if out.ndim == 0 else out
