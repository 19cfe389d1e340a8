"""The result scripts: learning-curve plot, results tables and the grid's stage syntax."""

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


def test_grid_stage_syntax():
    grid = load_script("run_grid")
    stage = grid.Stage.parse("sac_her:contacts:0,1,2:4e4")
    assert stage == grid.Stage("sac_her", "contacts", (0, 1, 2), 40_000)
    assert grid.Stage.parse("ppo:object:3").total_timesteps is None
    with pytest.raises(Exception, match="CONFIG:TASK:SEEDS"):
        grid.Stage.parse("ppo-object")


def test_grid_retries_replace_the_failed_attempt(tmp_path):
    grid = load_script("run_grid")
    stage = grid.Stage.parse("ppo:object:0:1e3")
    run_dir = tmp_path / "object" / "ppo" / "egg" / "seed0"
    first = grid.train_command(stage, "egg", 0, run_dir)
    assert "--overwrite" not in first and first[-2:] == ["--total-timesteps", "1000"]
    (run_dir / "checkpoints").mkdir(parents=True)  # a failed attempt left files
    assert grid.train_command(stage, "egg", 0, run_dir)[-1] == "--overwrite"
