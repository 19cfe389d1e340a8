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


def is_object_name(name: Any) -> bool:
    """True for a name the package resolves itself: a built-in object, ``"random"`` or
    ``"random-<seed>"``; anything else given as a string is a path."""
    if not isinstance(name, str):
        return False
    if name.lower() in BUILTIN_OBJECTS or name == RANDOM_OBJECT:
        return True
    return random_shape_seed(name) is not None
