"""Sweeps (agents/sweep.py, ``train.py sweep``): the sweep-file format and its errors, the
trial plan, and real Ray Tune runs: a local 2-trial grid, an Optuna search, a two-node local
cluster (trials placed on both nodes) and a resume after the driver is killed with SIGKILL.

The Ray tests skip when Ray Tune is not installed (``pip install -e ".[sweep]"``). Every Ray
process a test starts is found by its own temporary directory (which every Ray process of a
session names on its command line) and ended by process id in the teardown, so a test never
touches another Ray on the machine.
"""

from __future__ import annotations

import contextlib
import copy
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

from agents import artifacts
from agents.sweep import load_sweep, parse_sweep, plan_trials, variant_label
from rolling_env.errors import ConfigError, RunDirectoryError

REPO = Path(__file__).resolve().parents[2]
HAVE_RAY = importlib.util.find_spec("ray") is not None and importlib.util.find_spec("optuna")
needs_ray = pytest.mark.skipif(
    not HAVE_RAY, reason='Ray Tune / Optuna not installed (pip install -e ".[sweep]")'
)

#: A few hundred env steps per trial: 256 PPO steps on Pendulum, checkpoints every 128.
TINY = {"hyperparams": {"n_timesteps": 256}, "eval": {"eval_freq": 0, "checkpoint_freq": 128}}


@pytest.fixture
def tiny_path(tmp_path, tiny_config):
    return tiny_config(tmp_path, **TINY)


def write_sweep(folder: Path, body: dict, name: str = "sweep") -> Path:
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def grid_body(tiny_path: Path, **extra) -> dict:
    return {"experiments": [{"config": str(tiny_path), "seeds": [0, 1]}], **extra}


# --- the file format (no Ray) ----------------------------------------------------------


def test_plan_is_the_cross_product_with_overrides_applied(tiny_path):
    trials = plan_trials(
        [
            {
                "config": str(tiny_path),
                "seeds": [0, 1],
                "set": {"hyperparams.n_epochs": 2},
                "grid": {"hyperparams.learning_rate": [3e-4, "1e-3"], "hyperparams.gamma": [0.9]},
            }
        ],
        "test",
    )
    assert len(trials) == 4
    assert [t["seed"] for t in trials] == [0, 1, 0, 1]
    keys = {t["key"] for t in trials}
    assert "default/tiny_learning_rate-0.0003_gamma-0.9/Pendulum-v1/seed1" in keys
    assert len(keys) == 4
    for trial in trials:
        hyper = trial["config"]["hyperparams"]
        assert hyper["n_epochs"] == 2 and hyper["gamma"] == 0.9
        assert hyper["learning_rate"] == trial["varied"]["hyperparams.learning_rate"]
        assert hyper["n_timesteps"] == 256  # the config file's own values are kept
    assert {t["config"]["hyperparams"]["learning_rate"] for t in trials} == {3e-4, 1e-3}
    assert variant_label("ppo", {}) == "ppo"


def test_shipped_baselines_sweep_ports_the_grid():
    """configs/sweeps/baselines.yaml: the grid of RESULTS.md (ppo 300k/600k, sac_her 25k/40k
    on two tasks, 3 objects x 3 seeds) plus the scripted and random baselines per task."""
    sweep = load_sweep(REPO / "configs" / "sweeps" / "baselines.yaml")
    train = [t for t in sweep.trials if t["kind"] == "train"]
    assert len(train) == 2 * 2 * 3 * 3
    steps = {(t["name"], t["task"]): t["config"]["hyperparams"]["n_timesteps"] for t in train}
    assert steps == {
        ("ppo", "object"): 300_000,
        ("ppo", "contacts"): 600_000,
        ("sac_her", "object"): 25_000,
        ("sac_her", "contacts"): 40_000,
    }
    baselines = {t["key"] for t in sweep.trials if t["kind"] == "baseline"}
    smoke = load_sweep(REPO / "configs" / "sweeps" / "smoke.yaml")
    assert len(smoke.trials) == 30
    assert {t["config"]["hyperparams"]["n_timesteps"] for t in smoke.trials} == {2048}
    assert baselines == {
        f"{task}/{p}" for task in ("object", "contacts") for p in ("scripted", "random")
    }


