"""Gymnasium environments of rolling contact (registered on ``import rolling_env``).

Every env is a client of one engine (:class:`~rolling_env.envs.engine.RollingContactEngine`):

- :class:`RollingContactEnv`: Box observations (``RollingContact-*-v0``);
- :class:`RollingContactGoalEnv`: Dict observations for HER (``RollingContactGoal-*-v0``);
- :class:`RollingContactVectorEnv`: native batched env as a ``gymnasium.vector.VectorEnv``;
- :class:`RollingContactSB3VecEnv`: the same batched env as a Stable-Baselines3 ``VecEnv``.

Classes are imported on first access, so importing the package stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rolling_env.envs.rolling_contact import RollingContactEnv
    from rolling_env.envs.rolling_contact_goal import RollingContactGoalEnv
    from rolling_env.envs.sb3_vec_env import RollingContactSB3VecEnv
    from rolling_env.envs.vector_env import RollingContactVectorEnv

_LAZY = {
    "RollingContactEnv": "rolling_env.envs.rolling_contact",
    "RollingContactGoalEnv": "rolling_env.envs.rolling_contact_goal",
    "RollingContactVectorEnv": "rolling_env.envs.vector_env",
    "RollingContactSB3VecEnv": "rolling_env.envs.sb3_vec_env",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rolling_env.envs' has no attribute {name!r}")


__all__ = [
    "RollingContactEnv",
    "RollingContactGoalEnv",
    "RollingContactSB3VecEnv",
    "RollingContactVectorEnv",
]
