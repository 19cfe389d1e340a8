"""The tolerance curriculum: a schedule of success tolerances over training env steps.

Configured by the top-level ``curriculum`` key of a training configuration::

    curriculum:
      schedule:                 # [env steps, tier name or tolerances], the first at step 0
        - [0, loose]            # a tier of rolling_env.envs.arguments.TOLERANCE_TIERS ...
        - [1000000, tight]      # ... or {object_tolerance: 0.01, sphere_tolerance: 1.0, ...}
      interpolate: step         # step: hold each entry until the next | linear: anneal

The training envs get the tolerances of the schedule at the current env step (through
``env_method("set_tolerances", ...)``, :meth:`rolling_env.envs.engine.RollingContactEngine.
set_tolerances`) at the start of training and of every rollout; the evaluation envs (periodic
and final) keep the configuration's ``env.kwargs``, so results are always at those
tolerances. Linear annealing interpolates each tolerance between consecutive entries (both
must give the same tolerance arguments; ``goal_tolerance`` may only be None in both).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from rolling_env.envs.arguments import TOLERANCE_TIERS, EnvArguments
from rolling_env.errors import ConfigError, EnvConfigurationError

CURRICULUM_KEYS = ("interpolate", "schedule")
INTERPOLATIONS = ("step", "linear")
TOLERANCE_KEYS = ("goal_tolerance", "object_tolerance", "sphere_tolerance", "spin_tolerance")


@dataclass(frozen=True)
class Curriculum:
    """A validated tolerance schedule.

    :param schedule: ``(env step, tolerances)`` pairs, steps strictly increasing from 0;
        ``tolerances`` are env keyword arguments of :data:`TOLERANCE_KEYS`.
    :param interpolate: ``"step"`` (piecewise constant) or ``"linear"``.
    """

    schedule: tuple[tuple[int, dict[str, float | None]], ...]
    interpolate: str = "step"

    def tolerances_at(self, step: int) -> dict[str, float | None]:
        """The tolerances of the schedule at env step ``step`` (>= 0)."""
        index = 0
        for i, (start, _) in enumerate(self.schedule):
            if step >= start:
                index = i
        start, values = self.schedule[index]
        if self.interpolate == "step" or index + 1 == len(self.schedule):
            return dict(values)
        end, following = self.schedule[index + 1]
        fraction = (step - start) / (end - start)
        out: dict[str, float | None] = {}
        for key, value in values.items():
            other = following[key]
            out[key] = (
                None if value is None or other is None else value + fraction * (other - value)
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """The YAML form (tolerances written out, tier names resolved)."""
        return {
            "schedule": [[step, dict(values)] for step, values in self.schedule],
            "interpolate": self.interpolate,
        }


def _tolerances(value: Any, where: str) -> dict[str, float | None]:
    """One schedule entry's tolerances: a tier name or a mapping of tolerance arguments."""
    if isinstance(value, str):
        if value not in TOLERANCE_TIERS:
            raise ConfigError(
                f"{where}: unknown tolerance tier {value!r}; allowed: {list(TOLERANCE_TIERS)} "
                f"or a mapping of {list(TOLERANCE_KEYS)}"
            )
        return dict(TOLERANCE_TIERS[value])
    if not isinstance(value, Mapping) or not value:
        raise ConfigError(
            f"{where} must be a tier name {list(TOLERANCE_TIERS)} or a non-empty mapping of "
            f"{list(TOLERANCE_KEYS)}, got {value!r}"
        )
    unknown = sorted(set(value) - set(TOLERANCE_KEYS))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {unknown}; a curriculum sets only {list(TOLERANCE_KEYS)}"
        )
    values = dict(value)
    try:  # the env's own checks (ranges, units), on the tolerance arguments alone
        checked = EnvArguments(**values).validated()
    except (EnvConfigurationError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return {key: getattr(checked, key) for key in values}


def parse_curriculum(raw: Any, where: str = "curriculum") -> Curriculum | None:
    """Validate the ``curriculum`` section (None or absent: no curriculum).

    :raises ConfigError: naming the key or entry and what is allowed.
    """
    if raw is None:
        return None
    if not isinstance(raw, Mapping):
        raise ConfigError(
            f"{where} must be a mapping with keys {list(CURRICULUM_KEYS)}, got {raw!r}"
        )
    unknown = sorted(set(raw) - set(CURRICULUM_KEYS))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in {where}; allowed: {list(CURRICULUM_KEYS)}")
    interpolate = raw.get("interpolate", "step")
    if interpolate not in INTERPOLATIONS:
        raise ConfigError(
            f"{where}.interpolate must be one of {list(INTERPOLATIONS)}, got {interpolate!r}"
        )
    schedule = raw.get("schedule")
    if not isinstance(schedule, list) or not schedule:
        raise ConfigError(
            f"{where}.schedule must be a non-empty list of [env steps, tier or tolerances], "
            f"got {schedule!r}"
        )
    entries: list[tuple[int, dict[str, float | None]]] = []
    for i, entry in enumerate(schedule):
        at = f"{where}.schedule[{i}]"
        if not isinstance(entry, list | tuple) or len(entry) != 2:
            raise ConfigError(f"{at} must be [env steps, tier or tolerances], got {entry!r}")
        step = entry[0]
        if isinstance(step, float) and math.isfinite(step) and step == int(step):
            step = int(step)  # 1e6 in YAML
        if isinstance(step, bool) or not isinstance(step, int) or step < 0:
            raise ConfigError(f"{at}: the env step must be an integer >= 0, got {entry[0]!r}")
        if entries and step <= entries[-1][0]:
            raise ConfigError(
                f"{at}: env steps must increase strictly, got {step} after {entries[-1][0]}"
            )
        if not entries and step != 0:
            raise ConfigError(f"{at}: the schedule must start at env step 0, got {step}")
        entries.append((step, _tolerances(entry[1], at)))
    if interpolate == "linear":
        for i in range(len(entries) - 1):
            (_, a), (_, b) = entries[i], entries[i + 1]
            if set(a) != set(b) or any((a[k] is None) != (b[k] is None) for k in a):
                raise ConfigError(
                    f"{where}.schedule[{i}] and [{i + 1}]: linear annealing needs the same "
                    f"tolerance arguments (None in both or numbers in both), got {a} and {b}"
                )
    return Curriculum(schedule=tuple(entries), interpolate=interpolate)


class ToleranceCurriculum(BaseCallback):
    """Sets the training envs' success tolerances by :class:`Curriculum` at the start of
    training and of every rollout (``env_method("set_tolerances", ...)``, through SB3's
    wrappers); evaluation envs are separate and keep the configured tolerances.

    :ivar applied: the tolerances last set (None before the first).
    """

    def __init__(self, curriculum: Curriculum) -> None:
        super().__init__()
        self.curriculum = curriculum
        self.applied: dict[str, float | None] | None = None

    def _apply(self) -> None:
        tolerances = self.curriculum.tolerances_at(int(self.num_timesteps))
        if tolerances != self.applied:
            arguments: dict[str, Any] = dict(tolerances)  # keyword arguments of the setter
            self.training_env.env_method("set_tolerances", **arguments)
            self.applied = tolerances
            for key, value in tolerances.items():
                if value is not None:
                    self.logger.record(f"curriculum/{key}", value)

    def _on_training_start(self) -> None:
        self._apply()

    def _on_rollout_start(self) -> None:
        self._apply()

    def _on_step(self) -> bool:
        return True
