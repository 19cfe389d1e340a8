"""How an ``object`` string is read: a built-in object name or a path.

A string that is exactly a built-in name (``"carrot"``, ``"banana"``, ``"egg"``, any
letter case) always means the built-in object, even when a file or folder of that name
exists in the working directory. Anything else is a path: write ``./carrot``, an absolute
path or a name with a suffix (``carrot.ply``) to load a file of that name. A
:class:`os.PathLike` (``pathlib.Path("carrot")``) is always a path.
"""

from __future__ import annotations

from typing import Any

from rolling_env.geometry.objects import BUILTIN_NAMES


def builtin_name(source: Any) -> str | None:
    """The built-in object ``source`` names (lower case), or None if it is a path or array.

    :param source: an ``object`` argument: a string, a path, an array, ...
    """
    if isinstance(source, str) and source.lower() in BUILTIN_NAMES:
        return source.lower()
    return None