def _experiment(**entry) -> dict:
    return {"experiments": [{"config": "TINY", **entry}]}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"experimentz": []}, "unknown key 'experimentz'.*Did you mean 'experiments'"),
        ({"search": "bayes"}, "search 'bayes' is not one of grid, optuna"),
        ({"metric": "reward"}, "metric 'reward' is not one of"),
        ({"mode": "up"}, "mode 'up'"),
        ({"name": "a/b"}, "name must be a plain directory name"),
        ({"max_concurrent": 0}, "max_concurrent must be >= 1, got 0"),
        ({"cpus_per_trial": -1}, "cpus_per_trial must be a positive number, got -1"),
        ({"final_eval": "yes"}, "final_eval must be true or false"),
        ({"num_samples": 4}, "'num_samples' is only used by search: optuna"),
        ({"experiments": []}, r"experiments must be a non-empty list, got \[\]"),
        ({"experiments": [{"seeds": [0]}]}, r"experiments\[0\] has no 'config'"),
        ({"experiments": [{"config": "nope.yaml"}]}, "'nope.yaml' is no such configuration"),
        (_experiment(seed=[0]), "unknown key 'seed'.*'seeds'"),
        (_experiment(seeds=[-1]), "seeds entry must be >= 0, got -1"),
        (_experiment(seeds=3), "seeds must be a non-empty list, got 3"),
        (_experiment(objects=["carot"]), "'carot' is not a built-in.*'carrot'"),
        (_experiment(set={"lr": 1}), "key 'lr' must be a dotted"),
        (_experiment(set={"hyperparams.gama": 0.9}), "unknown key 'gama'"),
        (
            _experiment(grid={"hyperparams.gamma": [0.9, 1.5]}),
            r"gamma': 1.5}\).*hyperparams.gamma must be in \[0.0, 1.0\], got 1.5",
        ),
        (
            _experiment(grid={"hyperparams.gamma": 0.9}),
            "grid.hyperparams.gamma must be a non-empty list",
        ),
        ({"experiments": [{"config": "TINY"}, {"config": "TINY"}]}, "appears twice"),
        ({"baselines": {"policies": ["oracle"]}}, "policies entry 'oracle' is not supported"),
        (
            {"search": "optuna", "space": {"hyperparams.gamma": {"uniform": [0.9, 0.99]}}},
            "optuna tunes one configuration.*2 trials",
        ),
    ],
)
def test_bad_sweep_files_are_named_config_errors(tmp_path, tiny_path, change, message):
    body = grid_body(tiny_path)
    body.update(copy.deepcopy(change))
    for entry in body.get("experiments", []) if isinstance(body.get("experiments"), list) else []:
        if entry.get("config") == "TINY":
            entry["config"] = str(tiny_path)
    with pytest.raises(ConfigError, match=message):
        load_sweep(write_sweep(tmp_path, body))


@pytest.mark.parametrize(
    ("space", "message"),
    [
        (None, "space must map at least one"),
        ({"hyperparams.gamma": {"normal": [0, 1]}}, "unknown key 'normal'"),
        ({"hyperparams.gamma": {"uniform": [0.99, 0.9]}}, r"needs low < high, got \[0.99, 0.9\]"),
        ({"hyperparams.gamma": {"uniform": [0.9]}}, r"must be \[low, high\]"),
        ({"hyperparams.learning_rate": {"loguniform": [0, 1e-3]}}, "needs low > 0, got 0"),
        ({"hyperparams.n_epochs": {"int": [1.5, 4]}}, "needs integer bounds"),
        (
            {"hyperparams.gamma": {"uniform": [0.9, 1.2]}},
            r"space value \{'hyperparams.gamma': 1.2\}.*\[0.0, 1.0\]",
        ),
        ({"hyperparams.gamma": 0.9}, "must be one distribution"),
    ],
)  # fmt: skip
def test_bad_optuna_spaces_are_named_config_errors(tmp_path, tiny_path, space, message):
    body = {"search": "optuna", "experiments": [{"config": str(tiny_path)}]}
    if space is not None:
        body["space"] = space
    with pytest.raises(ConfigError, match=message):
        load_sweep(write_sweep(tmp_path, body))


