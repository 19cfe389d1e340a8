"""Package-level guarantees: light import, optional open3d, registration, README <-> CI."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import rolling_env
from rolling_env import _optional
from rolling_env.errors import MissingDependencyError, RollingEnvError

ROOT = Path(__file__).resolve().parents[1]

GYM_IDS = [
    f"{prefix}{suffix}-{version}"
    for prefix in ("RollingContact", "RollingContactGoal")
    for suffix in ("", "-Carrot", "-Banana", "-Egg")
    for version in ("v0", "v1")  # v1: model="exact" (CHANGELOG.md)
]


def _run_python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )


def test_import_does_not_load_heavy_dependencies() -> None:
    result = _run_python(
        "import sys, rolling_env\n"
        "heavy = [m for m in ('open3d', 'torch', 'matplotlib', 'stable_baselines3', 'scipy')"
        " if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "", f"import rolling_env loaded: {result.stdout.strip()}"


def test_package_imports_without_open3d_and_says_what_to_install() -> None:
    result = _run_python(
        "import sys\n"
        "sys.modules['open3d'] = None  # makes `import open3d` raise ImportError\n"
        "import rolling_env\n"
        "from rolling_env._optional import require_open3d\n"
        "from rolling_env.errors import MissingDependencyError\n"
        "try:\n"
        "    require_open3d('reading a .ply file')\n"
        "except MissingDependencyError as exc:\n"
        "    print(exc)\n"
    )
    assert result.returncode == 0, result.stderr
    message = result.stdout
    assert "reading a .ply file" in message
    assert "pip install open3d" in message
    assert "libusb-1.0-0" in message


def test_require_raises_project_error_for_missing_module() -> None:
    with pytest.raises(MissingDependencyError, match="no_such_module_xyz") as info:
        _optional.require("no_such_module_xyz", "testing")
    assert isinstance(info.value, RollingEnvError)
    assert isinstance(info.value, ImportError)


@pytest.mark.parametrize("env_id", GYM_IDS)
def test_gymnasium_ids_are_registered(env_id: str) -> None:
    import gymnasium as gym

    spec = gym.spec(env_id)
    assert spec.max_episode_steps is not None and spec.max_episode_steps > 0
    assert isinstance(spec.entry_point, str)


def test_registration_is_idempotent() -> None:
    import gymnasium as gym

    before = {k for k in gym.registry if k.startswith("RollingContact")}
    rolling_env.register_envs()
    after = {k for k in gym.registry if k.startswith("RollingContact")}
    assert before == after == set(GYM_IDS)


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    quick_start = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```(?:bash|sh)\n(.*?)\n```", quick_start, flags=re.S)


def test_readme_quick_start_has_exactly_two_commands() -> None:
    commands = _readme_commands()
    assert len(commands) == 2, commands
    assert all("\n" not in c.strip() for c in commands), "each quick-start block is one command"
    assert all("-c constraints.txt" in c for c in commands), "installs must pin torch's CPU wheel"


def test_ci_runs_the_readme_test_command() -> None:
    test_command = _readme_commands()[1].strip()
    ci_script = (ROOT / ".ci" / "run").read_text()
    assert "pytest" in test_command
    # CI may quieten pip (-q); otherwise the command must be the README's, verbatim.
    ci_lines = [
        line.strip().replace("pip install -q ", "pip install ") for line in ci_script.splitlines()
    ]
    assert test_command in ci_lines
