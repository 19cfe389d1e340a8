"""Learning-rate (and clip-range) schedules written as Zoo strings.

SB3 calls a schedule with ``progress_remaining``, which goes from 1 at the start of training
to 0 at the end. The schedules returned here are SB3's own picklable classes, so a saved model
loads without this package.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.utils import LinearSchedule

from rolling_env.errors import ConfigError

SCHEDULE_PREFIXES = ("lin_", "const_")


def parse_schedule(value: Any, where: str = "learning_rate") -> float | LinearSchedule:
    """Turn a config value into a constant or an SB3 schedule.

    ``3e-4`` or ``"3e-4"``: constant; ``"lin_3e-4"``: linear decay from 3e-4 to 0 over
    training (RL Baselines3 Zoo convention); ``"const_3e-4"``: explicit constant.

    :param value: the raw value from the YAML file.
    :param where: config location for error messages.
    :return: a positive float or a :class:`~stable_baselines3.common.utils.LinearSchedule`.
    :raises ConfigError: if the value is not a positive number or a known schedule string.
    """
    if isinstance(value, bool):
        raise ConfigError(f"{where} must be a number or a schedule string, got {value!r}")
    if isinstance(value, int | float):
        number = float(value)
        kind = "const"
    elif isinstance(value, str):
        kind, sep, rest = value.partition("_")
        if not sep:
            kind, rest = "const", value
        if f"{kind}_" not in SCHEDULE_PREFIXES:
            raise ConfigError(
                f"{where} {value!r} is not a number or schedule; allowed forms: a number, "
                f"{', '.join(p + '<number>' for p in SCHEDULE_PREFIXES)}"
            )
        try:
            number = float(rest)
        except ValueError:
            raise ConfigError(f"{where} {value!r}: {rest!r} is not a number") from None
    else:
        raise ConfigError(f"{where} must be a number or a schedule string, got {value!r}")
    if not number > 0 or number != number or number == float("inf"):
        raise ConfigError(f"{where} must be a positive finite number, got {value!r}")
    if kind == "lin":
        return LinearSchedule(start=number, end=0.0, end_fraction=1.0)
    return number


__all__ = ["SCHEDULE_PREFIXES", "parse_schedule"]
