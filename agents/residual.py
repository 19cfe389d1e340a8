"""Residual RL: the scripted reference action plus a learned correction.

:class:`ResidualVecEnv` wraps a VecEnv of RollingContact envs. At every step it asks the
scripted model-based controller (:class:`agents.scripted.ScriptedController`, which reads the
true state and goal of each sub-env) for its action ``a_ref`` in [-1, 1] and executes

    a = clip(a_ref + scale * c, -1, 1)

where ``c`` in [-1, 1] is the action the learner chose (the correction). The learner's
observation, reward and episode ends are the env's own; only the executed action changes,
so a zero correction is the scripted reference exactly (``a_ref`` is already in [-1, 1]).
``scale`` (> 0) bounds the correction in units of the action range: small values keep
early exploration near the reference.

Select it in a configuration with ``env.residual: true`` (scale 1) or ``env.residual:
{scale: 0.3}``; every env built from that configuration (training, periodic and final
evaluation, videos) is wrapped, so the learned part is always evaluated with its reference.
Residual runs are their own configurations (``configs/ppo_contacts_residual.yaml``),
reported as their own rows, never mixed with pure RL. Not with HER: a relabelled goal would
change the reference action of a stored transition (:func:`agents.config.parse_config`
refuses the combination).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from rolling_env.errors import ConfigError

from .scripted import ControllerGains, ScriptedController


class ResidualVecEnv(VecEnvWrapper):
    """Execute the scripted reference action plus ``scale`` times the given action.

    :param venv: a VecEnv of RollingContact envs (native batched or DummyVecEnv; not
        normalised: the controller reads the true state, the actions pass through).
    :param scale: the correction's range, a fraction of the action range (> 0, finite).
    :param gains: tuning of the scripted controller (its defaults if None).
    :raises ConfigError: a bad scale, or an env the scripted controller cannot read.
    """

    is_residual = True
    """Marks the wrapper (:meth:`ScriptedController.for_vec_env` refuses to sit on top)."""

    def __init__(
        self, venv: VecEnv, scale: float = 1.0, gains: ControllerGains | None = None
    ) -> None:
        if (
            isinstance(scale, bool)
            or not isinstance(scale, int | float)
            or not (np.isfinite(scale) and scale > 0)
        ):
            raise ConfigError(f"the residual scale must be a finite number > 0, got {scale!r}")
        super().__init__(venv)
        self.scale = float(scale)
        self.controller = ScriptedController.for_vec_env(venv, gains)
        shape = (venv.num_envs, *(venv.action_space.shape or ()))
        self.reference_actions = np.zeros(shape, dtype=np.float32)
        """The scripted actions of the last step (n_envs, action_dim)."""
        self.executed_actions = np.zeros(shape, dtype=np.float32)
        """The actions the env executed at the last step (n_envs, action_dim)."""

    def reset(self) -> VecEnvObs:
        """Reset the wrapped env (the reference is computed at each step)."""
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        """Add ``scale`` times the correction to the reference of the current states."""
        correction = np.asarray(actions, dtype=np.float32)
        if correction.shape != self.reference_actions.shape:
            raise ConfigError(
                f"residual corrections must have shape {self.reference_actions.shape}, got "
                f"{correction.shape}"
            )
        reference, _ = self.controller.predict(None)
        self.reference_actions = reference
        executed = np.clip(reference + np.float32(self.scale) * correction, -1.0, 1.0)
        self.executed_actions = executed.astype(np.float32)
        self.venv.step_async(self.executed_actions)

    def step_wait(self) -> VecEnvStepReturn:
        """The wrapped env's step results, unchanged."""
        return self.venv.step_wait()


def wrap_residual(venv: VecEnv, scale: float | None) -> VecEnv:
    """``venv`` in a :class:`ResidualVecEnv` of ``scale``, or unchanged for None."""
    return venv if scale is None else ResidualVecEnv(venv, scale)


def is_residual_env(venv: Any) -> bool:
    """Whether ``venv`` or a VecEnv it wraps is a :class:`ResidualVecEnv`."""
    while venv is not None:
        if getattr(type(venv), "is_residual", False):
            return True
        venv = getattr(venv, "venv", None)
    return False
