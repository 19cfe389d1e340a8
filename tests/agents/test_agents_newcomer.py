"""What a newcomer sees from README command 1 (issue 21): the closing summary, the status
lines and an honest progress-bar total, the learning-curve figure, the training object in the
evaluation, resume hints naming the command used, program names, "did you mean"."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import gymnasium as gym
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import DummyVecEnv

from agents import artifacts
from agents.callbacks import planned_steps, read_evaluation_rows
from agents.config import parse_config
from agents.curves import LEARNING_CURVE_FILE
from agents.training import evaluation_objects, resume_command
from rolling_env.__main__ import main as rolling_env_main

REPO = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------ closing summary, curve
def test_a_run_ends_with_what_where_and_how_to_look(train_main, tiny_config, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    run = tmp_path / "run"
    assert train_main(["--config", str(tiny_config(tmp_path)), "--run-dir", str(run)]) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    what = next(line for line in lines if line.startswith("What was trained: PPO (tiny)"))
    assert "Pendulum-v1" in what and "seed 0" in what and "512 env steps" in what
    assert any(line.startswith("Held success: ") for line in lines)
    files = next(line for line in lines if line.startswith("Files: "))
    for name in ("eval_final.md", "final_model.zip", LEARNING_CURVE_FILE):
        assert str(run / name) in files and (run / name).is_file(), name
    look = next(line for line in lines if line.startswith("Look at them: "))
    assert f"python train.py evaluate --model {run / 'final_model.zip'} --video" in look
    # the figure is a PNG drawn from the run's evaluations (0, 256, 512 steps)
    assert (run / LEARNING_CURVE_FILE).read_bytes()[:8] == PNG_MAGIC
    assert [r["timesteps"] for r in read_evaluation_rows(run / "evaluations.csv")] == [
        "0",
        "256",
        "512",
    ]
    # the status lines say what happens before the bar moves; the bar ends at what was trained
    assert "[rolling-env] preparing 2 training envs (Pendulum-v1" in err
    assert "[rolling-env] evaluating the policy before training (2 episodes)" in err
    assert "512/512" in err


@pytest.mark.usefixtures("without_matplotlib")
def test_without_matplotlib_the_curve_is_skipped_with_a_note(
    train_main, tiny_config, tmp_path, capsys
):
    run = tmp_path / "run"
    args = ["--config", str(tiny_config(tmp_path)), "--run-dir", str(run), "--no-progress"]
    assert train_main(args) == 0
    out = capsys.readouterr().out
    assert "no learning_curve.png: it needs matplotlib" in out and "rolling-env[render]" in out
    assert not (run / LEARNING_CURVE_FILE).exists() and (run / "final_model.zip").is_file()


# ------------------------------------------------------------------ progress-bar total
@pytest.mark.parametrize(
    ("algo", "n_envs", "asked"),
    [("ppo", 2, 300), ("ppo", 3, 64 * 3 * 2), ("sac", 3, 10), ("sac", 1, 7)],
)
def test_planned_steps_are_the_steps_sb3_trains(algo, n_envs, asked):
    """The bar's total (planned_steps) against SB3 itself: learn, then count the steps."""
    env = DummyVecEnv([lambda: gym.make("Pendulum-v1")] * n_envs)
    if algo == "ppo":
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    else:
        model = SAC("MlpPolicy", env, learning_starts=1000, buffer_size=1000, seed=0)
    planned = planned_steps(model, asked)
    model.learn(asked)
    assert model.num_timesteps == planned >= asked
    env.close()


# ------------------------------------------------------------------ evaluation objects
def _rolling_config(obj: str, **eval_section: object):
    raw = {
        "algo": "ppo",
        "env": {"id": "RollingContact-v1", "kwargs": {"object": obj, "task": "object"}},
        "hyperparams": {"n_envs": 2, "n_timesteps": 128},
        "eval": dict(eval_section),
    }
    return parse_config(raw, name="t")


def test_the_training_object_is_always_evaluated(tmp_path):
    scan = tmp_path / "scan.obj"
    scan.write_text("v 0 0 0\n")
    assert evaluation_objects(_rolling_config(str(scan))) == [
        str(scan),
        "carrot",
        "banana",
        "egg",
    ]
    assert evaluation_objects(_rolling_config("carrot")) == ["carrot", "banana", "egg"]
    only_egg = _rolling_config("banana", eval_objects=["egg"])
    assert evaluation_objects(only_egg) == ["banana", "egg"]
    assert evaluation_objects(_rolling_config("random-7")) == [
        "random-7",
        "carrot",
        "banana",
        "egg",
    ]
    # a bank of shapes is not one object: its configs list what to evaluate on
    assert evaluation_objects(_rolling_config("random")) == ["carrot", "banana", "egg"]


# ------------------------------------------------------------------ resume hints
def test_resume_hints_name_the_command_used(tiny_config, tmp_path, capsys):
    assert (
        resume_command(Path("r/c.zip"), 3, "rolling-env train")
        == "rolling-env train --resume r/c.zip --seed 3"
    )
    config = tiny_config(tmp_path, hyperparams={"n_timesteps": 1_000_000})
    run = tmp_path / "run"

    def interrupt_after_the_first_evaluations() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if len(read_evaluation_rows(run / "evaluations.csv")) >= 2:
                os.kill(os.getpid(), signal.SIGINT)  # handled by train's signal handler
                return
            time.sleep(0.05)

    thread = threading.Thread(target=interrupt_after_the_first_evaluations, daemon=True)
    thread.start()
    args = ["train", "--config", str(config), "--run-dir", str(run), "--no-progress"]
    assert rolling_env_main(args) == 130
    thread.join()
    err = capsys.readouterr().err
    assert "resume with: rolling-env train --resume " in err and "python train.py" not in err
    # a new run into the unfinished directory is refused with the same command
    assert rolling_env_main(args) == 2
    err = capsys.readouterr().err
    assert "continue it with `rolling-env train --resume " in err
    assert artifacts.latest_checkpoint(run) is not None


# ------------------------------------------------------------------ program names
def test_rolling_env_simulate_help_names_its_command(capsys):
    with pytest.raises(SystemExit) as exit_info:
        rolling_env_main(["simulate", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: rolling-env simulate") and "python -m" not in out


# ------------------------------------------------------------------ did you mean
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--config", "quickstrat"], "Did you mean 'quickstart'?"),
        (["--config", "ppo_contact"], "'ppo_contacts'"),
        (
            ["--config", str(REPO / "configs" / "quickstrat.yaml")],
            f"Did you mean {str(REPO / 'configs' / 'quickstart.yaml')!r}",
        ),
        (["evaluate", "--scripted", "--config", "quickstrat"], "Did you mean 'quickstart'?"),
        (["--config", "quickstart", "--object", "carot"], "Did you mean 'carrot'?"),
    ],
)
def test_a_misspelt_name_gets_a_suggestion(train_main, args, message, capsys):
    assert train_main(args) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err or "is not a built-in object" in err
    assert message in err


def test_held_success_is_explained_with_the_runs_own_tolerances():
    from agents.cli import _held_success_text

    held = _held_success_text(_rolling_config("carrot"))
    assert "the agent must reach the goal and stay" in held
    raw_config = _rolling_config("carrot").to_dict()
    raw_config["env"]["kwargs"].update(terminate_on_success=True, goal_tolerance=0.01)
    reach = _held_success_text(parse_config(raw_config, name="t"))
    assert "goal_tolerance=0.01 m" in reach and "held success equals reach" in reach
