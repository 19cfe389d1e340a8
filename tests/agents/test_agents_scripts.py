"""The scripts under scripts/: the scripted-reference runner."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_scripted_reference_a_small_run(tmp_path):
    """The script runs a tiny v1 grid and writes held / reach at the env's tolerance and
    both tiers (the success test itself is tests/envs/test_tolerance_tiers.py's)."""
    script = load_script("scripted_reference")
    out = tmp_path / "reference.md"
    args = ["--episodes", "4", "--objects", "egg", "--tasks", "full", "--out", str(out)]
    assert script.main(args) == 0
    text = out.read_text()
    assert "env version v1 ({'model': 'exact'" in text and "'loose'" in text
    assert "held (tight) | reach (tight) | held (loose)" in text
    row = next(line for line in text.splitlines() if line.startswith("| full | egg | 4 |"))
    cells = row.split("|")[4:10]
    held_env, _, held_tight, _, held_loose, _ = (float(c) for c in cells)
    assert held_env == held_tight <= held_loose  # v1's own tolerances are the tight tier