def test_unreadable_sweep_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_sweep(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("experiments: [\n")
    with pytest.raises(ConfigError, match="is not valid YAML"):
        load_sweep(bad)
    with pytest.raises(ConfigError, match=r"top level of sweep file.*must be a mapping"):
        parse_sweep([1, 2], source="x")


def test_cli_dry_run_lists_trials_and_refuses_a_second_sweep_in_one_directory(
    tmp_path, tiny_path, train_main, capsys
):
    path = write_sweep(tmp_path, grid_body(tiny_path, storage=str(tmp_path / "out")))
    assert train_main(["sweep", "--config", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "default/tiny/Pendulum-v1/seed1" in out and "2 trials" in out
    (tmp_path / "out" / "sweep" / "tune").mkdir(parents=True)
    assert train_main(["sweep", "--config", str(path)]) == 2
    assert "already holds a sweep; continue it with" in capsys.readouterr().err
    assert train_main(["sweep", "--resume", str(tmp_path / "elsewhere")]) == 2
    assert "not a sweep directory" in capsys.readouterr().err
    with pytest.raises(RunDirectoryError, match="holds no sweep to continue"):
        from agents.sweep import run_sweep

        run_sweep(load_sweep(path), out=tmp_path / "fresh", resume=True)


def test_baseline_trials_evaluate_scripted_and_random_once_per_task(tmp_path, need_rolling_env):
    """The ``baselines`` section: one evaluation per policy and task of the trained trials,
    on the objects trained on and evaluated on (a bank-trained trial's "random" is no
    object), written where agents/results.py reads it (run without Ray)."""
    from agents.sweep import evaluate_baseline

    body = {
        "experiments": [
            {
                "config": "configs/ppo.yaml",
                "objects": ["egg"],
                "set": {"env.kwargs.task": "object", "eval.eval_objects": ["egg"]},
            },
            {
                "config": "configs/ppo_random.yaml",
                "objects": ["random"],
                "set": {"env.kwargs.task": "object", "eval.eval_objects": ["random", "carrot"]},
            },
        ],
        "baselines": {"policies": ["scripted", "random"], "n_episodes": 4},
    }
    sweep = parse_sweep(body, source="test")
    baselines = [t for t in sweep.trials if t["kind"] == "baseline"]
    assert [(t["key"], t["objects"]) for t in baselines] == [
        ("object/scripted", ["egg", "carrot"]),
        ("object/random", ["egg", "carrot"]),
    ]
    baselines = [{**t, "objects": ["egg"]} for t in baselines]  # keep the test short
    metrics = {t["name"]: evaluate_baseline(t, tmp_path / "runs" / t["key"]) for t in baselines}
    report = json.loads((tmp_path / "runs" / "object" / "scripted" / "evaluation.json").read_text())
    assert (
        report["metadata"]["policy"] == "scripted" and report["results"]["egg"]["n_episodes"] == 4
    )
    assert metrics["scripted"]["success_rate/egg"] == report["results"]["egg"]["success_rate"]
    # the model-based controller solves the object task; random actions rarely do
    assert metrics["scripted"]["success_rate/egg"] > metrics["random"]["success_rate/egg"]

    # a grid that adds an object evaluates that one only: the finished results stay as written
    path = tmp_path / "runs" / "object" / "random" / "evaluation.json"
    before = json.loads(path.read_text())["results"]["egg"]
    added = {**baselines[1], "objects": ["egg", "carrot"]}
    metrics = evaluate_baseline(added, tmp_path / "runs" / added["key"])
    report = json.loads(path.read_text())
    assert set(report["results"]) == {"egg", "carrot"}
    assert set(metrics) == {"success_rate/egg", "success_rate/carrot"}
    assert report["results"]["egg"] == before


def test_without_ray_a_sweep_names_the_extra(tmp_path, tiny_path, train_main, capsys, monkeypatch):
    """The file is validated without Ray; running it without Ray names the extra to install."""
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    path = write_sweep(tmp_path, grid_body(tiny_path, storage=str(tmp_path / "out")))
    assert train_main(["sweep", "--config", str(path), "--dry-run"]) == 0
    capsys.readouterr()
    assert train_main(["sweep", "--config", str(path)]) == 2
    assert '-e ".[sweep]"' in capsys.readouterr().err
    assert not (tmp_path / "out" / "sweep" / "tune").exists()


# --- Ray ------------------------------------------------------------------------------


#: Environment variable naming a test's Ray: every process of that Ray inherits it.
MARK = "ROLLING_ENV_TEST_RAY"
#: A loopback address that Ray keeps as the node address (it replaces 127.0.0.1 by the
#: machine's network address).
LOOPBACK = "127.0.0.2"


def _ray_pids(marker: str) -> list[int]:
    """Processes started with ``MARK=marker`` or ``RAY_TMPDIR=marker`` in their environment
    (a test's own Ray: Ray gives its agents a new environment with RAY_TMPDIR in it)."""
    needles = {f"{MARK}={marker}".encode(), f"RAY_TMPDIR={marker}".encode()}
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if needles.intersection(environ):
            pids.append(int(entry.name))
    return pids


def _end_processes(marker: str, timeout_s: float = 20.0) -> list[int]:
    """SIGTERM, then SIGKILL, every process of the test's Ray; return the ones found first."""
    found = _ray_pids(marker)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in _ray_pids(marker):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + timeout_s / 2
        while _ray_pids(marker) and time.monotonic() < deadline:
            time.sleep(0.2)
    return found


@pytest.fixture
def ray_temp_dir():
    """A short Ray temporary directory (socket paths are limited to 107 characters), which
    also marks the test's Ray processes (:data:`MARK`); they are all ended afterwards."""
    folder = tempfile.mkdtemp(prefix="rt", dir="/tmp")
    yield folder
    _end_processes(folder)
    subprocess.run(["rm", "-rf", folder], check=False)


def _ray_env(marker: str) -> dict[str, str]:
    return {
        **os.environ,
        MARK: marker,
        "PYTHONPATH": str(REPO),
        "RAY_TMPDIR": marker,
        "RAY_USAGE_STATS_ENABLED": "0",
    }


@pytest.fixture
def local_ray(ray_temp_dir, monkeypatch):
    """An in-process local Ray with 2 CPUs on loopback, shut down afterwards."""
    import ray

    monkeypatch.setenv(MARK, ray_temp_dir)  # inherited by the Ray processes started here
    monkeypatch.setenv("RAY_TMPDIR", ray_temp_dir)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        _node_ip_address=LOOPBACK,
        _temp_dir=ray_temp_dir,
        object_store_memory=100 * 1024**2,
        runtime_env={"env_vars": {"PYTHONPATH": str(REPO)}},
        log_to_driver=False,
    )
    try:
        yield ray
    finally:
        ray.shutdown()


def _check_run_dirs(rows, sweep_dir: Path) -> None:
    for row in rows:
        run_dir = sweep_dir / "runs" / row["key"]
        assert row["run_dir"] == str(run_dir)
        for name in ("config.yaml", "final_model.zip", "final_model_vecnormalize.json",
                     "eval_final.json", "training_summary.json"):  # fmt: skip
            assert (run_dir / name).is_file(), name
        assert artifacts.latest_checkpoint(run_dir) is not None
        assert artifacts.run_state(run_dir) == "finished"


@needs_ray
def test_local_two_trial_sweep_end_to_end(tmp_path, tiny_path, local_ray):
    """Two trials run in their own worker processes (one CPU each), each writes a complete
    run directory, and the results table (CSV + Markdown) lists both."""
    from agents.sweep import run_sweep

    junk = tmp_path / "junk.npy"  # passes the up-front checks (a file), fails in its trial
    junk.write_text("not a point cloud")
    body = grid_body(tiny_path, storage=str(tmp_path))
    body["experiments"].append(
        {
            "config": "configs/quickstart.yaml",
            "objects": [str(junk)],
            "set": {"hyperparams.n_timesteps": 256, "eval.eval_objects": ["egg"]},
        }
    )
    sweep = load_sweep(write_sweep(tmp_path, body))
    start = time.perf_counter()
    rows = run_sweep(sweep)
    wall = time.perf_counter() - start
    sweep_dir = tmp_path / "sweep"
    failed = rows.pop()  # a failed trial is a row naming its error; the others still ran
    assert failed["status"] == "error" and failed["key"] == "object/quickstart/junk/seed0"
    assert "PointCloudFileError" in failed["error"] and str(junk) in failed["error"]
    assert [r["status"] for r in rows] == ["finished", "finished"]
    assert [r["key"] for r in rows] == [
        "default/tiny/Pendulum-v1/seed0",
        "default/tiny/Pendulum-v1/seed1",
    ]
    assert all(r["env_steps"] == 256 and r["reused"] is False for r in rows)
    first, second = rows
    # one worker process per trial (1 CPU each); whether the two 256-step trials overlap in
    # time depends on the machine's load, so it is not asserted (a timing check failed under
    # load); placement across nodes is the two-node cluster test's
    assert first["pid"] != second["pid"]
    assert first["started_at"] < first["ended_at"] and second["started_at"] < second["ended_at"]
    assert {r["node_ip"] for r in rows} == {LOOPBACK}
    _check_run_dirs(rows, sweep_dir)
    csv_text = (sweep_dir / "results.csv").read_text()
    assert csv_text.splitlines()[0].startswith("key,status,varied,success_rate")
    assert len(csv_text.splitlines()) == 4 and csv_text.splitlines()[0].endswith(",error")
    assert "| default/tiny/Pendulum-v1/seed1 | finished |" in (sweep_dir / "results.md").read_text()
    print(f"2-trial local sweep: {wall:.1f} s")

    # the results module (scripts/make_results.py) reads the runs back from the sweep directory
    from agents.results import load_runs

    runs = load_runs(sweep_dir, sweep.trials)
    assert [(r.label, r.object, r.seed, r.env_steps) for r in runs] == [
        ("tiny", "Pendulum-v1", 0, 256),
        ("tiny", "Pendulum-v1", 1, 256),
    ]
    assert all(r.final["success_rate"] is not None for r in runs)


@needs_ray
def test_optuna_search_through_ray_tune(tmp_path, tiny_path, local_ray):
    """``search: optuna`` samples the space (each trial's config carries its sample) and
    reports the metric of every trial."""
    from agents.sweep import run_sweep

    body = {
        "search": "optuna",
        "num_samples": 2,
        "metric": "return_mean",
        "storage": str(tmp_path),
        "experiments": [{"config": str(tiny_path), "seeds": [3]}],
        "space": {
            "hyperparams.learning_rate": {"loguniform": [1e-4, 1e-2]},
            "hyperparams.n_epochs": {"int": [1, 2]},
        },
    }
    rows = run_sweep(load_sweep(write_sweep(tmp_path, body, name="search")))
    assert [r["status"] for r in rows] == ["finished", "finished"]
    samples = [json.loads(r["varied"]) for r in rows]
    for row, sample in zip(rows, samples):
        assert 1e-4 <= sample["hyperparams.learning_rate"] <= 1e-2
        assert sample["hyperparams.n_epochs"] in (1, 2)
        assert isinstance(row["return_mean"], float)
        config = yaml.safe_load((Path(row["run_dir"]) / "config.yaml").read_text())
        assert config["hyperparams"]["learning_rate"] == sample["hyperparams.learning_rate"]
        assert config["hyperparams"]["n_epochs"] == sample["hyperparams.n_epochs"]
        assert row["key"].endswith("/Pendulum-v1/seed3") and row["trial_id"] in row["key"]
    assert samples[0] != samples[1]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _ray_cli() -> str:
    return str(Path(sys.executable).with_name("ray"))


@needs_ray
@pytest.mark.slow  # two `ray start` nodes: 30-75 s on a loaded 2-core machine
def test_sweep_on_a_two_node_local_cluster(tmp_path, tiny_path, ray_temp_dir):
    """`ray start --head` plus a second `ray start --address` node (1 CPU each, loopback):
    the same 2-trial sweep run with ``address`` places one trial on each node."""
    import ray

    from agents.sweep import run_sweep

    port = _free_port()
    env = _ray_env(ray_temp_dir)
    common = ["--num-cpus", "1", "--node-ip-address", LOOPBACK, "--disable-usage-stats"]
    head = [_ray_cli(), "start", "--head", "--port", str(port), "--include-dashboard=false",
            "--temp-dir", ray_temp_dir, *common]  # fmt: skip
    worker = [_ray_cli(), "start", "--address", f"{LOOPBACK}:{port}", *common]
    try:
        subprocess.run(head, env=env, check=True, capture_output=True, timeout=120)
        subprocess.run(worker, env=env, check=True, capture_output=True, timeout=120)
        sweep = load_sweep(write_sweep(tmp_path, grid_body(tiny_path, storage=str(tmp_path))))
        rows = run_sweep(sweep, address=f"{LOOPBACK}:{port}", node_ip_address=LOOPBACK)
        connected = ray.is_initialized()
    finally:
        if ray.is_initialized():
            ray.shutdown()
        left = _end_processes(ray_temp_dir)  # the two nodes' processes, by pid
    assert not connected  # run_sweep disconnected from the cluster (which keeps running)
    assert left, "the cluster's processes were not found for the teardown"
    assert _ray_pids(ray_temp_dir) == []
    assert [r["status"] for r in rows] == ["finished", "finished"]
    assert len({r["node_id"] for r in rows}) == 2, rows
    assert {r["node_ip"] for r in rows} == {LOOPBACK}
    _check_run_dirs(rows, tmp_path / "sweep")


@needs_ray
@pytest.mark.slow  # two driver start-ups and 3 sequential trials: 1-3 min
def test_resume_after_the_driver_is_killed(tmp_path, tiny_path, ray_temp_dir):
    """A driver (``train.py sweep``) killed with SIGKILL after its first trial finished;
    ``train.py sweep --resume`` completes the rest without re-running the finished trial."""
    body = grid_body(tiny_path, storage=str(tmp_path), max_concurrent=1)
    body["experiments"][0]["seeds"] = [0, 1, 2]
    path = write_sweep(tmp_path, body)
    sweep_dir = tmp_path / "sweep"
    env = _ray_env(ray_temp_dir)
    command = [sys.executable, str(REPO / "train.py"), "sweep"]
    log = (tmp_path / "driver.log").open("w")
    driver = subprocess.Popen([*command, "--config", str(path)], env=env, stdout=log,
                              stderr=subprocess.STDOUT, cwd=tmp_path)  # fmt: skip
    finished: list[Path] = []
    try:
        deadline = time.monotonic() + 240
        while not finished and time.monotonic() < deadline and driver.poll() is None:
            time.sleep(0.2)
            finished = list(sweep_dir.glob("runs/*/*/*/seed*/eval_final.json"))
        assert finished, (tmp_path / "driver.log").read_text()[-3000:]
        driver.send_signal(signal.SIGKILL)
        killed_at = time.time()
        driver.wait(timeout=30)
    finally:
        if driver.poll() is None:
            driver.kill()
        log.close()
    _end_processes(ray_temp_dir)  # the Ray processes that fate-sharing has not ended yet
    first_run = finished[0].parent
    before = {p.name: p.stat().st_mtime_ns for p in first_run.iterdir() if p.is_file()}
    assert (sweep_dir / "results.csv").exists() is False

    resumed = subprocess.run([*command, "--resume", str(sweep_dir)], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=300)  # fmt: skip
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    rows = json.loads((sweep_dir / "results.json").read_text())
    assert [r["status"] for r in rows] == ["finished"] * 3
    assert [r["key"] for r in rows] == [f"default/tiny/Pendulum-v1/seed{s}" for s in range(3)]
    assert {r["node_ip"] for r in rows} == {LOOPBACK}  # train.py's local Ray: loopback
    after = {p.name: p.stat().st_mtime_ns for p in first_run.iterdir() if p.is_file()}
    assert after == before, "the finished trial's run was written again"
    first_row = next(r for r in rows if Path(r["run_dir"]) == first_run)
    # Tune kept the trial's result, or the restarted trial read the finished run back
    assert first_row["ended_at"] < killed_at or first_row["reused"] is True
    _check_run_dirs(rows, sweep_dir)
