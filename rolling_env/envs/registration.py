"""Registration of the Gymnasium ids (called once by ``import rolling_env``).

Every id gets a string entry point (the single env) and a string ``vector_entry_point``
(the native batched :class:`~rolling_env.envs.RollingContactVectorEnv`), so
``gymnasium.make_vec(id, num_envs=B)`` steps all B copies in one compiled call; pass
``vectorization_mode="sync"`` for a ``SyncVectorEnv`` of single envs instead.
"""

from __future__ import annotations

from typing import Any

from rolling_env.catalog import BUILTIN_OBJECTS

V1_SUCCESS_BONUS = 1.0
"""Reward added at every step within tolerance in v1 (docs/environments.md "Rewards")."""

VERSIONS: dict[str, dict[str, Any]] = {
    "v0": {"model": "paper"},
    "v1": {
        "model": "exact",
        "object_distance": "geodesic",
        "goal_tolerance": None,
        "dense_scaling": "tolerance",
        "success_bonus": V1_SUCCESS_BONUS,
    },
}
"""Keyword defaults of each id version: v0 the paper's local model and the single 1 cm
tolerance (unchanged); v1 exact rolling on the fitted 3-D surface, geodesic object distance,
the three term tolerances (``object_tolerance``, ``sphere_tolerance``, ``spin_tolerance``),
the dense reward in units of the tolerances and a success bonus (CHANGELOG.md; "Version
History" of the env classes)."""

ATLAS_VERSIONS: dict[str, dict[str, Any]] = {
    "v2": {
        "geometry": "atlas",
        "model": "exact",
        "object_distance": "geodesic",
        "goal_tolerance": None,
        "dense_scaling": "tolerance",
        "success_bonus": V1_SUCCESS_BONUS,
        "observation": "goal_frame",
        "precision_bonus": 1.0,
    },
}
"""Keyword defaults of the id versions on the whole closed surface (``geometry="atlas"``:
the atlas engine, :mod:`rolling_env.envs.atlas_engine`): v2 rolls anywhere on the object's
atlas of charts, with v1's exact model, geodesic object distance, tolerances and dense
reward, and the goal-frame observation and the precision bonus (1.0, the measured best of
docs/training.md) as defaults (CHANGELOG.md; "Version History" of the v2 env classes).
Kept apart from :data:`VERSIONS` (the tube ids) until the agents run on v2."""

ATLAS_DEFAULT_OBJECT = "egg"
"""The object of ``RollingContact-v2`` / ``RollingContactGoal-v2``: the egg, not v1's
carrot, because the carrot's fitted thin-end cap has dents that end some episodes as
singular (CHANGELOG.md)."""
ATLAS_OBJECTS = BUILTIN_OBJECTS
"""Built-in objects with a ``-v2`` id (``RollingContact-Carrot-v2``, ...): each the shipped
fit of its blended atlas (:func:`~rolling_env.envs.atlas_config.fitted_atlas`)."""

RANDOM_VERSIONS = ("v1",)
"""Versions of the ``*-Random-*`` ids: ``object="random"`` (``random_objects`` = 64 shapes
from ``random_seed`` = 0, drawn uniformly per episode; docs/environments.md)."""

MAX_EPISODE_STEPS = 200
"""Episode length of every registered id: 200 steps of 0.05 s, the paper's 10 s runs."""

_VARIANTS = {
    "RollingContact": (
        "rolling_env.envs.rolling_contact:RollingContactEnv",
        "rolling_env.envs.vector_env:RollingContactVectorEnv",
    ),
    "RollingContactGoal": (
        "rolling_env.envs.rolling_contact_goal:RollingContactGoalEnv",
        "rolling_env.envs.vector_env:goal_vector_env",
    ),
}


_ATLAS_VARIANTS = {
    "RollingContact": (
        "rolling_env.envs.atlas_env:RollingContactAtlasEnv",
        "rolling_env.envs.vector_env:RollingContactVectorEnv",
    ),
    "RollingContactGoal": (
        "rolling_env.envs.atlas_env:RollingContactAtlasGoalEnv",
        "rolling_env.envs.vector_env:goal_vector_env",
    ),
}


def _atlas_ids() -> dict[str, tuple[str, str, dict[str, Any]]]:
    """The ``-v2`` ids: id -> (entry point, vector entry point, keyword defaults)."""
    ids: dict[str, tuple[str, str, dict[str, Any]]] = {}
    for prefix, (entry_point, vector_entry_point) in _ATLAS_VARIANTS.items():
        for version, defaults in ATLAS_VERSIONS.items():
            base = {"object": ATLAS_DEFAULT_OBJECT, **defaults}
            ids[f"{prefix}-{version}"] = (entry_point, vector_entry_point, base)
            for name in ATLAS_OBJECTS:
                kwargs = {**defaults, "object": name}
                ids[f"{prefix}-{name.capitalize()}-{version}"] = (
                    entry_point, vector_entry_point, kwargs,
                )  # fmt: skip
    return ids


def _tube_ids() -> dict[str, tuple[str, str, dict[str, Any]]]:
    """The ``-v0`` / ``-v1`` ids: id -> (entry point, vector entry point, keyword defaults)."""
    ids: dict[str, tuple[str, str, dict[str, Any]]] = {}
    for prefix, (entry_point, vector_entry_point) in _VARIANTS.items():
        kwargs: dict[str, dict[str, Any]] = {}
        for version, defaults in VERSIONS.items():
            kwargs[f"{prefix}-{version}"] = dict(defaults)
            for name in BUILTIN_OBJECTS:
                kwargs[f"{prefix}-{name.capitalize()}-{version}"] = {"object": name, **defaults}
        for version in RANDOM_VERSIONS:  # a bank of random shapes, one drawn per episode
            kwargs[f"{prefix}-Random-{version}"] = {"object": "random", **VERSIONS[version]}
        ids.update({k: (entry_point, vector_entry_point, v) for k, v in kwargs.items()})
    return ids


def register_envs() -> None:
    """Register every ``RollingContact*`` id with string entry points (imports nothing heavy)."""
    from gymnasium.envs.registration import register, registry

    for env_id, (entry_point, vector_entry_point, kwargs) in {
        **_tube_ids(),
        **_atlas_ids(),
    }.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=entry_point,
                vector_entry_point=vector_entry_point,
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs=kwargs,
            )
