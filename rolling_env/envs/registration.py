"""Registration of the Gymnasium ids (called once by ``import rolling_env``)."""

from __future__ import annotations

BUILTIN_OBJECTS = ("carrot", "banana", "egg")
MAX_EPISODE_STEPS = 200


def register_envs() -> None:
    """Register every ``RollingContact*`` id with string entry points (imports nothing heavy)."""
    from gymnasium.envs.registration import register, registry

    variants = {
        "RollingContact": "rolling_env.envs.rolling_contact:RollingContactEnv",
        "RollingContactGoal": "rolling_env.envs.rolling_contact_goal:RollingContactGoalEnv",
    }
    for prefix, entry_point in variants.items():
        ids = {f"{prefix}-v0": {}}
        ids.update(
            {f"{prefix}-{name.capitalize()}-v0": {"object": name} for name in BUILTIN_OBJECTS}
        )
        for env_id, kwargs in ids.items():
            if env_id in registry:
                continue
            register(
                id=env_id,
                entry_point=entry_point,
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs=kwargs,
            )
