"""Check an environment against the lock, constraints.txt (written by scripts/lock.sh).

``python scripts/check_lock.py`` (what .ci/run calls after its installs) fails unless every
distribution installed in the running environment, except the project itself and pip, is pinned
in the lock at exactly its installed version: a CI that passes installed only what the lock says.
tests/test_package.py uses :func:`lock_pins` and :func:`requirement_closure` to check that the
lock names every package the extras of README's commands and .ci/run need.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "constraints.txt"
PROJECT = "rolling-env"
#: installed by the venv itself, not by the project's installs
NOT_LOCKED = frozenset({PROJECT, "pip"})


def canonical(name: str) -> str:
    """PEP 503 normalised distribution name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def lock_pins(path: Path = LOCK) -> dict[str, str]:
    """The ``name==version`` pins of a pip-compile lock, by canonical name."""
    pins: dict[str, str] = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            if not sep:
                raise ValueError(f"{path}: {line!r} is not a name==version pin")
            pins[canonical(name)] = version.strip()
    return pins


def requirement_closure(requirements: Iterable[str], extras: Iterable[str] = ()) -> set[str]:
    """Canonical names of ``requirements`` and, for those installed here, their dependencies.

    Markers are evaluated for this interpreter and the given extras of the top level; a
    requirement that is not installed contributes its name only (its own dependencies cannot be
    read without it).
    """
    seen: set[str] = set()
    stack = [(Requirement(r), frozenset(extras)) for r in requirements]
    while stack:
        requirement, active = stack.pop()
        environments = [{"extra": e} for e in active] or [{"extra": ""}]
        if requirement.marker and not any(requirement.marker.evaluate(e) for e in environments):
            continue
        name = canonical(requirement.name)
        key = name + "[" + ",".join(sorted(requirement.extras)) + "]"
        if key in seen:
            continue
        seen.add(key)
        try:
            dependencies = metadata.requires(requirement.name) or []
        except metadata.PackageNotFoundError:
            continue
        stack.extend((Requirement(d), frozenset(requirement.extras)) for d in dependencies)
    return {key.split("[", 1)[0] for key in seen}


def unlocked_installs(pins: dict[str, str]) -> list[str]:
    """Installed distributions that the lock does not pin at their installed version."""
    problems = []
    for distribution in metadata.distributions():
        name = canonical(distribution.metadata["Name"])
        if name in NOT_LOCKED:
            continue
        if name not in pins:
            problems.append(f"{name} {distribution.version} is installed but not in the lock")
        elif pins[name] != distribution.version:
            problems.append(f"{name} {distribution.version} is installed, the lock: {pins[name]}")
    return sorted(problems)


def main() -> int:
    problems = unlocked_installs(lock_pins())
    for problem in problems:
        print(f"check_lock: {problem}", file=sys.stderr)
    if problems:
        print("check_lock: refresh the lock with `bash scripts/lock.sh`", file=sys.stderr)
        return 1
    print(f"check_lock: every installed distribution is pinned in {LOCK.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
