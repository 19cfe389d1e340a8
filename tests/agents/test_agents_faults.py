"""Fault injection on train.py (issue 16): nothing already written is lost, errors name the cause.

Repeated runs, two concurrent runs, a failed resume, SIGINT/SIGTERM to a training
subprocess, a full disk (a write raising ENOSPC), partial checkpoints, own-scan paths, late
validation, unsafe output names, pickle-free VecNormalize statistics and ``--set``.
Budgets are tiny (Pendulum-v1, a few hundred env steps) so the module runs in seconds.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents import artifacts
from agents.callbacks import read_best_score
from agents.config import EVAL_KEYS, EvalSettings, load_config, object_label, parse_config
from agents.envs import allowed_env_kwargs, make_vec_env, wrap_normalize
from agents.training import default_run_dir
from rolling_env.errors import (
    ArtifactWriteError,
    CheckpointError,
    ConfigError,
    RunDirectoryError,
)

pytestmark = pytest.mark.fault  # the fault-run findings: `pytest -m fault`

REPO = Path(__file__).resolve().parents[2]
QUIET = ["--no-progress", "--no-final-eval"]


def snapshot(run: Path) -> dict[str, bytes]:
    """Every file of a run directory (relative path -> bytes)."""
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


def csv_steps(run: Path) -> list[int]:
    with (run / "evaluations.csv").open() as handle:
        return [int(r["timesteps"]) for r in csv.DictReader(handle)]


def train_subprocess(config: Path, run: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    command = [sys.executable, str(REPO / "train.py"), "--config", str(config)]
    return subprocess.Popen(
        [*command, "--run-dir", str(run), *QUIET, *extra],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(condition, process: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if process.poll() is not None:
            raise AssertionError(f"training ended early: {process.communicate()}")
        if time.monotonic() > deadline:
            process.kill()
            raise AssertionError("timed out waiting for the training subprocess")
        time.sleep(0.05)


def has_rows(run: Path, n: int):
    return lambda: (run / "evaluations.csv").is_file() and len(csv_steps(run)) >= n


# ------------------------------------------------------------------ 1. repeated runs
def test_a_repeated_run_is_refused_and_overwrite_or_suffix_are_explicit(
    train_main, tiny_config, tmp_path, capsys
):
    config = tiny_config(tmp_path)
    run = tmp_path / "run"
    args = ["--config", str(config), "--run-dir", str(run), *QUIET]
    assert train_main(args) == 0
    before = snapshot(run)
    assert train_main(args) == 2
    err = capsys.readouterr().err
    assert "already holds a finished run" in err and "--overwrite" in err
    assert snapshot(run) == before  # nothing replaced, nothing appended

    assert train_main([*args, "--new-run-dir"]) == 0
    assert f"writing this run to {run}-2" in capsys.readouterr().out
    assert snapshot(run) == before and (run.parent / "run-2" / "final_model.zip").is_file()

    # --overwrite removes the old run's files first: no stale checkpoints, one curve from 0
    assert train_main([*args, "--overwrite", "--total-timesteps", "256"]) == 0
    assert csv_steps(run) == [0, 256]
    names = {p.name for p in (run / "checkpoints").iterdir()}
    assert not any("512" in name for name in names), names
    assert json.loads((run / "training_summary.json").read_text())["env_steps"] == 256


# --------------------------------------------------------------- concurrent runs, lock
def test_a_second_run_on_a_directory_in_use_is_refused(train_main, tiny_config, tmp_path, capsys):
    config = tiny_config(tmp_path, hyperparams={"n_timesteps": 100_000})
    run = tmp_path / "run"
    first = train_subprocess(config, run)
    try:
        wait_for(has_rows(run, 1), first)
        assert train_main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 2
        err = capsys.readouterr().err
        assert f"in use by process {first.pid}" in err and ".train.lock" in err
    finally:
        first.send_signal(signal.SIGTERM)
        _, stderr = first.communicate(timeout=60)
    # SIGTERM (as sent by a job scheduler) stops cleanly with a final checkpoint
    assert first.returncode == 128 + signal.SIGTERM, stderr
    assert "training interrupted by SIGTERM" in stderr and "Traceback" not in stderr
    checkpoint = Path(stderr.split("resume with: python train.py --resume ")[1].split()[0])
    assert artifacts.latest_checkpoint(run) == checkpoint
    steps = csv_steps(run)
    assert steps == sorted(set(steps))  # one writer: increasing, no interleaved rows
    assert not (run / artifacts.LOCK_FILE).exists()


def test_a_stale_lock_of_a_dead_process_is_taken_over(train_main, tiny_config, tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    run = tmp_path / "run"
    run.mkdir()
    lock = {"pid": dead.pid, "host": socket.gethostname(), "started_utc": "then"}
    (run / artifacts.LOCK_FILE).write_text(json.dumps(lock))
    config = tiny_config(tmp_path, hyperparams={"n_timesteps": 256})
    with pytest.warns(UserWarning, match=f"stale lock .* of process {dead.pid}"):
        assert train_main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 0
    assert (run / "final_model.zip").is_file() and not (run / artifacts.LOCK_FILE).exists()


# ------------------------------------------------------------------ 2. failed resume
def test_a_failed_resume_leaves_config_yaml_untouched(train_main, tiny_config, tmp_path, capsys):
    config = tiny_config(tmp_path)
    run = tmp_path / "run"
    assert train_main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 0
    before = snapshot(run)
    checkpoint = run / "checkpoints" / "rl_model_256_steps.zip"

    sac = tiny_config(tmp_path, name="sac", algo="sac", hyperparams={"n_timesteps": 512})
    sac_raw = yaml.safe_load(sac.read_text())
    for key in ("n_steps", "n_epochs"):
        sac_raw["hyperparams"].pop(key)
    sac.write_text(yaml.safe_dump(sac_raw))
    assert train_main(["--resume", str(checkpoint), "--config", str(sac), *QUIET]) == 2
    err = capsys.readouterr().err
    assert "was trained with PPO but the configuration says algo: sac" in err
    assert snapshot(run) == before

    truncated = run / "checkpoints" / "rl_model_9999_steps.zip"
    truncated.write_bytes(checkpoint.read_bytes()[:1000])
    assert train_main(["--resume", str(truncated), *QUIET]) == 2
    err = capsys.readouterr().err
    assert "rl_model_9999_steps.zip" in err and "truncated or corrupt" in err
    assert (run / "config.yaml").read_bytes() == before["config.yaml"]


# ------------------------------------------------------------------ 3. SIGINT / SIGTERM
def test_sigint_saves_a_checkpoint_and_the_resume_is_consistent(
    train_main, tiny_config, tmp_path, capsys
):
    signal_number = signal.SIGINT
    config = tiny_config(tmp_path, hyperparams={"n_timesteps": 100_000})
    run = tmp_path / "run"
    process = train_subprocess(config, run, "--seed", "3")
    wait_for(has_rows(run, 2), process)
    process.send_signal(signal_number)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signal_number, stderr
    assert "Traceback" not in stderr
    assert f"training interrupted by {signal.Signals(signal_number).name}" in stderr
    command = stderr.split("resume with: ")[1].strip().split()
    assert command[:3] == ["python", "train.py", "--resume"] and command[-2:] == ["--seed", "3"]
    checkpoint = Path(command[3])
    artifacts.check_model_file(checkpoint)
    meta = artifacts.checkpoint_metadata(checkpoint)
    assert meta["seed"] == 3 and meta["algo"] == "ppo" and meta["wall_time_s"] > 0
    summary = json.loads((run / "training_summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["env_steps"] == meta["env_steps"]
    assert train_main(["evaluate", "--model", str(run)]) == 2  # no final model yet
    assert f"evaluate a checkpoint instead: --model {checkpoint}" in capsys.readouterr().err

    # resume: an (artificially) excellent best model must survive, the curve continues
    (run / "best_model.json").write_text(
        json.dumps({"timesteps": 0, "success_rate": 0.0, "return_mean": 1e9})
    )
    best_before = (run / "best_model.zip").read_bytes()
    rows_before = list(csv.DictReader((run / "evaluations.csv").open()))
    steps = meta["env_steps"]
    resume = [*command[2:], "--total-timesteps", str(steps + 512), *QUIET]
    assert train_main(resume) == 0
    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    timesteps = [int(r["timesteps"]) for r in rows]
    assert timesteps == sorted(set(timesteps)) and timesteps[-1] == steps + 512
    kept = [r for r in rows_before if int(r["timesteps"]) <= steps]
    assert rows[: len(kept)] == kept  # earlier rows unchanged
    walls = [float(r["wall_time_s"]) for r in rows]
    assert walls == sorted(walls) and walls[len(kept)] >= float(kept[-1]["wall_time_s"])
    assert (run / "best_model.zip").read_bytes() == best_before
    assert read_best_score(run / "best_model.zip") == (0.0, 1e9)
    summary = json.loads((run / "training_summary.json").read_text())
    assert summary["status"] == "finished" and summary["wall_time_total_s"] > meta["wall_time_s"]
    if len(kept) < len(rows_before):  # rows after the checkpoint are kept in a copy
        copy = run / f"evaluations_before_resume_{steps}.csv"
        assert list(csv.DictReader(copy.open())) == rows_before
    capsys.readouterr()


# --------------------------------------------------------- 4. full disk, partial files
def test_a_full_disk_during_a_checkpoint_loses_nothing(
    train_main, tiny_config, tmp_path, monkeypatch, capsys
):
    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc to name the file being written")
    config = tiny_config(tmp_path, hyperparams={"n_timesteps": 768})
    run = tmp_path / "run"
    real_writestr = zipfile.ZipFile.writestr

    def writestr(self, name, data, *args, **kwargs):
        target = os.readlink(f"/proc/self/fd/{self.fp.fileno()}")
        if ".rl_model_512_steps.zip" in target and name == "_stable_baselines3_version":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # after data + weights
        return real_writestr(self, name, data, *args, **kwargs)

    monkeypatch.setattr(zipfile.ZipFile, "writestr", writestr)
    assert train_main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 2
    err = capsys.readouterr().err
    assert "rl_model_512_steps.zip" in err and "No space left on device" in err
    assert "the last complete checkpoint is" in err and "rl_model_256_steps.zip" in err
    files = [p.name for p in (run / "checkpoints").iterdir()]
    assert not [n for n in files if n.startswith(".")], files  # no temporary file left
    assert "rl_model_512_steps.zip" not in files
    assert artifacts.latest_checkpoint(run) == run / "checkpoints" / "rl_model_256_steps.zip"
    assert (run / "config.yaml").is_file() and csv_steps(run) == [0, 256]

    monkeypatch.undo()
    assert train_main(["--resume", str(run), *QUIET]) == 0
    assert json.loads((run / "training_summary.json").read_text())["env_steps"] == 768
    assert csv_steps(run) == [0, 256, 512, 768]


def test_atomic_write_keeps_the_old_file_when_a_write_fails(tmp_path):
    path = tmp_path / "evaluations.csv"
    path.write_text("old complete content\n")

    def half_then_full_disk(handle):
        handle.write(b"new partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(ArtifactWriteError, match=r"evaluations.csv.*No space left on device"):
        artifacts.atomic_write(path, half_then_full_disk)
    assert path.read_text() == "old complete content\n"
    assert [p.name for p in tmp_path.iterdir()] == ["evaluations.csv"]


def test_latest_checkpoint_skips_partial_and_unreadable_files(
    train_main, tiny_config, tmp_path, capsys
):
    config = tiny_config(tmp_path)
    run = tmp_path / "run"
    assert train_main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 0
    folder = run / "checkpoints"
    good = folder / "rl_model_512_steps.zip"
    (folder / "rl_model_9000_steps.zip").write_bytes(good.read_bytes()[:-300])  # truncated
    (folder / "rl_model_8000_steps.zip").write_bytes(b"")  # 0 bytes
    flipped = bytearray(good.read_bytes())
    flipped[len(flipped) // 3] ^= 0xFF  # a flipped byte inside a member: bad CRC
    (folder / "rl_model_7000_steps.zip").write_bytes(bytes(flipped))
    import shutil

    shutil.copy(good, folder / "rl_model_6000_steps.zip")  # complete zip, no metadata
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert artifacts.latest_checkpoint(run) == good
    text = " ".join(str(w.message) for w in caught)
    for steps in (9000, 8000, 7000, 6000):
        assert f"rl_model_{steps}_steps.zip" in text
    with pytest.raises(CheckpointError, match=r"rl_model_7000_steps.zip"):
        artifacts.check_model_file(folder / "rl_model_7000_steps.zip")
    capsys.readouterr()


def test_truncated_statistics_name_the_file(tiny_config, tmp_path, train_main):
    config_path = tiny_config(tmp_path)
    run = tmp_path / "run"
    assert train_main(["--config", str(config_path), "--run-dir", str(run), *QUIET]) == 0
    config = load_config(config_path)
    stats = run / "final_model_vecnormalize.pkl"
    stats_json = artifacts.stats_json_path_for(stats)
    stats_json.write_text(stats_json.read_text()[:50])
    venv = make_vec_env(config.env_id, config.env_kwargs, 1, seed=0)
    with pytest.raises(CheckpointError, match=r"final_model_vecnormalize.json.*not a readable"):
        wrap_normalize(venv, {}, gamma=0.99, stats_path=stats, training=False)
    stats_json.unlink()
    stats.write_bytes(stats.read_bytes()[:40])
    with (
        pytest.raises(CheckpointError, match=r"final_model_vecnormalize.pkl.*truncated"),
        pytest.warns(UserWarning, match="pickle"),
    ):
        wrap_normalize(venv, {}, gamma=0.99, stats_path=stats, training=False, trust_pickle=True)


# -------------------------------------------------------------- 7. own-scan paths
def test_run_names_come_from_the_object_and_never_nest(tmp_path):
    raw = {"algo": "ppo", "env": {"id": "RollingContact-v0"}}
    cases = {
        "carrot": "carrot",
        "/data/scans/Scan 01.npy": "Scan_01",
        "scans/part.ply": "part",
        "./carrot": "file-carrot",
        "../x/egg.npy": "file-egg",
    }
    for name, label in cases.items():
        assert object_label(name, "X") == label
        config = parse_config(raw, name="ppo", object_name=name)
        assert default_run_dir(config, 2) == Path("runs") / "ppo" / label / "seed2"


@pytest.mark.usefixtures("need_rolling_env")
def test_own_scan_training_with_absolute_and_relative_paths(
    train_main, tmp_path, monkeypatch, capsys
):
    from rolling_env.geometry.objects import builtin_object

    scans = tmp_path / "scans"
    scans.mkdir()
    np.save(scans / "scan.npy", builtin_object("egg", seed=3, n_points=8000).points)
    raw = yaml.safe_load((REPO / "configs" / "quickstart.yaml").read_text())
    raw["hyperparams"].update(n_envs=4, n_timesteps=256, n_steps=64, batch_size=128, n_epochs=1)
    raw["eval"] = {"eval_freq": 0, "checkpoint_freq": 0, "n_final_eval_episodes": 2}
    config = tmp_path / "qs.yaml"
    config.write_text(yaml.safe_dump(raw))
    monkeypatch.chdir(tmp_path)
    assert train_main(["--config", str(config), "--object", str(scans / "scan.npy"), *QUIET]) == 0
    run = tmp_path / "runs" / "qs" / "scan" / "seed0"
    saved = yaml.safe_load((run / "config.yaml").read_text())
    assert saved["env"]["kwargs"]["object"] == str((scans / "scan.npy").resolve())
    args = ["--config", str(config), "--object", "scans/scan.npy", "--seed", "1", "--no-progress"]
    assert train_main(args) == 0
    assert (tmp_path / "runs" / "qs" / "scan" / "seed1" / "final_model.zip").is_file()
    assert not (tmp_path / "runs" / "qs" / "scans").exists()
    capsys.readouterr()
    # the run evaluates from any working directory (the object path is absolute)
    monkeypatch.chdir(REPO)
    model = str(run / "final_model.zip")
    args = ["evaluate", "--model", model, "--n-episodes", "2", "--output-dir", str(tmp_path)]
    assert train_main([*args, "--objects", str(scans / "scan.npy")]) == 0
    assert "| " + str(scans / "scan.npy") + " | 2 |" in (tmp_path / "evaluation.md").read_text()


# ---------------------------------------------------------- 12. validation up front
def _record_calls(monkeypatch, *targets):
    """Wrap each ``(module, name)`` function so that its calls are recorded (and still made);
    returns the list of names called, in order."""
    calls: list[str] = []

    def recording(name, function):
        def wrapper(*args, **kwargs):
            calls.append(name)
            return function(*args, **kwargs)

        return wrapper

    for module, name in targets:
        monkeypatch.setattr(module, name, recording(name, getattr(module, name)))
    return calls


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {
                "env": {"id": "RollingContact-v0"},
                "eval": {"eval_objects": ["carrot", "carot"]},
            },
            "'carot' is not a built-in object.*Did you mean 'carrot'",
        ),
        (
            {"env": {"id": "RollingContact-v0", "kwargs": {"sphere_radus": 0.01}}},
            "unknown key 'sphere_radus' in env.kwargs.*Did you mean 'sphere_radius'.*task",
        ),
        ({"hyperparams": {"n_timesteps": float("inf")}}, "n_timesteps must be a finite integer"),
        ({"hyperparams": {"n_timesteps": float("nan")}}, "n_timesteps must be a finite integer"),
    ],
)
def test_bad_settings_fail_before_anything_is_written(
    changes, message, train_main, tiny_config, tmp_path, capsys, monkeypatch
):
    import agents.training
    import rolling_env.envs.config

    if "env" in changes:
        changes["hyperparams"] = {"normalize": False}
    config = tiny_config(tmp_path, **changes)
    run = tmp_path / "run"
    # no fitting (every env resolves its object here, memoised or not), no envs, no model
    calls = _record_calls(
        monkeypatch,
        (rolling_env.envs.config, "resolve_object"),
        (agents.training, "make_vec_env"),
        (agents.training, "build_model"),
    )
    assert train_main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 2
    assert calls == []
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert "np.float64" not in err and not run.exists()


def test_unknown_env_kwargs_list_the_allowed_ones_and_those_are_accepted():
    from rolling_env.envs.arguments import EnvArguments

    allowed = allowed_env_kwargs("RollingContact-v0")
    assert set(EnvArguments.__dataclass_fields__) - {"render_mode"} <= set(allowed)
    assert "terminate_on_success" in allowed
    assert "terminate_on_success" not in allowed_env_kwargs("RollingContactGoal-v0")
    assert allowed_env_kwargs("Pendulum-v1") == ("g", "max_episode_steps")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seed", "-1"], "the seed must be >= 0, got -1"),
        (["--seed", str(2**40)], "the seed must be <= 2147483647, got 1099511627776"),
        (["--total-timesteps", "inf"], "must be a finite integer"),
        (["--total-timesteps", "nan"], "must be a finite integer"),
        (["--n-envs", "0"], "must be >= 1, got 0"),
    ],
)
def test_bad_command_line_numbers(args, message, train_main, tiny_config, tmp_path, capsys):
    config = tiny_config(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        train_main(["--config", str(config), "--run-dir", str(tmp_path / "run"), *args])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_bad_paths_name_the_problem(train_main, tiny_config, tmp_path, capsys):
    config = tiny_config(tmp_path)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    cases = [
        (["--config", str(config), "--run-dir", str(a_file)], "is a file, not a directory"),
        (["--config", str(binary)], "is not a text file"),
        (["--config", str(tmp_path)], "is a directory, not a YAML file"),
        (["--config", str(config), "--object", "carot"], "Did you mean 'carrot'"),
        (["--resume", str(tmp_path)], "no complete checkpoint"),
    ]
    for args, message in cases:
        assert train_main([*args, *QUIET]) == 2, args
        assert message in capsys.readouterr().err, args
    assert a_file.read_text() == "x"


def test_evaluate_counts_are_checked(train_main, capsys):
    for flag in ("--n-envs", "--n-episodes"):
        with pytest.raises(SystemExit) as exit_info:
            train_main(["evaluate", "--random", flag, "0"])
        assert exit_info.value.code == 2
        assert "must be >= 1, got 0" in capsys.readouterr().err


# --------------------------------------------------------------------- 13. security
def test_output_names_never_leave_the_output_directory(train_main, tiny_config, tmp_path, capsys):
    config = tiny_config(tmp_path)
    out = tmp_path / "a" / "b"
    for stem in ("../../x", "/tmp/x", "..", ".hidden", ""):
        args = ["evaluate", "--random", "--config", str(config), "--output-dir", str(out)]
        assert train_main([*args, "--stem", stem, "--n-episodes", "1"]) == 2
        assert "--stem must be a plain file name" in capsys.readouterr().err
    assert not list(tmp_path.rglob("x.json")) and not out.exists()


def test_vecnormalize_statistics_are_stored_without_pickle_and_preferred(
    train_main, tiny_config, tmp_path, capsys
):
    config_path = tiny_config(tmp_path)
    run = tmp_path / "run"
    assert train_main(["--config", str(config_path), "--run-dir", str(run), *QUIET]) == 0
    config = load_config(config_path)
    stats = run / "final_model_vecnormalize.pkl"
    venv = make_vec_env(config.env_id, config.env_kwargs, 1, seed=0)
    with pytest.warns(UserWarning, match="pickle"):
        from_pickle = wrap_normalize(
            venv,
            {},
            gamma=0.99,
            stats_path=_without_json(stats, tmp_path),
            training=False,
            trust_pickle=True,
        )
    from_json = wrap_normalize(venv, {}, gamma=0.99, stats_path=stats, training=False)
    obs = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    np.testing.assert_array_equal(from_json.normalize_obs(obs), from_pickle.normalize_obs(obs))
    assert from_json.obs_rms.count == from_pickle.obs_rms.count
    assert from_json.clip_obs == from_pickle.clip_obs and from_json.gamma == from_pickle.gamma
    # evaluation never unpickles the statistics when the JSON exists
    stats.write_bytes(b"not a pickle: loading this file would fail")
    args = ["evaluate", "--model", str(run), "--n-episodes", "2"]  # a run dir: its final model
    assert train_main([*args, "--output-dir", str(tmp_path / "ev")]) == 0
    capsys.readouterr()
    for name in (
        "best_model_vecnormalize.json",
        "checkpoints/rl_model_vecnormalize_256_steps.json",
    ):
        assert json.loads((run / name).read_text())["format"] == "rolling-env-vecnormalize"


def _without_json(stats: Path, tmp_path: Path) -> Path:
    """A copy of the pickle alone (no JSON twin next to it)."""
    folder = tmp_path / "pickle_only"
    folder.mkdir()
    copy = folder / stats.name
    copy.write_bytes(stats.read_bytes())
    return copy


# ------------------------------------------------------ issue 10: eval keys, once
def test_eval_keys_come_from_the_dataclass():
    import dataclasses

    assert tuple(f.name for f in dataclasses.fields(EvalSettings)) == EVAL_KEYS
    raw = {"algo": "ppo", "env": {"id": "Pendulum-v1"}}
    config = parse_config(raw)
    assert tuple(config.to_dict()["eval"]) == EVAL_KEYS
    with pytest.raises(ConfigError, match=r"eval\.deterministic must be true or false"):
        parse_config({**raw, "eval": {"deterministic": "yes"}})
    with pytest.raises(ConfigError, match=r"eval\.eval_freq must be >= 0"):
        parse_config({**raw, "eval": {"eval_freq": -1}})


# ---------------------------------------------------------- issue 14: --set overrides
def test_set_overrides_are_typed_validated_and_win(
    train_module, train_main, tiny_config, tmp_path, capsys
):
    raw = yaml.safe_load(tiny_config(tmp_path).read_text())
    raw["env"] = {"id": "RollingContact-v0", "kwargs": {"task": "object"}}
    raw["objects"] = {"egg": {"hyperparams": {"learning_rate": 1.0e-3}}}
    config_path = tmp_path / "roll.yaml"
    config_path.write_text(yaml.safe_dump(raw))
    module = train_module
    config = load_config(config_path, object_name="egg")
    settings = ["hyperparams.learning_rate=3e-4", "env.kwargs.sphere_radius=0.015"]
    changed = module.with_overrides(config, ["slip=true"], settings)
    assert changed.algo_kwargs["learning_rate"] == 3e-4  # beats objects.egg
    assert changed.env_kwargs == {
        "task": "object",
        "object": "egg",
        "sphere_radius": 0.015,
        "slip": True,
    }
    bad = [
        (["hyperparams.learnin_rate=1e-3"], "Did you mean 'learning_rate'"),
        (["hyperparams.n_envs=0"], "n_envs must be >= 1"),
        (["algo.x=1"], "algo is 'ppo', not a section"),
        (["hyperparams"], "--set expects SECTION.KEY=VALUE"),
        (["objects.egg.algo=sac"], "per-object sections are selected by --object"),
        (["eval.n_eval_episodes=[1"], "not valid YAML"),
    ]
    for assignments, message in bad:
        with pytest.raises(ConfigError, match=re.escape(message)):
            module.with_overrides(config, (), assignments)
    # on the command line, with an unknown env kwarg: exit 2 before anything is written
    run = tmp_path / "run"
    args = ["--config", str(config_path), "--run-dir", str(run), *QUIET]
    assert train_main([*args, "--set", "env.kwargs.radius=0.02"]) == 2
    assert "unknown key 'radius' in env.kwargs" in capsys.readouterr().err
    assert not run.exists()


def test_the_lock_is_exclusive_without_hard_links(tmp_path, monkeypatch):
    def no_links(*_args):
        raise PermissionError(errno.EPERM, "hard links not supported")

    monkeypatch.setattr(os, "link", no_links)
    with artifacts.locked(tmp_path / "run") as lock:
        assert json.loads(lock.path.read_text())["pid"] == os.getpid()
        with pytest.raises(RunDirectoryError, match=f"in use by process {os.getpid()}"):
            artifacts.RunLock(tmp_path / "run").acquire()
    assert not (tmp_path / "run" / artifacts.LOCK_FILE).exists()
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == []  # no temporary files


def test_a_filesystem_without_flock_is_named(tmp_path, monkeypatch):
    import fcntl

    def no_flock(*_args):
        raise OSError(errno.ENOSYS, "Function not implemented")

    monkeypatch.setattr(fcntl, "flock", no_flock)
    with pytest.raises(RunDirectoryError, match=r"cannot lock run directory .*\.train\.lock"):
        artifacts.RunLock(tmp_path / "run").acquire()


_CONTENDER = """
import json, os, sys, time, warnings
from agents.artifacts import RunLock
from rolling_env.errors import RunDirectoryError
run, taken, overlaps = sys.argv[1], 0, 0
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    for _ in range(400):
        lock = RunLock(run)
        try:
            lock.acquire()
        except RunDirectoryError:
            continue
        taken += 1
        try:
            os.close(os.open(os.path.join(run, "inside"), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            overlaps += 1
        else:
            time.sleep(0.0005)
            os.unlink(os.path.join(run, "inside"))
        lock.release()
print(json.dumps([taken, overlaps, len(caught)]))
"""


def test_contending_processes_never_hold_the_lock_together(tmp_path):
    # the lock file is unlinked while held (release): a contender that opened it before must
    # not hold the unlinked inode while the releaser locks a new file (filelock retries); two
    # processes are enough for that race (each import of agents costs seconds)
    run = tmp_path / "run"
    run.mkdir()
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CONTENDER, str(run)], stdout=subprocess.PIPE, env=env
        )
        for _ in range(2)
    ]
    results = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert sum(r[0] for r in results) > 0, results
    assert all(r[1] == 0 for r in results), f"two holders at once: {results}"
    assert all(r[2] == 0 for r in results), f"a live holder's lock was called stale: {results}"
    assert sorted(p.name for p in run.iterdir()) == []


def test_a_lock_file_of_another_host_is_never_taken_over(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    lock = {"pid": 1, "host": "elsewhere.example", "started_utc": "then"}
    (run / artifacts.LOCK_FILE).write_text(json.dumps(lock))
    with pytest.raises(
        RunDirectoryError, match=r"in use by process 1 on elsewhere\.example .*never taken over"
    ):
        artifacts.RunLock(run).acquire()
    assert json.loads((run / artifacts.LOCK_FILE).read_text()) == lock  # left as it was


def test_a_released_lock_can_be_taken_again_without_a_warning(tmp_path, recwarn):
    for _ in range(2):
        with artifacts.locked(tmp_path / "run"):
            pass
    assert not recwarn.list and not (tmp_path / "run" / artifacts.LOCK_FILE).exists()


def test_a_truncated_replay_buffer_is_named_on_resume(train_main, tiny_config, tmp_path, capsys):
    hyper = {"n_timesteps": 512, "learning_starts": 1000, "buffer_size": 1000}  # no updates
    config = tiny_config(tmp_path, name="sac", algo="sac", hyperparams=hyper)
    raw = yaml.safe_load(config.read_text())
    for key in ("n_steps", "n_epochs"):
        raw["hyperparams"].pop(key)
    config.write_text(yaml.safe_dump(raw))
    run = tmp_path / "run"
    assert train_main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 0
    buffer = run / "checkpoints" / "rl_model_replay_buffer_256_steps.pkl"
    buffer.write_bytes(buffer.read_bytes()[:100])
    before = snapshot(run)
    checkpoint = run / "checkpoints" / "rl_model_256_steps.zip"
    assert train_main(["--resume", str(checkpoint), *QUIET]) == 2
    err = capsys.readouterr().err
    assert "rl_model_replay_buffer_256_steps.pkl" in err and "truncated" in err
    assert snapshot(run) == before
    meta = artifacts.checkpoint_metadata(run / "final_model.zip")
    assert meta["algo"] == "sac" and meta["env_steps"] == 512


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "TinyGoal-v0"])
def test_vecnormalize_json_round_trip_matches_the_pickle(env_id, tmp_path):
    """Box and Dict observations: the JSON twin normalises exactly like SB3's pickle."""
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env(env_id, {}, 2, seed=0), gamma=0.9, clip_obs=5.0)
    venv.reset()
    rng = np.random.default_rng(1)
    for _ in range(30):
        venv.step(rng.uniform(-1, 1, (2, *venv.action_space.shape)).astype(np.float32))
    stats = tmp_path / "x_vecnormalize.pkl"
    artifacts.save_vecnormalize(venv, stats)
    fresh = make_vec_env(env_id, {}, 1, seed=0)
    from_json = wrap_normalize(fresh, {}, gamma=0.5, stats_path=stats, training=False)
    with pytest.warns(UserWarning, match="pickle"):
        from_pickle = wrap_normalize(
            fresh,
            {},
            gamma=0.5,
            stats_path=_without_json(stats, tmp_path),
            training=False,
            trust_pickle=True,
        )
    obs = fresh.reset()
    a, b = from_json.normalize_obs(obs), from_pickle.normalize_obs(obs)
    for key in a if isinstance(a, dict) else [None]:
        left, right = (a[key], b[key]) if key else (a, b)
        np.testing.assert_array_equal(left, right)
    assert from_json.gamma == from_pickle.gamma == 0.9 and from_json.clip_obs == 5.0
    assert from_json.ret_rms.var == from_pickle.ret_rms.var
    # statistics of another env are refused with the project's message
    other = make_vec_env("Pendulum-v1" if env_id != "Pendulum-v1" else "TinyGoal-v0", {}, 1, seed=0)
    with pytest.raises(ConfigError, match="do not fit this env"):
        wrap_normalize(other, {}, gamma=0.5, stats_path=stats, training=False)


@pytest.mark.parametrize("n_signals", [1, 2])
def test_train_api_raises_training_interrupted(n_signals, tiny_config, tmp_path, monkeypatch):
    """In-process (the Python API): one SIGINT saves a checkpoint at the current step, a
    second one stops at once and points at the latest periodic checkpoint."""
    import threading

    from agents.callbacks import StopOnFlag
    from agents.training import TrainingInterrupted, train

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers need the main thread")
    real_on_step = StopOnFlag._on_step

    def on_step(self):
        if self.num_timesteps == 300:
            for _ in range(n_signals):
                os.kill(os.getpid(), signal.SIGINT)
        return real_on_step(self)

    monkeypatch.setattr(StopOnFlag, "_on_step", on_step)
    config = load_config(tiny_config(tmp_path, hyperparams={"n_timesteps": 2048}))
    run = tmp_path / "run"
    handler_before = signal.getsignal(signal.SIGINT)
    with pytest.raises(TrainingInterrupted) as info:
        train(config, seed=0, run_dir=run, progress_bar=False, final_eval=False)
    expected = 300 if n_signals == 1 else 256  # the periodic checkpoint before the signals
    assert info.value.checkpoint == artifacts.checkpoint_path(run, expected)
    assert info.value.exit_code == 130 and "--resume" in info.value.resume_command
    assert artifacts.latest_checkpoint(run) == info.value.checkpoint
    assert signal.getsignal(signal.SIGINT) is handler_before  # handlers restored


# ------------------------------------------- issue 25: the second fault run's findings
@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """One finished tiny PPO run (normalised, checkpoints at 256 and 512), trained once."""
    import importlib.util

    from tests.agents.conftest import write_tiny_config

    folder = tmp_path_factory.mktemp("trained")
    spec = importlib.util.spec_from_file_location("train_cli_25", REPO / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    run = folder / "run"
    config = write_tiny_config(folder)
    assert module.main(["--config", str(config), "--run-dir", str(run), *QUIET]) == 0
    return run


def _copy_run(run: Path, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(run, tmp_path / "run"))


class _Payload:
    """A pickle that, when loaded, creates a directory: proof that loading ran its code."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def test_item1_a_smuggled_pickle_never_runs(trained_run, tmp_path, train_main, capsys):
    import pickle

    run = _copy_run(trained_run, tmp_path)
    marker = tmp_path / "payload-ran"
    genuine = (run / "final_model_vecnormalize.pkl").read_bytes()
    (run / "final_model_vecnormalize.json").unlink()
    (run / "final_model_vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    args = ["evaluate", "--model", str(run / "final_model.zip"), "--n-episodes", "1"]
    args += ["--output-dir", str(tmp_path / "ev")]
    assert train_main(args) == 2
    err = capsys.readouterr().err
    assert "refusing to load the VecNormalize statistics" in err and "--trust-pickle" in err
    assert "can run any code" in err and not marker.exists()
    # --trust-pickle reads a (genuine) pickle, with a warning that names the risk
    (run / "final_model_vecnormalize.pkl").write_bytes(genuine)
    with pytest.warns(UserWarning, match="can run any code"):
        assert train_main([*args, "--trust-pickle"]) == 0
    capsys.readouterr()
    # the model zip (cloudpickled objects inside) must match the SHA-256 saved with it
    stats_json = "final_model_vecnormalize.json"
    (run / stats_json).write_bytes((trained_run / stats_json).read_bytes())
    model = run / "final_model.zip"
    with zipfile.ZipFile(model) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    members["data"] = members["data"] + b" "
    with zipfile.ZipFile(model, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    assert train_main(args) == 2
    assert "differs from the one recorded when it was saved" in capsys.readouterr().err
    meta = json.loads((run / "final_model.json").read_text())
    meta.pop("sha256")
    (run / "final_model.json").write_text(json.dumps(meta))
    assert train_main(args) == 2
    assert "no SHA-256 recorded at save time" in capsys.readouterr().err
    buffer = run / "checkpoints" / "rl_model_replay_buffer_256_steps.pkl"
    buffer.write_bytes(pickle.dumps(_Payload(marker)))
    from rolling_env.errors import UntrustedFileError

    with pytest.raises(UntrustedFileError, match=r"rl_model_replay_buffer_256_steps\.pkl"):
        artifacts.check_unpickle_allowed(
            buffer, run / "checkpoints" / "rl_model_256_steps.zip", trust_pickle=False
        )
    assert not marker.exists()


#: Calls that unpickle (or may): receiver.attribute, or a bare name.
_UNPICKLING = {
    ("pickle", "load"),
    ("pickle", "loads"),
    ("cloudpickle", "loads"),
    ("torch", "load"),
    ("th", "load"),
    ("VecNormalize", "load"),
    ("cls", "load"),
    ("algorithm_class(algo)", "load"),
    (None, "load_from_zip_file"),
    ("model", "load_replay_buffer"),
}


def test_item1_every_unpickling_call_is_behind_a_digest_or_the_flag():
    """A static scan of the package: each call that unpickles sits in a function that checks
    a recorded digest (``check_unpickle_allowed``) or the explicit ``trust_pickle`` flag;
    np.load always passes allow_pickle=False."""
    import ast

    files = [*REPO.glob("agents/*.py"), *REPO.glob("rolling_env/**/*.py"), REPO / "train.py"]
    found = []
    for path in files:
        source = path.read_text()
        if not any(name in source for _, name in _UNPICKLING) and "np.load" not in source:
            continue
        lines = source.splitlines()
        for function in ast.walk(ast.parse(source)):
            if not isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            body = "\n".join(lines[function.lineno - 1 : function.end_lineno])
            for node in ast.walk(function):
                if not isinstance(node, ast.Call):
                    continue
                func = node.func
                if isinstance(func, ast.Attribute):
                    key = (ast.unparse(func.value), func.attr)
                elif isinstance(func, ast.Name):
                    key = (None, func.id)
                else:
                    continue
                where = f"{path.relative_to(REPO)}:{node.lineno} {key}"
                if key[1] == "load" and key[0] in ("np", "numpy"):
                    keywords = {k.arg: ast.unparse(k.value) for k in node.keywords}
                    assert keywords.get("allow_pickle") == "False", where
                if key in _UNPICKLING and not (
                    path.name == "fitted_surface.py" and key == ("cls", "load")
                ):
                    found.append(where)
                    assert "check_unpickle_allowed" in body or "trust_pickle" in body, where
    assert len(found) >= 4, found  # the scan sees the SB3 loads, the buffer and the stats


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(clip_obs="nan"), r"clip_obs must be in \(0.0, 1000000000.0\]"),
        (lambda d: d.update(clip_obs=-1.0), r"clip_obs must be .*got -1.0"),
        (lambda d: d.update(clip_obs=0), r"clip_obs must be .*got 0"),
        (lambda d: d.update(epsilon=-1e6), r"epsilon must be in \(0.0, 1.0\], got -1000000.0"),
        (lambda d: d["obs_rms"].update(mean=[1e308] * 3), r"obs_rms.mean must be finite"),
        (lambda d: d["obs_rms"].update(var=[1e308] * 3), r"obs_rms.var must be finite"),
        (lambda d: d["obs_rms"].update(var=[-1.0] * 3), r"obs_rms.var must be >= 0"),
        (lambda d: d.update(gamma=5), r"gamma must be in \[0.0, 1.0\], got 5"),
        (lambda d: d.update(version=99), r"version must be 1 \(the only version"),
        (lambda d: d["obs_rms"].update(mean=["a", "b", "c"]), r"obs_rms.mean must be finite"),
        (lambda d: d.pop("ret_rms"), r"has no 'ret_rms'"),
        (lambda d: d.pop("obs_rms"), r"has no 'obs_rms'"),
        (lambda d: d["ret_rms"].update(count=0), r"ret_rms.count must be .*got 0"),
        (lambda d: d.update(norm_obs="yes"), r"norm_obs must be .*got 'yes'"),
    ],
)
def test_item2_crafted_statistics_json_is_a_named_error(change, message):
    from stable_baselines3.common.vec_env import VecNormalize

    from rolling_env.errors import StatisticsFileError

    venv = VecNormalize(make_vec_env("Pendulum-v1", {}, 1, seed=0))
    data = json.loads(json.dumps(artifacts.vecnormalize_to_dict(venv)))
    artifacts.vecnormalize_from_dict(data, make_vec_env("Pendulum-v1", {}, 1, seed=0), "'x'")
    change(data)
    with pytest.raises(StatisticsFileError, match=message):
        artifacts.vecnormalize_from_dict(data, make_vec_env("Pendulum-v1", {}, 1, seed=0), "'x'")


def test_item3_a_resume_on_another_env_is_refused(
    trained_run, tmp_path, train_main, tiny_config, capsys
):
    import gymnasium as gym

    from agents.training import check_resume_env
    from rolling_env.errors import EnvMismatchError

    if "PendulumAlias-v1" not in gym.registry:  # the same env under another id
        gym.register(
            "PendulumAlias-v1",
            entry_point=gym.spec("Pendulum-v1").entry_point,
            max_episode_steps=200,
        )
    run = _copy_run(trained_run, tmp_path)
    checkpoint = run / "checkpoints" / "rl_model_256_steps.zip"
    env = artifacts.checkpoint_metadata(checkpoint)["env"]
    assert env == {
        "id": "Pendulum-v1",
        "version": 1,
        "observation_space": ["Box", [3], "float32"],
        "action_space": ["Box", [1], "float32"],
    }
    other = tiny_config(tmp_path, name="alias", env={"id": "PendulumAlias-v1"})
    before = snapshot(run)
    assert train_main(["--resume", str(checkpoint), "--config", str(other), *QUIET]) == 2
    err = capsys.readouterr().err
    assert "was trained on 'Pendulum-v1' (version 1) but the configuration names " in err
    assert "'PendulumAlias-v1'" in err and "--allow-env-mismatch" in err
    assert snapshot(run) == before
    with pytest.warns(UserWarning, match="--allow-env-mismatch: .* resuming anyway"):
        args = ["--resume", str(checkpoint), "--config", str(other), "--allow-env-mismatch"]
        # no steps left to train: the checks, the load and the final save are what runs
        assert train_main([*args, "--total-timesteps", "256", *QUIET]) == 0
    capsys.readouterr()
    # the case: a v1 checkpoint and a configuration naming v0 (no env is built)
    meta = artifacts.checkpoint_metadata(checkpoint)
    meta["env"] = {**meta["env"], "id": "RollingContact-v1"}
    artifacts.write_json(artifacts.metadata_path_for(checkpoint), meta)
    v0 = parse_config({"algo": "ppo", "env": {"id": "RollingContact-v0"}})
    with pytest.raises(EnvMismatchError, match=r"'RollingContact-v1' \(version 1\).*-v0"):
        check_resume_env(checkpoint, v0)


class _Result:
    def __init__(self, metrics, error=None, config=None):
        self.metrics, self.error, self.config = metrics, error, config


def test_item4_a_sweep_that_can_never_run_is_refused_and_unfinished_trials_shown(
    tiny_config, tmp_path, monkeypatch
):
    from agents import sweep as sweep_module

    def no_ray():
        raise AssertionError("Ray must not start for a sweep that cannot run")

    monkeypatch.setattr(sweep_module, "_import_ray", no_ray)
    body = {"experiments": [{"config": str(tiny_config(tmp_path))}], "cpus_per_trial": 4}
    sweep = sweep_module.parse_sweep(body, source="s.yaml")
    with pytest.raises(ConfigError, match=r"cpus_per_trial: 4 but this machine's Ray has 2 CPU"):
        sweep_module.run_sweep(sweep, out=tmp_path / "sw", num_cpus=2)
    assert not (tmp_path / "sw").exists()
    # Ctrl-C: Tune returns trials that never reported; they are "unfinished", not finished
    grid = [
        _Result({"key": "default/tiny/Pendulum-v1/seed0", "success_rate": 0.5}),
        _Result({}, config={"trial": {"key": "default/tiny/Pendulum-v1/seed1"}}),
    ]
    rows = sweep_module.result_rows(grid)
    assert [(r["key"], r["status"]) for r in rows] == [
        ("default/tiny/Pendulum-v1/seed0", "finished"),
        ("default/tiny/Pendulum-v1/seed1", "unfinished"),
    ]
    line = sweep_module.summary_line(rows, 1.0, tmp_path)
    assert line.startswith("1 of 2 trials finished") and "1 unfinished" in line
    assert "| default/tiny/Pendulum-v1/seed1 | unfinished |" in sweep_module.results_markdown(rows)


def test_item5_sweeps_validate_every_trial_and_their_size_up_front(
    tiny_config, tmp_path, monkeypatch, train_main, capsys
):
    from agents import sweep as sweep_module

    rolling = tiny_config(
        tmp_path,
        name="roll",
        env={"id": "RollingContact-v1", "kwargs": {"task": "object"}},
        hyperparams={"normalize": False},
    )
    body = {"experiments": [{"config": str(rolling)}]}
    body["experiments"][0]["grid"] = {"env.kwargs.sphere_radius": [0.01, -1]}
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(body))
    assert train_main(["sweep", "--config", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert "sphere_radius': -1}" in err and "sphere_radius must be a finite number > 0" in err
    # a grid too large to run is refused before any trial is validated
    calls = _record_calls(monkeypatch, (sweep_module, "_resolve_trial"))
    tiny = str(tiny_config(tmp_path))
    huge = {
        "config": tiny,
        "grid": {"hyperparams.learning_rate": [1e-4 + i * 1e-9 for i in range(20_000)]},
    }
    with pytest.raises(ConfigError, match=r"expand to 20000 trials, more than max_trials = 1000"):
        sweep_module.parse_sweep({"experiments": [huge]}, source="huge.yaml")
    assert calls == []
    small = {"config": tiny, "seeds": [0, 1, 2]}
    with pytest.raises(ConfigError, match="set max_trials: 3"):
        sweep_module.parse_sweep({"experiments": [small], "max_trials": 2}, source="s")
    assert len(sweep_module.parse_sweep({"experiments": [small], "max_trials": 3}).trials) == 3
    # storage that cannot be created: a named error, before Ray
    monkeypatch.setattr(sweep_module, "_import_ray", lambda: pytest.fail("Ray started"))
    sweep = sweep_module.parse_sweep({"experiments": [small], "storage": "/proc/nope"})
    with pytest.raises(RunDirectoryError, match=r"'/proc/nope/sweep' cannot be created"):
        sweep_module.run_sweep(sweep, num_cpus=1)


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("hyperparams.clip_range=-0.2", r"clip_range must be a number in \(0, 1\]"),
        ("hyperparams.ent_coef=-5", r"ent_coef must be in >= 0.0, got -5"),
        ("hyperparams.ent_coef=auto", r"ent_coef must be a number, got 'auto'"),
        ("hyperparams.normalize_advantage=maybe", r"normalize_advantage must be true or false"),
        ("hyperparams.policy_kwargs.ortho_init=notabool", r"ortho_init must be true or false"),
        ("hyperparams.policy_kwargs.optimizer_kwargs={eps: -1}", r"eps must be in \(0.0, 1.0\]"),
        ("hyperparams.policy_kwargs.log_std_init=1e6", r"log_std_init must be in \[-20.0, 5.0\]"),
        ("hyperparams.learning_rate=1e308", r"learning_rate must be a number in \(0, 1\]"),
        ("hyperparams.policy_kwargs.optimizer_class=torch.optim.SGDX", r"optimizer_class must"),
        ("hyperparams.policy_kwargs.optimizer_kwargs={epz: 1}", r"unknown key 'epz'"),
    ],
)
def test_item8_hyperparameters_are_typed_and_ranged(
    setting, message, train_module, tiny_config, tmp_path
):
    config = load_config(tiny_config(tmp_path))
    with pytest.raises(ConfigError, match=message):
        train_module.with_overrides(config, (), [setting])


def test_item8_an_optimizer_class_is_read_by_name(train_module, tiny_config, tmp_path):
    import torch

    from agents.models import build_model

    config = load_config(tiny_config(tmp_path))
    settings = [
        "hyperparams.policy_kwargs.optimizer_class=torch.optim.SGD",
        "hyperparams.policy_kwargs.optimizer_kwargs={momentum: 0.9}",
    ]
    config = train_module.with_overrides(config, (), settings)
    venv = make_vec_env("Pendulum-v1", {}, 1, seed=0)
    model = build_model(config, venv, seed=0)
    assert isinstance(model.policy.optimizer, torch.optim.SGD)
    assert model.policy.optimizer.defaults["momentum"] == 0.9


def test_item11_close_grid_values_bool_step_counts_and_stale_temporaries(
    trained_run, tiny_config, tmp_path, train_main, capsys
):
    import tempfile

    from agents.sweep import parse_sweep

    tiny = str(tiny_config(tmp_path))
    grid = {"hyperparams.learning_rate": [0.001, 0.0010000001]}
    trials = parse_sweep({"experiments": [{"config": tiny, "grid": grid}]}).trials
    assert len({t["key"] for t in trials}) == 2
    assert "learning_rate-0.001/" in trials[0]["key"]  # labels unchanged where :g is exact
    # max_episode_steps: true is no step count (gymnasium would truncate after 1 step)
    args = ["--config", tiny, "--run-dir", str(tmp_path / "r"), *QUIET]
    assert train_main([*args, "--set", "env.kwargs.max_episode_steps=true"]) == 2
    assert "max_episode_steps must be an integer >= 1 or null, got True" in capsys.readouterr().err
    # temporaries a kill -9 left (atomic_write's own mkstemp pattern) go on the next resume
    run = _copy_run(trained_run, tmp_path)
    left = []
    for folder, name in ((run, "evaluations.csv"), (run / "checkpoints", "rl_model_512_steps.zip")):
        fd, leftover = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
        os.close(fd)
        left.append(Path(leftover))
    user_file = run / ".my_notes.tmp"  # not the project's pattern: kept
    user_file.write_text("mine")
    resume = ["--resume", str(run), "--total-timesteps", "768", *QUIET]
    assert train_main(resume) == 0
    assert not any(p.exists() for p in left) and user_file.exists()
    # ... and on the next write of the same file once they are old (a young one may be live)
    target = tmp_path / "out.json"
    fd, old = tempfile.mkstemp(prefix=".out.json.", suffix=".tmp", dir=tmp_path)
    os.close(fd)
    fd, young = tempfile.mkstemp(prefix=".out.json.", suffix=".tmp", dir=tmp_path)
    os.close(fd)
    past = time.time() - 2 * artifacts.STALE_TEMPORARY_SECONDS
    os.utime(old, (past, past))
    artifacts.write_json(target, {"a": 1})
    assert not Path(old).exists() and Path(young).exists()
    capsys.readouterr()
