"""The code blocks of README.md and docs/*.md run (issue 21, "docs that run").

Every fenced block must name its language; what the test does with it:

- ``python``: executed with :func:`exec` in a fresh namespace (one per block: a block never
  relies on an earlier one), from the repository root, with Gymnasium's "out of date" id
  warning raised as an error (examples use the current ids).
- ``bash`` and ``console`` (the ``$ `` lines of a recorded session): every command is
  checked without running it. A command of this project (``python train.py ...``,
  ``rolling-env ...``, ``python -m rolling_env...``, ``python scripts/x.py``, ``python
  benchmarks/x.py``) is parsed by its own argument parser, stopped right after parsing (so
  every subcommand, flag and value must exist and parse); the repository files it names must
  exist; ``pip install`` must name extras of pyproject.toml and existing constraint files.
  Third-party tools (:data:`EXTERNAL`) are not checked: their options are theirs.
- ``yaml``: parsed; a training configuration (it has ``algo``) is validated by
  ``parse_config`` (the env id must be registered and current).
- ``text``: diagrams, formulas, recorded output: nothing to run.

A block opts out only with a visible first line ``# docs-test: skip - <reason>`` (it is then
only compiled) or is marked ``# docs-test: slow - <reason>`` (run only with ``-m slow``; for
blocks that train). Install commands are never run here: ``.ci/run`` installs the README's
way into a fresh venv; ``test_readme_quickstart_command_trains`` (slow) runs the README's
first command's training step.
"""

from __future__ import annotations

import argparse
import itertools
import re
import runpy
import shlex
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
LANGUAGES = {"python", "bash", "console", "yaml", "text"}
MARKER = re.compile(r"^#\s*docs-test:\s*(?P<kind>\w+)\s*(?:-\s*(?P<reason>.*\S))?\s*$")
#: programs whose options this test does not check (third-party tools, shell built-ins).
EXTERNAL = frozenset(
    {
        "cd",
        "sudo",
        "apt-get",
        "bash",
        "sed",
        "ray",
        "tensorboard",
        "mkdocs",
        "ruff",
        "pre-commit",
        "rl_zoo3",
        "pytest",
        "mypy",
        "venv",
    }
)


@dataclass(frozen=True)
class Block:
    """A fenced code block: its page, first line number, language and text."""

    page: Path
    line: int
    language: str
    code: str

    @property
    def marker(self) -> tuple[str, str] | None:
        """``(kind, reason)`` of a ``# docs-test: kind - reason`` first line, or None."""
        first = self.code.lstrip().split("\n", 1)[0]
        match = MARKER.match(first)
        return (match["kind"], match["reason"] or "") if match else None

    def __str__(self) -> str:
        return f"{self.page.relative_to(REPO)}:{self.line}"


def read_blocks(page: Path) -> list[Block]:
    """The fenced blocks of a Markdown page (fences at the start of a line)."""
    blocks, lines = [], page.read_text(encoding="utf-8").split("\n")
    index = 0
    while index < len(lines):
        fence = re.match(r"^(\s*)(`{3,})(.*)$", lines[index])
        if not fence:
            index += 1
            continue
        indent, ticks, info = fence.groups()
        start, body = index + 1, []
        index += 1
        while index < len(lines) and not lines[index].strip().startswith(ticks):
            body.append(lines[index][len(indent) :])
            index += 1
        blocks.append(Block(page, start, info.strip().split(" ", 1)[0], "\n".join(body)))
        index += 1
    return blocks


ALL_BLOCKS = [block for page in PAGES for block in read_blocks(page)]


def _params(language: str | set[str]) -> list[Any]:
    languages = {language} if isinstance(language, str) else language
    params = []
    for block in ALL_BLOCKS:
        if block.language not in languages:
            continue
        marks: list[Any] = []
        if block.marker is not None and block.marker[0] == "slow":
            marks.append(pytest.mark.slow)
        params.append(pytest.param(block, id=str(block), marks=marks))
    return params


# ---------------------------------------------------------------------- the blocks themselves
def test_pages_have_blocks_and_every_block_names_a_known_language() -> None:
    assert len(ALL_BLOCKS) > 30  # the reader finds the fences
    unknown = [f"{b}: {b.language!r}" for b in ALL_BLOCKS if b.language not in LANGUAGES]
    assert not unknown, f"fenced blocks without a known language: {unknown}"


