"""The result scripts: learning-curve plot and results tables (of a grid or sweep directory)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def fake_run(root: Path, task: str, config: str, obj: str, seed: int, success: list[float]):
    run = root / task / config / obj / f"seed{seed}"
    run.mkdir(parents=True)
    kwargs = {"object": obj, "task": task}
    (run / "config.yaml").write_text(
        yaml.safe_dump({"name": config, "algo": "ppo", "env": {"id": "X", "kwargs": kwargs}})
    )
    rows = ["timesteps,wall_time_s,success_rate,final_distance_mean,return_mean,length_mean"]
    rows += [f"{1000 * i},{i},{s},0.01,-1,10" for i, s in enumerate(success)]
    (run / "evaluations.csv").write_text("\n".join(rows) + "\n")
    summary = {"seed": seed, "env_steps": 1000 * (len(success) - 1), "wall_time_s": 10.0}
    summary["env_id"] = "RollingContact-v0"
    summary["steps_per_s"] = 100.0
    (run / "training_summary.json").write_text(json.dumps(summary))
    results = {
        o: {"success_rate": success[-1] if o == obj else 0.5, "final_distance_mean": 0.01}
        for o in ("carrot", "banana", "egg")
    }
    (run / "eval_final.json").write_text(json.dumps({"results": results}))
    return run


def test_learning_curves_average_seeds_and_draw_a_png(tmp_path):
    plot = load_script("plot_learning_curves")
    a = fake_run(tmp_path, "object", "ppo", "egg", 0, [0.0, 0.5, 1.0])
    b = fake_run(tmp_path, "object", "ppo", "egg", 1, [0.0, 0.3, 0.6, 0.9])
    grid, mean, std = plot.aggregate(
        [plot.read_curve(a, "success_rate"), plot.read_curve(b, "success_rate")]
    )
    np.testing.assert_allclose(grid, [0, 1000, 2000])  # up to the shortest run
    np.testing.assert_allclose(mean, [0.0, 0.4, 0.8])
    np.testing.assert_allclose(std, [0.0, 0.1, 0.2])
    out = plot.plot([tmp_path], tmp_path / "curves.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit, match="no run directories"):
        plot.plot([tmp_path / "empty"], tmp_path / "none.png")


def test_results_tables(tmp_path):
    tables = load_script("make_results_table")
    fake_run(tmp_path, "object", "ppo", "egg", 0, [0.0, 1.0])
    fake_run(tmp_path, "object", "ppo", "egg", 1, [0.0, 0.8])
    baseline = tmp_path / "object" / "scripted"
    baseline.mkdir(parents=True)
    results = {o: {"success_rate": 1.0, "final_distance_mean": 0.009} for o in tables.OBJECTS}
    (baseline / "evaluation.json").write_text(json.dumps({"results": results}))
    text = tables.tables(tmp_path)
    assert "| ppo (Box) | — (n=0) | — | — (n=0) | — | 0.90 ± 0.10 (n=2) | 10.00 ± 0.00 |" in text
    assert "| scripted (Box) | 1.00 | 9.00 | 1.00 | 9.00 | 1.00 | 9.00 |" in text
    assert "| egg | 0.50 ± 0.00 | 0.50 ± 0.00 | 0.90 ± 0.10 |" in text
    assert "| banana | not run | not run | not run |" in text


def test_results_tables_of_a_sweep_directory(tmp_path):
    """A ``train.py sweep`` directory: runs under runs/, whole-trial walls from results.json."""
    tables = load_script("make_results_table")
    fake_run(tmp_path / "runs", "object", "ppo", "egg", 0, [0.0, 1.0])
    rows = [{"key": "object/ppo/egg/seed0", "status": "finished", "trial_wall_time_s": 42.0}]
    (tmp_path / "results.json").write_text(json.dumps(rows))
    text = tables.tables(tmp_path)
    assert "| ppo | egg | 1 (0) | 1000 | 10 | 42 | 100 |" in text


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
    assert "env version v1 ({'model': 'exact'})" in text and "0.1 rad spin" in text
    assert "| full | egg | 4 |" in text
    with pytest.raises(SystemExit):
        script.main([*args, "--object-tol", "0"])
