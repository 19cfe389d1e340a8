"""The atlas and the atlas rolling stay in their layers (read from the sources, since
``import rolling_env`` itself loads Gymnasium for the env registration)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import rolling_env

PACKAGE = Path(rolling_env.__file__).parent


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize(
    ("path", "forbidden"),
    [
        *[
            (p, ("rolling_env.geometry", "rolling_env.kinematics", "rolling_env.envs", "gymnasium"))
            for p in sorted((PACKAGE / "atlas").glob("*.py"))
        ],
        (
            PACKAGE / "kinematics" / "atlas_rolling.py",
            ("rolling_env.geometry", "rolling_env.envs", "gymnasium"),
        ),
    ],
    ids=lambda value: value.name if isinstance(value, Path) else "",
)
def test_no_import_across_layers(path: Path, forbidden: tuple[str, ...]) -> None:
    bad = sorted(
        n for n in _imports(path) if any(n == f or n.startswith(f + ".") for f in forbidden)
    )
    assert not bad, f"{path.name} imports {bad}"