def test_markers_are_known_and_give_a_reason() -> None:
    for block in ALL_BLOCKS:
        first = block.code.lstrip().split("\n", 1)[0]
        if "docs-test" not in first:
            continue
        assert block.marker is not None, f"{block}: malformed marker {first!r}"
        kind, reason = block.marker
        assert kind in ("skip", "slow"), f"{block}: unknown marker {kind!r}"
        assert len(reason) > 10, f"{block}: a {kind} marker needs a reason"


def test_runnable_blocks_use_current_ids() -> None:
    """No runnable example uses a deprecated -v0 id (they exist to reproduce the paper)."""
    old = [
        str(b)
        for b in ALL_BLOCKS
        if b.language in ("python", "bash", "yaml") and re.search(r"RollingContact\w*-v0", b.code)
    ]
    assert not old, f"blocks naming -v0 ids: {old}"


@pytest.mark.parametrize("block", _params("python"))
def test_python_block_runs(block: Block, monkeypatch: pytest.MonkeyPatch) -> None:
    code = compile(block.code, str(block), "exec")  # even a skipped block must compile
    if block.marker is not None and block.marker[0] == "skip":
        pytest.skip(f"{block}: {block.marker[1]}")
    monkeypatch.chdir(REPO)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=r".*is out of date", category=DeprecationWarning)
        exec(code, {"__name__": "__main__"})


@pytest.mark.parametrize("block", _params("yaml"))
def test_yaml_block_parses(block: Block) -> None:
    raw = yaml.safe_load(block.code)
    assert isinstance(raw, dict), f"{block}: not a mapping"
    if "algo" in raw:  # a training configuration: validated like a file
        pytest.importorskip("stable_baselines3")
        from agents.config import parse_config
        from agents.envs import check_env_kwargs

        config = parse_config(raw, name="docs", source=str(block))
        check_env_kwargs(config.env_id, config.env_kwargs)


# ---------------------------------------------------------------------- commands
def commands(block: Block) -> Iterator[list[str]]:
    """The commands of a bash block, or of the ``$`` lines of a console block, as argv lists
    (line continuations joined, comments dropped, ``&&`` chains split)."""
    lines = block.code.split("\n")
    if block.language == "console":  # "$ cmd \" + continuation lines; the rest is output
        kept, going_on = [], False
        for line in lines:
            if line.startswith("$ ") or going_on:
                kept.append(line[2:] if line.startswith("$ ") else line)
                going_on = line.rstrip().endswith("\\")
        lines = kept
    text = "\n".join(lines).replace("\\\n", " ")
    for line in text.split("\n"):
        tokens = shlex.split(line, comments=True)
        command: list[str] = []
        for token in [*tokens, "&&"]:
            if token in ("&&", "||", ";"):
                if command:
                    yield command
                command = []
            else:
                command.append(token)


class _Parsed(Exception):
    """Raised right after a command's argument parser succeeded."""


