"""Configuration loading and validation (agents/config.py, agents/schedules.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from stable_baselines3.common.utils import LinearSchedule

from agents.config import ALGORITHMS, BUILTIN_OBJECTS, load_config, parse_config
from agents.schedules import parse_schedule
from rolling_env.errors import ConfigError, RollingEnvError

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


def base(**hyperparams) -> dict:
    return {
        "algo": "ppo",
        "env": {"id": "Pendulum-v1"},
        "hyperparams": {"n_envs": 2, "n_timesteps": 1000, **hyperparams},
    }


def test_config_error_is_a_project_value_error():
    assert issubclass(ConfigError, RollingEnvError)
    assert issubclass(ConfigError, ValueError)


@pytest.mark.parametrize("path", sorted(CONFIG_DIR.glob("*.yaml")), ids=lambda p: p.name)
@pytest.mark.parametrize("object_name", BUILTIN_OBJECTS)
def test_every_shipped_config_resolves_for_every_object(path, object_name):
    config = load_config(path, object_name=object_name)
    assert config.algo in ALGORITHMS
    assert config.env_kwargs["object"] == object_name
    assert config.env_id.startswith("RollingContact")
    assert config.n_timesteps > 0


def test_shipped_configs_cover_the_issue():
    names = {p.stem for p in CONFIG_DIR.glob("*.yaml")}
    assert {"ppo", "sac", "td3", "sac_her", "quickstart"} <= names
    her = load_config(CONFIG_DIR / "sac_her.yaml", object_name="carrot")
    assert her.uses_her and her.env_id.startswith("RollingContactGoal")


def test_object_overrides_are_deep_merged():
    raw = base(learning_rate=1e-3)
    raw["env"] = {"id": "RollingContact-v0", "kwargs": {"task": "object", "slip": False}}
    raw["objects"] = {
        "egg": {"hyperparams": {"n_timesteps": 5000}, "env": {"kwargs": {"sphere_radius": 0.02}}}
    }
    egg = parse_config(raw, object_name="egg")
    carrot = parse_config(raw, object_name="carrot")
    assert egg.n_timesteps == 5000 and carrot.n_timesteps == 1000
    assert egg.env_kwargs == {
        "task": "object",
        "slip": False,
        "sphere_radius": 0.02,
        "object": "egg",
    }
    assert egg.algo_kwargs["learning_rate"] == 1e-3


def test_object_specific_id_is_mapped_to_the_generic_one():
    raw = base()
    raw["env"] = {"id": "RollingContactGoal-Carrot-v0"}
    config = parse_config(raw, object_name="banana")
    assert config.env_id == "RollingContactGoal-v0"
    assert config.env_kwargs["object"] == "banana"


def test_command_line_overrides_and_yaml_1_1_numbers():
    raw = base(learning_rate="3e-4", gamma="0.98")
    raw["hyperparams"]["n_timesteps"] = "1.0e5"
    config = parse_config(raw, total_timesteps=None, n_envs=8)
    assert config.n_timesteps == 100_000 and config.n_envs == 8
    assert config.algo_kwargs["learning_rate"] == pytest.approx(3e-4)
    assert parse_config(raw, total_timesteps=777).n_timesteps == 777


def test_round_trip_through_to_dict():
    raw = base(learning_rate="lin_1e-3", policy_kwargs={"net_arch": [8]}, normalize=True)
    config = parse_config(raw, name="x")
    again = parse_config(config.to_dict())
    assert again == config


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda r: r.update(algorithm="ppo"), "unknown key 'algorithm'.*Did you mean 'algo'"),
        (lambda r: r.update(algo="dqn2"), "unknown algorithm 'dqn2'.*ppo.*sac.*td3"),
        (lambda r: r.pop("algo"), "no 'algo'"),
        (lambda r: r["hyperparams"].update(learnin_rate=1e-3), "'learnin_rate'.*'learning_rate'"),
        (lambda r: r["hyperparams"].update(buffer_size=10), "unknown key 'buffer_size'"),
        (lambda r: r["env"].update(kwarg={}), "unknown key 'kwarg' in env.*kwargs"),
        (lambda r: r["env"].pop("id"), "env.id"),
        (lambda r: r["env"].update(vec_env="subproc"), "vec_env 'subproc'.*auto, native, dummy"),
        (lambda r: r.update(eval={"every": 5}), "unknown key 'every' in eval"),
        (lambda r: r.update(eval={"n_eval_episodes": 0}), "n_eval_episodes must be >= 1"),
        (lambda r: r["hyperparams"].update(n_envs=0), "n_envs must be >= 1"),
        (lambda r: r["hyperparams"].update(n_envs=2.5), "n_envs must be an integer"),
        (lambda r: r["hyperparams"].update(policy="CnnPolicyy"), "MlpPolicy.*MultiInputPolicy"),
        (lambda r: r["hyperparams"].update(normalize={"norm_ob": True}), "'norm_ob'.*norm_obs"),
        (lambda r: r["hyperparams"].update(noise_type="normal"), "only used by off-policy"),
        (lambda r: r["hyperparams"].update(learning_rate="cos_1e-3"), "lin_<number>"),
        (lambda r: r["hyperparams"].update(learning_rate=-1.0), "positive"),
        (
            lambda r: r["hyperparams"].update(policy_kwargs={"net_arc": [64]}),
            "'net_arc'.*'net_arch'",
        ),
        (
            lambda r: r["hyperparams"].update(policy_kwargs={"activation_fn": "sigmoid"}),
            "activation_fn 'sigmoid'.*tanh",
        ),
        (
            lambda r: r["hyperparams"].update(policy_kwargs={"net_arch": [64, -1]}),
            "net_arch must be a list of positive",
        ),
        (lambda r: r.update(objects={"egg": {"algo_typo": 1}}), "unknown key 'algo_typo'"),
    ],
)
def test_bad_configs_name_the_key_and_the_allowed_values(mutate, expected):
    raw = base()
    mutate(raw)
    with pytest.raises(ConfigError, match=expected):
        parse_config(raw, object_name="egg" if "objects" in raw else None)


def test_off_policy_specific_errors():
    raw = base(noise_type="gaussian")
    raw["algo"] = "td3"
    with pytest.raises(ConfigError, match=r"noise_type 'gaussian'.*normal, ornstein-uhlenbeck"):
        parse_config(raw)
    raw = base(replay_buffer_class="HerReplayBuffer")
    raw["algo"] = "sac"
    with pytest.raises(ConfigError, match=r"MultiInputPolicy"):
        parse_config(raw)
    raw["hyperparams"]["replay_buffer_class"] = "PrioritizedReplayBuffer"
    with pytest.raises(ConfigError, match=r"'PrioritizedReplayBuffer'.*HerReplayBuffer"):
        parse_config(raw)


def test_object_on_a_non_rolling_env_is_rejected():
    with pytest.raises(ConfigError, match=r"--object 'carrot'.*Pendulum-v1"):
        parse_config(base(), object_name="carrot")


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match=r"does not exist"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("algo: [ppo\n")
    with pytest.raises(ConfigError, match=r"not valid YAML"):
        load_config(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(ConfigError, match=r"must be a mapping"):
        load_config(bad)


def test_schedules():
    assert parse_schedule(3e-4) == pytest.approx(3e-4)
    assert parse_schedule("const_1e-3") == pytest.approx(1e-3)
    schedule = parse_schedule("lin_1e-3")
    assert isinstance(schedule, LinearSchedule)
    assert schedule(1.0) == pytest.approx(1e-3)
    assert schedule(0.5) == pytest.approx(5e-4)
    assert schedule(0.0) == pytest.approx(0.0)
    for bad in (True, "lin_x", "nan", float("inf"), 0, None):
        with pytest.raises(ConfigError):
            parse_schedule(bad)


@pytest.mark.parametrize("name", ["ppo", "sac_her", "quickstart"])
def test_evaluation_covers_every_builtin_object_even_without_an_object_kwarg(name: str) -> None:
    from agents.training import evaluation_objects

    config = load_config(CONFIG_DIR / f"{name}.yaml")
    assert evaluation_objects(config) == ["carrot", "banana", "egg"]


@pytest.mark.parametrize(
    ("hyperparams", "expected"),
    [
        ({"gamma": 1.5}, r"hyperparams\.gamma must be in \[0\.0, 1\.0\], got 1\.5$"),
        ({"gamma": float("nan")}, r"hyperparams\.gamma must be a finite number, got nan"),
        ({"gae_lambda": -0.1}, r"gae_lambda must be in \[0\.0, 1\.0\], got -0\.1"),
        ({"max_grad_norm": -1}, r"max_grad_norm must be in >= 0\.0, got -1"),
        ({"batch_size": 0}, r"batch_size must be >= 1, got 0"),
        ({"n_steps": 64.5}, r"n_steps must be an integer, got 64\.5"),
        ({"n_epochs": float("inf")}, r"n_epochs must be a finite number, got inf"),
        (
            {"policy_kwargs": {"log_std_init": float("-inf")}},
            r"policy_kwargs\.log_std_init must be a finite number, got -inf",
        ),
        ({"gamma": "high"}, r"hyperparams\.gamma must be a number, got 'high'"),
    ],
)
def test_hyperparameter_values_sb3_does_not_check_are_checked(hyperparams, expected):
    with pytest.raises(ConfigError, match=expected):
        parse_config(base(**hyperparams))


def test_off_policy_ranges_and_noise_are_checked():
    raw = base(learning_starts=-1)
    raw["algo"] = "sac"
    with pytest.raises(ConfigError, match=r"learning_starts must be >= 0, got -1"):
        parse_config(raw)
    raw = base(noise_type="normal", noise_std=float("inf"))
    raw["algo"] = "td3"
    with pytest.raises(ConfigError, match=r"noise_std must be positive"):
        parse_config(raw)


def test_every_shipped_config_is_on_v1_with_the_tight_tolerances_and_held_success():
    """configs/*.yaml, the Zoo file and the configs the sweeps build on: a -v1 id (or -v2 in
    the whole-surface configs, ppo_v2_*), the v1 tolerances pinned (the tight tier) and
    episodes that do not end on success."""
    from pathlib import Path

    import yaml

    from agents.config import load_config
    from rolling_env.envs.arguments import TOLERANCE_TIERS

    root = Path(__file__).resolve().parents[2]
    tight = TOLERANCE_TIERS["tight"]
    envs = {}
    for path in sorted((root / "configs").glob("*.yaml")):
        config = load_config(path)
        envs[path.name] = (config.env_id, config.env_kwargs)
    zoo = yaml.safe_load((root / "configs" / "zoo" / "ppo.yml").read_text())
    envs.update({f"zoo {k}": (k, v["env_kwargs"]) for k, v in zoo.items()})
    for sweep in sorted((root / "configs" / "sweeps").glob("*.yaml")):
        for experiment in yaml.safe_load(sweep.read_text())["experiments"]:
            assert Path(experiment["config"]).name in envs, (sweep.name, experiment["config"])
            assert not any(k.startswith("env.") and k != "env.kwargs.task"
                           for k in experiment.get("set", {})), sweep.name  # fmt: skip
    assert {"ppo.yaml", "sac.yaml", "quickstart.yaml", "td3.yaml", "sac_her.yaml"} <= set(envs)
    for name, (env_id, kwargs) in envs.items():
        assert env_id.endswith("-v2" if name.startswith("ppo_v2_") else "-v1"), (name, env_id)
        assert {k: kwargs.get(k) for k in tight} == tight, name
        assert not kwargs.get("terminate_on_success", False), name


def test_object_set_names(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from agents.config import absolute_object, check_object, is_path_like_object, object_label

    (tmp_path / "ycb").mkdir()
    (tmp_path / "ycb" / "mug.ply").write_text("ply\n")
    monkeypatch.chdir(tmp_path)
    assert check_object("set:ycb@train", "--object") == "set:ycb@train"
    assert not is_path_like_object("set:ycb@train")
    assert absolute_object("set:ycb@train") == f"set:{tmp_path / 'ycb'}@train"
    assert absolute_object("set:ycb") == f"set:{tmp_path / 'ycb'}"
    assert object_label("set:ycb@test", "x") == "set-ycb-test"
    assert object_label(f"set:{tmp_path / 'ycb'}", "x") == "set-ycb"
    with pytest.raises(ConfigError, match=r"--object 'set:nope'.*is not one"):
        check_object("set:nope", "--object")
    with pytest.raises(ConfigError, match=r"'test' split of the object set .* is empty"):
        check_object("set:ycb@test", "--object")  # mug is in the train split
