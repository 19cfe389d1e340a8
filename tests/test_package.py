"""Package-level guarantees: light import, extras and their errors, metadata, CLI, README <-> CI."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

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
] + [f"{prefix}-Random-v1" for prefix in ("RollingContact", "RollingContactGoal")]  # issue 14
GYM_IDS += [  # v2: the whole closed surface (geometry="atlas", issue 23)
    f"{prefix}{suffix}-v2"
    for prefix in ("RollingContact", "RollingContactGoal")
    for suffix in ("", "-Carrot", "-Banana", "-Egg")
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
    assert 'pip install "rolling-env[open3d]"' in message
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
    assert all("PIP_CONSTRAINT=constraints.txt " in c for c in commands), "installs use the lock"
    main_job, tests = commands
    assert '-e ".[train]"' in main_job and "train.py" in main_job, main_job
    assert '-e ".[test]"' in tests and "pytest" in tests, tests


def test_ci_runs_the_readme_test_command() -> None:
    test_command = _readme_commands()[1].strip()
    ci_script = (ROOT / ".ci" / "run").read_text()
    assert "pytest" in test_command
    # CI may quieten pip (-q); otherwise the command must be the README's, verbatim.
    ci_lines = [
        line.strip().replace("pip install -q ", "pip install ") for line in ci_script.splitlines()
    ]
    assert test_command in ci_lines


def _installed_extras() -> set[str]:
    """The extras README's commands and .ci/run install (``-e ".[a,b]"``)."""
    text = "\n".join(_readme_commands()) + (ROOT / ".ci" / "run").read_text()
    return {e for group in re.findall(r'-e "\.\[([a-z,]+)\]"', text) for e in group.split(",")}


def _check_lock_module() -> Any:
    spec = importlib.util.spec_from_file_location("check_lock", ROOT / "scripts" / "check_lock.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_install_of_readme_and_ci_uses_the_lock() -> None:
    ci_installs = [
        line for line in (ROOT / ".ci" / "run").read_text().splitlines() if "pip install" in line
    ]
    assert ci_installs
    for line in [*_readme_commands(), *ci_installs]:
        assert "PIP_CONSTRAINT=constraints.txt " in line, line


def test_lock_pins_every_package_the_installed_extras_need() -> None:
    check_lock = _check_lock_module()
    pins = check_lock.lock_pins()
    assert pins["torch"] == "2.13.0+cpu", "the lock must hold the CPU wheel of torch"
    assert "setuptools" in pins, "the build backend of the editable install is locked too"
    extras = _pyproject()["project"]["optional-dependencies"]
    assert {"train", "test", "docs"} <= _installed_extras() <= set(extras)
    # The closure walks installed metadata: in a test venv [docs] may be absent, so its direct
    # requirements are checked by name and the rest of its closure where installed.
    needed = check_lock.requirement_closure([f"rolling-env[{e}]" for e in _installed_extras()])
    needed -= {"rolling-env"}
    assert len(needed) > 50, sorted(needed)
    missing = sorted(needed - set(pins))
    assert not missing, f"not in constraints.txt (run bash scripts/lock.sh): {missing}"


def test_lock_reader_refuses_what_is_not_a_pin(tmp_path: Path) -> None:
    check_lock = _check_lock_module()
    lock = tmp_path / "lock.txt"
    lock.write_text("numpy==2.4.6\n    # via rolling-env\nScipy_Extra==1.0  # note\n")
    assert check_lock.lock_pins(lock) == {"numpy": "2.4.6", "scipy-extra": "1.0"}
    lock.write_text("rolling-env @ file:///somewhere\n")
    with pytest.raises(ValueError, match="not a name==version pin"):
        check_lock.lock_pins(lock)


# --- extras: pyproject.toml, the _optional table and the errors ----------------------------


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _requirement_names(requirements: list[str]) -> set[str]:
    """Distribution names (lower case, with extras) of PEP 508 strings."""
    return {re.match(r"[A-Za-z0-9_.\-]+(\[[^\]]*\])?", r).group(0).lower() for r in requirements}


def test_core_dependencies_are_light() -> None:
    core = {n.split("[")[0] for n in _requirement_names(_pyproject()["project"]["dependencies"])}
    assert {"numpy", "scipy", "numba", "gymnasium", "pyyaml", "robust-laplacian"} <= core
    heavy = {"open3d", "torch", "stable-baselines3", "tensorboard", "pandas", "matplotlib"}
    assert not core & heavy, f"heavy core dependencies: {sorted(core & heavy)}"


def test_extras_table_matches_pyproject() -> None:
    extras = _pyproject()["project"]["optional-dependencies"]
    for extra, modules in _optional.EXTRAS.items():
        declared = _requirement_names(extras[extra])
        for module in modules:
            top, _, sub = module.partition(".")
            distribution = top.replace("_", "-") + (f"[{sub}]" if sub else "")
            assert distribution in declared, f"{module} of [{extra}]: {sorted(declared)}"
    assert set(_optional.EXTRAS) <= set(extras)
    test_extra = " ".join(extras["test"])
    assert "rolling-env[io,open3d,train,render,sweep,results,data,mesh]" in test_extra
    assert "rolling-env[io,open3d,train,render,sweep,results,data,mesh]" in extras["all"]


@pytest.mark.parametrize(
    ("module", "extra"),
    [
        ("trimesh", "io"),
        ("pypcd4", "io"),
        ("open3d", "open3d"),
        ("stable_baselines3", "train"),
        ("torch", "train"),
        ("matplotlib", "render"),
    ],
)
def test_missing_extra_module_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, module: str, extra: str
) -> None:
    monkeypatch.setitem(sys.modules, module, None)  # `import module` now raises ImportError
    with pytest.raises(MissingDependencyError) as info:
        _optional.require(module, "testing a feature")
    message = str(info.value)
    assert f"[{extra}] extra" in message
    assert f'pip install "rolling-env[{extra}]"' in message
    assert f'pip install -c constraints.txt -e ".[{extra}]"' in message
    assert "testing a feature" in message


