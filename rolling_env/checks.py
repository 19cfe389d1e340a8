"""Number validators shared by every layer (one definition; each layer passes its error type).

Every message reads ``"<name> must be <requirement>, got <value>"`` with numpy scalars
printed as plain numbers (``5.0``, not ``np.float64(5.0)``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rolling_env.errors import RollingEnvError


def plain(value: Any) -> str:
    """``repr`` of ``value`` with numpy scalars shown as Python numbers."""
    if isinstance(value, np.generic):
        return repr(value.item())
    return repr(value)


def finite_number(
    value: Any,
    name: str,
    requirement: str,
    error: type[RollingEnvError],
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> float:
    """``value`` as a finite float within the bounds, or ``error`` naming it.

    :param requirement: what the message says ``name`` must be (e.g. ``"a finite number > 0
        (metres)"``).
    """
    if isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be {requirement}, got {plain(value)}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be {requirement}, got {plain(value)}") from None
    above = x >= low if low_inclusive else x > low
    below = x <= high if high_inclusive else x < high
    if not (math.isfinite(x) and above and below):
        raise error(f"{name} must be {requirement}, got {plain(value)}")
    return x


def positive_number(value: Any, name: str, requirement: str, error: type[RollingEnvError]) -> float:
    """A finite float > 0 (see :func:`finite_number`)."""
    return finite_number(value, name, requirement, error, low=0.0, low_inclusive=False)


def integer(
    value: Any,
    name: str,
    requirement: str,
    error: type[RollingEnvError],
    *,
    low: int,
    high: int | None = None,
) -> int:
    """``value`` as an int in ``[low, high]`` (bools rejected), or ``error`` naming it."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be {requirement}, got {plain(value)}")
    if value < low or (high is not None and value > high):
        raise error(f"{name} must be {requirement}, got {plain(value)}")
    return int(value)


def boolean(value: Any, name: str, error: type[RollingEnvError]) -> bool:
    """``value`` as a bool (Python or numpy bool only), or ``error`` naming it."""
    if not isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be True or False, got {plain(value)}")
    return bool(value)