@contextmanager
def _stop_after_parsing() -> Iterator[None]:
    """Make the outermost ``ArgumentParser.parse_args`` / ``parse_known_args`` call raise
    :class:`_Parsed` once it has parsed (so a command is checked, never run)."""
    depth = [0]

    def stopping(original: Any) -> Any:
        def parse(self: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> Any:
            depth[0] += 1
            try:
                result = original(self, *args, **kwargs)
            finally:
                depth[0] -= 1
            if depth[0] == 0:
                raise _Parsed
            return result

        return parse

    with pytest.MonkeyPatch.context() as patch:
        for name in ("parse_args", "parse_known_args"):
            patch.setattr(
                argparse.ArgumentParser, name, stopping(getattr(argparse.ArgumentParser, name))
            )
        yield


def _extras() -> set[str]:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    return set(pyproject["project"]["optional-dependencies"])


def _check_pip(argv: list[str], where: str) -> None:
    for option, value in itertools.pairwise(argv):
        if option == "-c":
            assert (REPO / value).is_file(), f"{where}: constraint file {value!r} is missing"
    for token in argv:
        match = re.fullmatch(r"(?:\.|rolling-env)\[([\w,-]+)\]", token)
        if match:
            missing = set(match[1].split(",")) - _extras()
            assert not missing, f"{where}: {token!r} names unknown extras {sorted(missing)}"


def _check_files(argv: list[str], where: str) -> None:
    for token in argv:
        if re.match(r"^(configs|scripts|benchmarks|docs)/[\w./-]+$", token):
            assert (REPO / token).exists(), f"{where}: {token!r} does not exist"


def _entry(argv: list[str]) -> tuple[str, Any, list[str]] | None:
    """(label, runner, args) of a command of this project, None for an external one."""
    program = Path(argv[0]).name
    if program == "rolling-env":
        from rolling_env.__main__ import main

        return "rolling-env", lambda args: main(args), argv[1:]
    if program not in ("python", "python3"):
        return None
    if argv[1] == "-m":
        module = argv[2]
        if module == "rolling_env" or module.startswith("rolling_env."):
            return module, lambda args: runpy.run_module(module, run_name="__main__"), argv[3:]
        return None
    if argv[1].endswith(".py"):
        script = REPO / argv[1]
        assert script.is_file(), f"{argv[1]!r} does not exist"
        return argv[1], lambda args: runpy.run_path(str(script), run_name="__main__"), argv[2:]
    return None


def check_command(argv: list[str], where: str) -> str:
    """Check one command (see the module docstring); return what was done."""
    program = Path(argv[0]).name
    _check_files(argv, where)
    if program == "pip" or argv[1:3] == ["-m", "pip"]:
        _check_pip(argv, where)
        return "pip"
    if program in EXTERNAL or (
        len(argv) > 2 and argv[1] == "-m" and argv[2].split(".")[0] in EXTERNAL
    ):
        return "external"
    if len(argv) > 1 and argv[1] == "-c":
        return "external"
    entry = _entry(argv)
    if entry is None:
        raise AssertionError(f"{where}: unknown program {argv[0]!r} (add it to EXTERNAL?)")
    label, run, args = entry
    if label in ("rolling-env", "train.py") or "evaluate" in args[:1]:
        pytest.importorskip("stable_baselines3")
    old_argv = sys.argv
    sys.argv = [label, *args]
    try:
        with _stop_after_parsing():
            run(args)
    except _Parsed:
        return "parsed"
    except SystemExit as exc:  # argparse: 2 on an error, 0 after --help
        assert exc.code in (0, None), f"{where}: {shlex.join(argv)} exited with {exc.code}"
        return "parsed"
    finally:
        sys.argv = old_argv
    raise AssertionError(f"{where}: {shlex.join(argv)} ran without parsing arguments")


@pytest.mark.parametrize("block", _params({"bash", "console"}))
def test_command_block_parses(
    block: Block, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    if block.marker is not None and block.marker[0] == "skip":
        pytest.skip(f"{block}: {block.marker[1]}")
    monkeypatch.chdir(REPO)
    found = list(commands(block))
    assert found or block.language == "console", f"{block}: no command found"
    for argv in found:
        try:
            check_command(argv, str(block))
        except AssertionError:
            print(capsys.readouterr().err, file=sys.stderr)
            raise


def test_commands_are_checked_not_run() -> None:
    """The checker parses a command and stops: a bad flag fails, a good one never trains."""
    pytest.importorskip("stable_baselines3")
    where = "self-test"
    assert check_command(["python", "train.py", "--config", "quickstart", "--seed", "1"], where)
    with pytest.raises(AssertionError, match="exited with 2"):
        check_command(["python", "train.py", "--config", "quickstart", "--sed", "1"], where)
    with pytest.raises(AssertionError, match="exited with 2"):
        check_command(["rolling-env", "simulate", "--t-finall", "5"], where)
    with pytest.raises(AssertionError, match="unknown extras"):
        check_command(["pip", "install", "-e", ".[trian]"], where)
    with pytest.raises(AssertionError, match="does not exist"):
        check_command(["python", "train.py", "--config", "configs/quickstrat.yaml"], where)


@pytest.mark.slow
def test_readme_quickstart_command_trains(tmp_path: Path) -> None:
    """The README's command 1 without its install part: the training step, as written."""
    import subprocess

    block = next(b for b in ALL_BLOCKS if b.page.name == "README.md" and "train.py" in b.code)
    argv = next(a for a in commands(block) if "train.py" in " ".join(a))
    argv = [sys.executable, *argv[1:]]  # the interpreter of this test's venv
    run = tmp_path / "run"
    result = subprocess.run(
        [*argv, "--run-dir", str(run)], cwd=REPO, capture_output=True, text=True, timeout=1800
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (run / "eval_final.md").is_file() and (run / "final_model.zip").is_file()
    assert "held success" in result.stdout
