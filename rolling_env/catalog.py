"""Names of the built-in objects: one definition for every layer.

The geometry layer builds them (:mod:`rolling_env.geometry.objects`), the envs register an
id per name (``RollingContact-Carrot-v0``, ...) and the agents evaluate on them. This module
imports nothing, so ``import rolling_env`` stays light.
"""

from __future__ import annotations

import re
from typing import Any

BUILTIN_OBJECTS: tuple[str, ...] = ("carrot", "banana", "egg")

RANDOM_OBJECT = "random"
"""``object="random"``: a bank of seeded random shapes (``random_objects`` from
``random_seed``; :mod:`rolling_env.geometry.random_shapes`)."""

# ASCII digits only: ``\d`` would also take "random-\u0663" (an Arabic-Indic 3) as shape 3
_RANDOM_SHAPE = re.compile(r"random-([0-9]+)")


def random_shape_name(seed: int) -> str:
    """The object name of random shape ``seed``: ``"random-<seed>"`` (a bank's shape names)."""
    return f"random-{int(seed)}"


def random_shape_seed(name: Any) -> int | None:
    """The seed named by ``"random-<seed>"`` (any letter case), or None for any other value.

    Like the built-in names, such a name always means the random shape; write
    ``./random-3`` for a file of that name.
    """
    if not isinstance(name, str):
        return None
    match = _RANDOM_SHAPE.fullmatch(name.lower())
    return int(match.group(1)) if match else None


SET_PREFIX = "set:"
"""The prefix of an object-set name: ``"set:<folder>[@train|@test|@all]"``
(:mod:`rolling_env.geometry.object_sets`)."""

SPLITS = ("train", "test", "all")
"""The splits an object-set name may select."""


def parse_set_name(source: Any) -> tuple[str, str] | None:
    """``(folder, split)`` of ``"set:<folder>[@train|@test|@all]"`` (split ``"all"`` when
    omitted), or None for anything else.

    :raises ValueError: a ``set:`` name with an empty folder.
    """
    if not isinstance(source, str) or not source.startswith(SET_PREFIX):
        return None
    body = source[len(SET_PREFIX) :]
    folder, at, split = body.rpartition("@")
    if not at or split not in SPLITS:  # no "@", or an "@" that belongs to the folder's path
        folder, split = body, "all"
    if not folder:
        raise ValueError(f"an object-set name is 'set:<folder>[@train|@test]', got {source!r}")
    return folder, split


def is_object_name(name: Any) -> bool:
    """True for a name the package resolves itself: a built-in object, ``"random"`` or
    ``"random-<seed>"``; anything else given as a string is a path."""
    if not isinstance(name, str):
        return False
    if name.lower() in BUILTIN_OBJECTS or name == RANDOM_OBJECT:
        return True
    return random_shape_seed(name) is not None
