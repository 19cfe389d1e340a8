"""The train.py command line: training artefacts, resume, evaluate, errors."""

from __future__ import annotations

import csv
import json

import pytest

TINY_GOAL_ID = "TinyGoal-v0"  # registered by conftest.py


@pytest.fixture
def write_config(tiny_config):
    return tiny_config


def test_train_resume_and_evaluate(train_main, write_config, tmp_path, capsys):
    config = write_config(tmp_path)
    run = tmp_path / "run"
    assert train_main(["--config", str(config), "--run-dir", str(run), "--no-progress"]) == 0
    for name in (
        "config.yaml",
        "final_model.zip",
        "final_model_vecnormalize.pkl",
        "best_model.zip",
        "checkpoints/rl_model_256_steps.zip",
        "checkpoints/rl_model_vecnormalize_256_steps.pkl",
        "evaluations.csv",
        "logs/progress.csv",
        "training_summary.json",
        "eval_final.json",
        "eval_final.md",
    ):
        assert (run / name).is_file(), name
    assert list((run / "logs").glob("events.out.tfevents.*")), "no TensorBoard events"
    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [0, 256, 512]
    summary = json.loads((run / "training_summary.json").read_text())
    assert summary["env_steps"] == 512 and summary["wall_time_s"] > 0

    checkpoint = run / "checkpoints" / "rl_model_256_steps.zip"
    assert (
        train_main(["--resume", str(checkpoint), "--total-timesteps", "768", "--no-progress"]) == 0
    )
    summary = json.loads((run / "training_summary.json").read_text())
    assert summary["env_steps"] == 768 and summary["resumed_from"] == str(checkpoint)
    # the curve continues from the checkpoint: the abandoned row at 512 is replaced (and
    # kept in a copy), the row at 256 is not evaluated twice
    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    assert [int(r["timesteps"]) for r in rows] == [0, 256, 512, 768]
    backup = run / "evaluations_before_resume_256.csv"
    assert [int(r["timesteps"]) for r in csv.DictReader(backup.open())] == [0, 256, 512]

    out = tmp_path / "eval"
    args = ["evaluate", "--model", str(run / "final_model.zip"), "--n-episodes", "3"]
    assert train_main([*args, "--output-dir", str(out)]) == 0
    result = json.loads((out / "evaluation.json").read_text())
    assert result["results"]["Pendulum-v1"]["n_episodes"] == 3
    assert "| Pendulum-v1 | 3 |" in (out / "evaluation.md").read_text()
    capsys.readouterr()


def test_random_policy_and_video_on_a_goal_env(train_main, write_config, tmp_path):
    config = write_config(tmp_path, env={"id": TINY_GOAL_ID})
    out = tmp_path / "random"
    args = ["evaluate", "--random", "--config", str(config), "--n-episodes", "2"]
    assert train_main([*args, "--output-dir", str(out), "--video"]) == 0
    assert (out / "evaluation.json").is_file()
    videos = list(out.glob("video_*"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["evaluate", "--model", "no/such/model.zip"], "model file 'no/such/model.zip' does not"),
        (["--config", "no/such.yaml"], "configuration file 'no/such.yaml' does not exist"),
        (["--resume", "no/ckpt.zip"], "model file 'no/ckpt.zip' does not exist"),
    ],
)
def test_bad_paths_give_clear_errors(train_main, args, message, capsys):
    assert train_main(args) == 2
    assert message in capsys.readouterr().err


def test_bad_config_gives_a_clear_error(train_main, write_config, tmp_path, capsys):
    config = write_config(tmp_path, algo="dqn")
    assert train_main(["--config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "unknown algorithm 'dqn'" in err and "ppo" in err


def test_model_without_its_config(train_main, tmp_path, capsys):
    model = tmp_path / "lonely.zip"
    model.write_bytes(b"not a model")
    assert train_main(["evaluate", "--model", str(model)]) == 2
    assert "no config.yaml found" in capsys.readouterr().err
