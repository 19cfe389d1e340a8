"""End-to-end training on the real env: a fast CLI round trip and the slow quickstart check."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import yaml

from agents.config import load_config
from agents.evaluation import RandomPolicy
from agents.training import evaluate_policy_on_objects, train

REPO = Path(__file__).resolve().parents[2]
QUICKSTART = REPO / "configs" / "quickstart.yaml"


@pytest.mark.usefixtures("need_rolling_env")
def test_cli_on_the_rolling_contact_env(tmp_path, capsys):
    """Tiny budget: all artefacts, final evaluation on the three objects, evaluate entry."""
    raw = yaml.safe_load(QUICKSTART.read_text())
    raw["hyperparams"].update(n_envs=8, n_timesteps=1024, n_steps=64, batch_size=256, n_epochs=1)
    raw["eval"] = {
        "eval_freq": 512,
        "n_eval_episodes": 4,
        "n_eval_envs": 4,
        "n_final_eval_episodes": 4,
        "checkpoint_freq": 512,
    }
    config_path = tmp_path / "tiny_quickstart.yaml"
    config_path.write_text(yaml.safe_dump(raw))
    spec = importlib.util.spec_from_file_location("train_cli_rolling", REPO / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    run = tmp_path / "run"
    args = ["--config", str(config_path), "--object", "egg", "--run-dir", str(run)]
    assert module.main([*args, "--no-progress"]) == 0
    final = json.loads((run / "eval_final.json").read_text())["results"]
    assert set(final) == {"carrot", "banana", "egg"}
    for summary in final.values():
        assert summary["n_episodes"] == 4
        assert 0.0 <= summary["final_distance_mean"] < 1.0
    out = tmp_path / "eval"
    args = ["evaluate", "--model", str(run / "final_model.zip"), "--objects", "banana"]
    assert module.main([*args, "--n-episodes", "3", "--output-dir", str(out)]) == 0
    assert "| banana | 3 |" in (out / "evaluation.md").read_text()
    # a policy trained on the Box "object" task cannot be evaluated on the "contacts" task
    args = ["evaluate", "--model", str(run / "final_model.zip"), "--env-kwarg", "task=contacts"]
    assert module.main([*args, "--n-episodes", "2", "--output-dir", str(out)]) == 2
    assert "do not fit this env" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.usefixtures("need_rolling_env")
def test_quickstart_beats_random_by_a_clear_margin(tmp_path):
    config = load_config(QUICKSTART)
    result = train(config, seed=0, run_dir=tmp_path / "quickstart", progress_bar=False)
    trained = result.final_eval["carrot"]["success_rate"]
    random = evaluate_policy_on_objects(
        lambda venv: RandomPolicy(venv.action_space, seed=0),
        config,
        objects=["carrot"],
        n_episodes=100,
        seed=1_000_000,
    )["carrot"]["success_rate"]
    assert trained >= 0.8, trained
    assert trained >= random + 0.5, (trained, random)


@pytest.mark.usefixtures("need_rolling_env")
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--object", "mango"], "'mango'"),
        (["--env-kwarg", "task=juggle"], "task"),
        (["--env-kwarg", "sphere_radius=-1"], "sphere_radius"),
        (["--env-kwarg", "nonsense"], "--env-kwarg expects KEY=VALUE"),
    ],
)
def test_bad_env_arguments_fail_before_any_file_is_written(tmp_path, capsys, args, message):
    spec = importlib.util.spec_from_file_location("train_cli_bad", REPO / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    run = tmp_path / "run"
    assert module.main(["--config", str(QUICKSTART), "--run-dir", str(run), *args]) == 2
    assert message in capsys.readouterr().err
    assert not run.exists()
