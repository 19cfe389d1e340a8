"""RollingContactGoal: the goal-conditioned (Dict observation) twin for HER."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.envs.engine import failed_flags, never_truncated
from rolling_env.envs.single_env import RollingContactSingleEnv

FloatArray = NDArray[np.float64]


class RollingContactGoalEnv(RollingContactSingleEnv):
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
    ``+ n_s``) or 8 (``"full"``: ``+ cos psi, sin psi``); in general the task's layout
    (:mod:`rolling_env.envs.tasks`). With ``observation="goal_frame"``, ``observation`` is
    ``(12 + w,)``: the goal-frame block of :class:`~rolling_env.envs.RollingContactEnv`
    follows the features (bounds +-5 for the errors); the goals are unchanged, so
    ``compute_reward`` stays exact. HER replaces only ``desired_goal``, so a relabelled
    transition would keep the errors towards the episode's own goal:
    :meth:`relabel_observations` recomputes the block towards the new goal (what
    ``agents.her.GoalFrameHerReplayBuffer`` calls).

    ## Rewards

    ``compute_reward(achieved_goal, desired_goal, info)`` works on any leading batch shape,
    with ``info`` a dict, a list/array of dicts (as SB3's ``HerReplayBuffer`` passes) or None:

    - ``dense``: ``-d / d_max - info["action_cost"]`` (v0, ``dense_scaling="total"``) or
      the per-term forms of :class:`~rolling_env.envs.RollingContactEnv` (v1:
      ``"tolerance"``);
    - ``sparse``: ``-1`` unless every task distance term is within its tolerance, else
      ``0``;
    - plus ``success_bonus`` where every term is within tolerance, and ``precision_bonus``
      times the mean of ``1 - d_i / t_i`` there;
    - minus ``off_surface_penalty`` where ``info["left_surface"]`` or ``info["singular"]``.

    ``step`` returns exactly ``compute_reward(obs["achieved_goal"], obs["desired_goal"],
    info)``: one compiled definition (:func:`rolling_env.envs.kernels.reward`) for both.
    ``compute_terminated`` is true where the info flags a failure (left the surface,
    singular); ``compute_truncated`` is always false (the ``TimeLimit`` wrapper truncates).

    ## Arguments

    As :class:`~rolling_env.envs.RollingContactEnv`, without ``terminate_on_success``.

    ## Version History

    The same versions as :class:`~rolling_env.envs.RollingContactEnv` (its Version History
    lists what v1 changed): v1, exact rolling on the fitted 3-D surface with the v1 goals,
    tolerances and reward; v0, the paper's local-slice model, unchanged.
    """

    goal_conditioned: ClassVar[bool] = True

    def compute_reward(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
    ) -> FloatArray | float:
        """Reward for goal encodings of any leading shape (float for a single pair).

        A multi-object env (``object=[...]`` or ``"random"``) computes each pair on its
        object: ``info`` must carry ``object_index`` (a dict, or one per pair, as the step
        infos and SB3's ``HerReplayBuffer`` give), else :class:`EnvConfigurationError`.
        """
        reward: FloatArray | float = self.engine.compute_reward(achieved_goal, desired_goal, info)
        return reward

    def relabel_observations(
        self, observation: ArrayLike, desired_goal: ArrayLike, info: Any = None
    ) -> NDArray[np.float32]:
        """Stored ``observation`` values (..., 12 + w) with the goal-frame block recomputed
        towards ``desired_goal`` (..., g), as the step would observe them (float32; a copy
        unchanged without ``observation="goal_frame"``). ``info`` as
        :meth:`compute_reward` (a multi-object env needs ``object_index``). See
        :meth:`rolling_env.envs.engine.RollingContactEngine.relabel_observations`."""
        return self.engine.relabel_observations(observation, desired_goal, info)

    def compute_terminated(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
    ) -> NDArray[np.bool_] | bool:
        """True where ``info`` flags leaving the surface or the singularity."""
        failed = failed_flags(achieved_goal, desired_goal, info)
        return bool(failed) if failed.ndim == 0 else failed

    def compute_truncated(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any
    ) -> NDArray[np.bool_] | bool:
        """Always false: truncation is the ``TimeLimit`` wrapper's job."""
        out = never_truncated(achieved_goal, desired_goal, info)
        return bool(out) if out.ndim == 0 else out
