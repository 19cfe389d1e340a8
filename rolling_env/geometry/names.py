"""How an ``object`` string is read: a built-in object name or a path.

A string that is exactly a built-in name (``"carrot"``, ``"banana"``, ``"egg"``, any
letter case) always means the built-in object, even when a file or folder of that name
exists in the working directory. Anything else is a path: write ``./carrot``, an absolute
path or a name with a suffix (``carrot.ply``) to load a file of that name. A
:class:`os.PathLike` (``pathlib.Path("carrot")``) is always a path.
"""

from __future__ import annotations

from typing import Any

from rolling_env.catalog import random_shape_name, random_shape_seed
from rolling_env.geometry.objects import BUILTIN_NAMES

NAMES_HELP = (
    f"a built-in object ({', '.join(BUILTIN_NAMES)}), a random shape 'random-<seed>' (seed in "
    "ASCII digits)"
)
"""What an object name may be, for messages."""


def object_name(source: Any) -> tuple[str, str | int] | None:
    """The one reading of an ``object`` string: ``("builtin", "carrot")``, ``("random", 3)``
    for ``"random-3"`` (ASCII digits), or None for a path or an array.

    Every layer (``load_points``, ``resolve_surface``, ``rolling-env fit``, the envs) reads
    names through this function, so a name works everywhere or nowhere.
    """
    name = builtin_name(source)
    if name is not None:
        return ("builtin", name)
    seed = random_shape_seed(source)
    if seed is not None:
        return ("random", seed)
    return None


def display_name(source: Any) -> str | None:
    """The canonical name of an object name (``"Carrot"`` -> ``"carrot"``, ``"random-03"`` ->
    ``"random-3"``), None for a path."""
    found = object_name(source)
    if found is None:
        return None
    kind, value = found
    return str(value) if kind == "builtin" else random_shape_name(int(value))


def builtin_name(source: Any) -> str | None:
    """The built-in object ``source`` names (lower case), or None if it is a path or array.

    :param source: an ``object`` argument: a string, a path, an array, ...
    """
    if isinstance(source, str) and source.lower() in BUILTIN_NAMES:
        return source.lower()
    return None
