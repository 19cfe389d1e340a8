"""The scripts under scripts/: the scripted-reference runner."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_scripted_reference_tolerances_and_a_small_run(tmp_path):
    """within_tolerances checks exactly the task's terms at the given tolerances (the sphere
    one in radians: distance / R_s); the script runs a tiny v1 grid and writes its table."""
    script = load_script("scripted_reference")
    tol = script.Tolerances(object_m=0.005, sphere_rad=0.3, spin_rad=0.2)
    rs = 0.01
    info = {"distance_object": 0.005, "distance_sphere": 0.003, "spin_error": 0.2}
    assert all(script.within_tolerances(info, task, rs, tol) for task in script.TASKS)
    far = [
        ({**info, "distance_object": 0.0051}, ("object", "contacts", "full")),
        ({**info, "distance_sphere": 0.0031}, ("contacts", "full")),
        ({**info, "spin_error": 0.21}, ("full",)),
    ]
    for bad, failing in far:
        for task in script.TASKS:
            assert script.within_tolerances(bad, task, rs, tol) == (task not in failing)
    # R_s scales the sphere tolerance: 3.1 mm is 0.155 rad on a 20 mm sphere
    assert script.within_tolerances(far[1][0], "full", 0.02, tol)
    out = tmp_path / "reference.md"
    args = ["--episodes", "4", "--objects", "egg", "--tasks", "full", "--out", str(out)]
    assert script.main([*args, "--spin-tol", "0.1"]) == 0
    text = out.read_text()
    assert "env version v1 ({'model': 'exact'" in text and "0.1 rad spin" in text
    assert "| full | egg | 4 |" in text
    with pytest.raises(SystemExit):
        script.main([*args, "--object-tol", "0"])