def test_require_extra_checks_every_module_of_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(_optional.EXTRAS, "demo", ("json", "no_such_module_xyz"))
    with pytest.raises(MissingDependencyError, match=r"'no_such_module_xyz' \(the \[demo\] extra"):
        _optional.require_extra("demo", "a demo feature")
    monkeypatch.setitem(_optional.EXTRAS, "demo", ("json", "math"))
    assert set(_optional.require_extra("demo", "a demo feature")) == {"json", "math"}


def test_missing_core_module_says_the_install_is_broken(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "robust_laplacian", None)
    with pytest.raises(MissingDependencyError, match="core dependency of rolling-env"):
        _optional.require("robust_laplacian", "skeleton extraction")


_BLOCK_TRAIN = "import sys\nsys.modules['stable_baselines3'] = None\n"


def test_agents_without_train_extra_raises_named_error() -> None:
    result = _run_python(
        _BLOCK_TRAIN + "try:\n    import agents\n"
        "except ImportError as exc:\n    print(type(exc).__name__, exc)\n"
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("MissingDependencyError"), result.stdout
    assert 'pip install "rolling-env[train]"' in result.stdout


@pytest.mark.parametrize("command", ["train", "evaluate"])
def test_cli_without_train_extra_exits_with_the_pip_command(command: str) -> None:
    result = _run_python(
        _BLOCK_TRAIN + "from rolling_env.__main__ import main\n"
        f"raise SystemExit(main([{command!r}, '--config', 'quickstart']))\n"
    )
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    assert f"rolling-env {command}: error:" in result.stderr
    assert 'pip install "rolling-env[train]"' in result.stderr


def test_reading_a_ply_without_io_extra_names_it(tmp_path: Path) -> None:
    ply = tmp_path / "cloud.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n"
    )
    result = _run_python(
        "import sys\nsys.modules['trimesh'] = None\nimport rolling_env\n"
        f"try:\n    rolling_env.load_points({str(ply)!r})\n"
        "except ImportError as exc:\n    print(type(exc).__name__, exc)\n"
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("MissingDependencyError"), result.stdout
    assert 'pip install "rolling-env[io]"' in result.stdout


def test_rendering_without_render_extra_names_it() -> None:
    result = _run_python(
        "import os, sys\nsys.modules['matplotlib'] = None\nos.environ['DISPLAY'] = ':0'\n"
        "import gymnasium as gym, rolling_env\n"
        "print(gym.make('RollingContact-Egg-v1').metadata['render_modes'])\n"
        "try:\n    gym.make('RollingContact-Egg-v1', render_mode='human')\n"
        "except ImportError as exc:\n    print(type(exc).__name__, exc)\n"
    )
    # rgb_array is numpy only (offered on the core install); the window (human) needs the
    # extra, and asking for it fails at make (not at the first render)
    assert result.stdout.startswith("['rgb_array']\n"), result.stdout
    assert result.returncode == 0, result.stderr
    assert "MissingDependencyError" in result.stdout, result.stdout
    assert 'pip install "rolling-env[render]"' in result.stdout


# --- metadata: version, license, packages ---------------------------------------------------


def test_version_has_a_single_source() -> None:
    project = _pyproject()
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    attr = project["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    assert attr == "rolling_env.__version__"
    assert re.fullmatch(r"\d+\.\d+\.\d+([ab]|rc)?\d*", rolling_env.__version__)


def test_installed_metadata_version_matches() -> None:
    from importlib import metadata

    try:
        installed = metadata.version("rolling-env")
    except metadata.PackageNotFoundError:
        pytest.skip("rolling-env is not installed (running from a bare checkout)")
    assert installed == rolling_env.__version__


def test_license_is_an_spdx_string_with_a_license_file() -> None:
    project = _pyproject()
    assert project["project"]["license"] == "MIT"
    assert project["project"]["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert not any(c.startswith("License ::") for c in project["project"]["classifiers"])
    build = " ".join(project["build-system"]["requires"])
    assert (
        re.search(r"setuptools>=(\d+)", build)
        and int(re.search(r"setuptools>=(\d+)", build).group(1)) >= 77
    ), "SPDX license strings need setuptools >= 77"


#: the import name of the repository's agents/ folder once installed (pyproject.toml)
BASELINES = "rolling_env_baselines"


def test_wheel_package_list_holds_every_package_folder() -> None:
    setuptools = _pyproject()["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    folder_of = {name: folder for name, folder in setuptools["package-dir"].items()}
    assert folder_of == {BASELINES: "agents", f"{BASELINES}.configs": "configs"}
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts).replace("agents", BASELINES, 1)
        for top in ("rolling_env", "agents")
        for init in (ROOT / top).rglob("__init__.py")
    }
    assert on_disk <= listed, f"packages missing from pyproject.toml: {sorted(on_disk - listed)}"
    # data packages: configs/ (and its zoo/ folder of RL Zoo files) mapped into the wheel, and
    # the shipped fitted surfaces
    data_packages = {
        f"{BASELINES}.configs",
        f"{BASELINES}.configs.zoo",
        "rolling_env.geometry.data",
    }
    assert listed - on_disk == data_packages
    tops = {name.split(".")[0] for name in listed}
    assert tops == {"rolling_env", BASELINES}, "no top-level `agents` (taken on the index)"


def test_training_package_imports_only_relatively() -> None:
    """agents/ must import itself relatively: installed it is rolling_env_baselines, and an
    absolute ``agents`` import would fail there (or load a foreign package of that name)."""
    import ast

    absolute = []
    for path in sorted((ROOT / "agents").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            absolute += [
                f"{path.relative_to(ROOT)}:{node.lineno} {name}"
                for name in names
                if name.split(".")[0] in ("agents", BASELINES)
            ]
    assert not absolute, "use relative imports inside agents/ (the fix: CONTRIBUTING.md)"


def test_training_package_runs_under_its_installed_name(tmp_path: Path) -> None:
    """What the wheel installs, without building one: agents/ imported as rolling_env_baselines
    with no `agents` importable; the CLI finds it (tests/test_package.py has the real wheel
    check, ``-m slow``)."""
    (tmp_path / BASELINES).symlink_to(ROOT / "agents", target_is_directory=True)
    result = _run_python(
        "import sys\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "sys.modules['agents'] = None  # a wheel has no top-level agents\n"
        "from rolling_env.__main__ import baselines_package, main\n"
        "print(baselines_package())\n"
        "try:\n    main(['train', '--help'])\n"
        "except SystemExit as exc:\n    print('exit', exc.code)\n"
        f"from {BASELINES}.cli import resolve_config\n"
        "print(resolve_config('ppo').name)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'agents' and sys.modules[m]))\n"
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0] == BASELINES
    assert "usage: rolling-env train" in result.stdout and "exit 0" in lines
    assert lines[-2:] == ["ppo.yaml", "[]"]


def test_cli_in_a_checkout_uses_the_checkouts_agents_folder() -> None:
    from rolling_env.__main__ import baselines_package

    assert baselines_package() == "agents"  # tests run from the repository root


@pytest.mark.slow
def test_built_wheel_installs_rolling_env_baselines_and_no_agents(tmp_path: Path) -> None:
    """A real wheel (``pip wheel . --no-deps``), installed with --no-deps into a throwaway
    venv that sees this venv's packages: its top-level packages and the training CLI."""
    import sysconfig
    import zipfile

    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(tmp_path)],
        check=True,
        timeout=600,
    )
    (wheel,) = tmp_path.glob("rolling_env-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"rolling_env", BASELINES}, tops
    assert f"{BASELINES}/configs/ppo.yaml" in names and f"{BASELINES}/cli.py" in names
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    python = venv / "bin" / "python"
    # the dependencies from this venv's site-packages, appended after the throwaway venv's own
    # (a plain path line: this venv's .pth files, e.g. an editable install, are not run)
    site = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True, timeout=60,
    ).stdout.strip()  # fmt: skip
    (Path(site) / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [python, "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", str(wheel)],
        check=True,
        timeout=600,
    )
    code = (
        "import sys, importlib.util, rolling_env, rolling_env_baselines.cli as cli\n"
        "print(rolling_env.__file__)\nprint(cli.resolve_config('ppo'))\n"
        "print(importlib.util.find_spec('agents'))\n"
    )
    result = subprocess.run(
        [python, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300,
        env={"PATH": str(venv / "bin")},
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    module_file, config, agents_spec = result.stdout.strip().splitlines()
    assert module_file.startswith(str(venv)), module_file  # the wheel, not the checkout
    assert config.startswith(str(venv)) and config.endswith(f"{BASELINES}/configs/ppo.yaml")
    assert agents_spec == "None"
    help_text = subprocess.run(
        [venv / "bin" / "rolling-env", "train", "--help"], capture_output=True, text=True,
        cwd=tmp_path, timeout=300, env={"PATH": str(venv / "bin")},
    )  # fmt: skip
    assert help_text.returncode == 0, help_text.stderr
    assert "usage: rolling-env train" in help_text.stdout


def test_lower_bounds_cover_what_the_code_imports() -> None:
    """gymnasium 1.0 has no AutoresetMode; SB3 < 2.7 has no LinearSchedule (agents/schedules.py)."""
    from gymnasium.vector import AutoresetMode  # noqa: F401 - the reason for the bound
    from stable_baselines3.common.utils import LinearSchedule  # noqa: F401 - likewise

    deps = " ".join(_pyproject()["project"]["dependencies"])
    train = " ".join(_pyproject()["project"]["optional-dependencies"]["train"])
    assert "gymnasium>=1.1" in deps
    assert "stable-baselines3>=2.7" in train


# --- command line -----------------------------------------------------------------------------


def test_cli_lists_every_command_and_the_version(capsys: pytest.CaptureFixture[str]) -> None:
    from rolling_env.__main__ import main

    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    usage = capsys.readouterr().out
    for command in ("fit", "train", "evaluate", "simulate"):
        assert command in usage
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"rolling-env {rolling_env.__version__}"


@pytest.mark.parametrize("command", ["train", "evaluate", "simulate"])
def test_cli_delegates_help_to_the_command(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from rolling_env.__main__ import main

    with pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert f"usage: rolling-env {command}" in out


def test_shipped_configs_resolve_by_name() -> None:
    from agents.cli import resolve_config, shipped_config_names

    names = shipped_config_names()
    assert {"quickstart", "ppo", "sac", "sac_her", "td3"} <= set(names)
    assert resolve_config("ppo") == ROOT / "configs" / "ppo.yaml"
    assert resolve_config("ppo.yaml") == ROOT / "configs" / "ppo.yaml"
    assert resolve_config("no/such.yaml") == Path("no/such.yaml")  # load_config reports it


def test_installed_configs_folder_is_preferred(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A wheel has rolling_env_baselines/configs/ (no repository around it): it is used."""
    from agents import cli

    packaged = tmp_path / "agents" / "configs"
    packaged.mkdir(parents=True)
    (packaged / "ppo.yaml").write_text("algo: ppo\n")
    monkeypatch.setattr(cli, "_CONFIG_DIRS", (packaged, tmp_path / "missing"))
    assert cli.shipped_config_names() == ["ppo"]
    assert cli.resolve_config("ppo") == packaged / "ppo.yaml"
    monkeypatch.setattr(cli, "_CONFIG_DIRS", (tmp_path / "missing",))
    assert cli.shipped_config_names() == []
    assert cli.resolve_config("ppo") == Path("ppo")


def test_pyproject_ships_the_configs() -> None:
    setuptools = _pyproject()["tool"]["setuptools"]
    assert setuptools["package-dir"][f"{BASELINES}.configs"] == "configs"
    patterns = setuptools["package-data"][f"{BASELINES}.configs"]
    shipped = {p for pattern in patterns for p in (ROOT / "configs").glob(pattern)}
    assert {p.name for p in shipped} >= {"ppo.yaml", "quickstart.yaml"}


#: import name -> distribution name, where they differ
_DISTRIBUTION_OF = {"yaml": "pyyaml", "sklearn": "scikit-learn"}
#: imported by tests only inside ``try: ... except ImportError`` (optional speed-ups) or after
#: ``pytest.importorskip`` (tools the project does not install: TorchRL, docs/ecosystem.md)
_OPTIONAL_IN_TESTS = {"threadpoolctl", "torchrl"}


def test_test_extra_declares_every_package_the_tests_import() -> None:
    """``pip install -e ".[test]"`` is enough for the suite: no undeclared test import."""
    import ast

    project = _pyproject()["project"]
    extras = project["optional-dependencies"]
    declared = {n.split("[")[0] for n in _requirement_names(project["dependencies"])}
    for extra in ("io", "open3d", "train", "render", "sweep", "data", "mesh", "test"):
        declared |= {n.split("[")[0] for n in _requirement_names(extras[extra])}
    imported: set[str] = set()
    for path in (ROOT / "tests").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    local = {"rolling_env", "agents", "tests"} | {p.stem for p in (ROOT / "tests").rglob("*.py")}
    third_party = imported - set(sys.stdlib_module_names) - local - _OPTIONAL_IN_TESTS
    missing = {
        m for m in third_party if _DISTRIBUTION_OF.get(m, m).replace("_", "-") not in declared
    }
    assert not missing, f"imported by tests but not in core or the [test] extra: {sorted(missing)}"
