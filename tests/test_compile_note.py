"""The one-line note before a first compilation (rolling_env/_compile_note.py)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from rolling_env import _compile_note
from rolling_env.envs import kernels


def _dispatcher(index: Path) -> SimpleNamespace:
    """Stands in for a numba dispatcher whose cache index is at ``index``."""
    return SimpleNamespace(_cache=SimpleNamespace(_cache_file=SimpleNamespace(_index_path=index)))


def test_a_real_kernel_has_a_numba_cache_index() -> None:
    index = _compile_note.cache_index(kernels.observe)
    assert index is not None and index.endswith(".nbi")  # numba's index file of the kernel


def test_the_note_is_printed_once_and_only_for_an_uncompiled_kernel(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(_compile_note, "_NOTED", False)
    compiled = tmp_path / "compiled.nbi"
    compiled.write_bytes(b"")
    assert not _compile_note.note_compiling(_dispatcher(compiled), object())  # nothing to do
    assert capsys.readouterr().err == ""
    cold = _dispatcher(tmp_path / "never-compiled.nbi")
    assert _compile_note.note_compiling(_dispatcher(compiled), cold, what="the kernels")
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("rolling_env: compiling the kernels") and str(tmp_path) in line
    assert not _compile_note.note_compiling(cold)  # once per process
    assert capsys.readouterr().err == ""
