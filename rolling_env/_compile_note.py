"""One line on stderr before numba compiles the kernels of an env for the first time.

The compiled kernels are cached on disk (``cache=True``: ``__pycache__`` next to the
sources, or ``NUMBA_CACHE_DIR``), so only the first process on a machine (or after an
upgrade) compiles them, which takes several seconds (benchmarks/results/cold_start.md). So
that this wait is not a silent hang, :func:`note_compiling` prints one line when a kernel
has no cache index yet. It never raises: a numba without the (private) cache attributes
read here just gives no note.
"""

from __future__ import annotations

import os
import sys
from typing import Any

_NOTED = False
"""Whether this process has printed the note (once per process)."""


def cache_index(dispatcher: Any) -> str | None:
    """Path of the on-disk cache index of a numba dispatcher, or None if it has none."""
    try:
        index = dispatcher._cache._cache_file._index_path
    except AttributeError:  # cache=False, or another numba layout
        return None
    return str(index)


def note_compiling(*dispatchers: Any, what: str = "the compiled kernels") -> bool:
    """Print one line on stderr if any dispatcher has never been compiled on this machine.

    Checks that each dispatcher's cache index exists (an index is written with the first
    compiled signature). Prints at most once per process.

    :param dispatchers: numba dispatchers whose compilation is imminent.
    :param what: what is compiled, for the message.
    :return: whether the note was printed.
    """
    global _NOTED
    if _NOTED:
        return False
    cold = [index for d in dispatchers if (index := cache_index(d)) and not os.path.isfile(index)]
    if not cold:
        return False
    _NOTED = True
    print(
        f"rolling_env: compiling {what} for their first use on this machine (about 15 s of "
        f"one idle core, longer under load; cached in {os.path.dirname(cold[0])})",
        file=sys.stderr,
        flush=True,
    )
    return True
