"""Object sets: discovery of the YCB / GSO / loose-file layouts, a stable split, named errors,
and envs over a set (rolling_env.geometry.object_sets)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)
from rolling_env.catalog import parse_set_name
from rolling_env.errors import EnvConfigurationError, ObjectSetError, ObjectSetWarning
from rolling_env.geometry import load_points
from rolling_env.geometry.object_sets import (
    LAYOUTS,
    hash_split,
    read_object_set,
    set_objects,
)

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"


def _touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("v 0 0 0\n")  # discovery reads no file
    return path


def test_layouts_are_discovered(tmp_path: Path) -> None:
    ycb = _touch(tmp_path / "003_cracker_box" / "google_16k" / "textured.obj")
    _touch(tmp_path / "003_cracker_box" / "poisson" / "textured.obj")  # google_16k wins
    gso = _touch(tmp_path / "Android_Figure" / "meshes" / "model.obj")
    single = _touch(tmp_path / "my_scan" / "scan.ply")
    loose = _touch(tmp_path / "mug.stl")
    (tmp_path / "notes.txt").write_text("not an object")
    (tmp_path / ".hidden").mkdir()
    found = read_object_set(tmp_path)
    assert {o.name: o.path for o in found.objects} == {
        "003_cracker_box": ycb,
        "Android_Figure": gso,
        "my_scan": single,
        "mug": loose,
    }
    assert [o.name for o in found.objects] == sorted(o.name for o in found.objects)
    assert LAYOUTS[0] == "google_16k/textured.obj"


def test_the_hash_split_is_stable_and_near_its_fraction() -> None:
    names = [f"object_{i:04d}" for i in range(4000)]
    share = np.mean([hash_split(n) == "test" for n in names])
    assert abs(share - 0.25) < 0.03  # binomial sd 0.007 at n = 4000: > 4 sd
    assert hash_split("object_0001", 0.0) == "train"
    assert hash_split("object_0001", 1.0) == "test"


def test_adding_objects_moves_no_existing_one(tmp_path: Path) -> None:
    for i in range(12):
        _touch(tmp_path / f"obj{i}.ply")
    before = {o.name: o.split for o in read_object_set(tmp_path).objects}
    for i in range(12, 30):
        _touch(tmp_path / f"obj{i}.ply")
    after = {o.name: o.split for o in read_object_set(tmp_path).objects}
    assert {n: after[n] for n in before} == before
    assert set(after.values()) == {"train", "test"}


def test_split_file_replaces_the_hash(tmp_path: Path) -> None:
    for name in ("a", "b", "c"):
        _touch(tmp_path / f"{name}.ply")
    (tmp_path / "split.json").write_text(json.dumps({"train": ["a", "c"], "test": ["b"]}))
    found = read_object_set(tmp_path)
    assert found.split_rule == "split.json"
    assert [o.name for o in found.select("train")] == ["a", "c"]
    assert found.paths("test") == [str(tmp_path / "b.ply")]


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ({"train": ["a", "b"], "test": []}, r"not listed: \['c'\]"),
        ({"train": ["a", "b", "c", "d"]}, r"not in the set: \['d'\]"),
        ({"train": ["a", "b"], "test": ["c", "a"]}, "lists 'a' twice"),
        ({"train": "a"}, "must be a list"),
        ({"validation": []}, "keys 'train' and 'test'"),
        ("{not json", "as JSON"),
    ],
)
def test_bad_split_files_are_named(tmp_path: Path, content, match: str) -> None:
    for name in ("a", "b", "c"):
        _touch(tmp_path / f"{name}.ply")
    text = content if isinstance(content, str) else json.dumps(content)
    (tmp_path / "split.json").write_text(text)
    with pytest.raises(ObjectSetError, match=match):
        read_object_set(tmp_path)


def test_bad_sets_are_named(tmp_path: Path) -> None:
    with pytest.raises(ObjectSetError, match="is not one"):
        read_object_set(tmp_path / "missing")
    with pytest.raises(ObjectSetError, match="holds no objects"):
        read_object_set(tmp_path)
    _touch(tmp_path / "two" / "a.obj")
    _touch(tmp_path / "two" / "b.ply")
    with pytest.raises(ObjectSetError, match=r"holds 2 readable files \(a.obj, b.ply\)"):
        read_object_set(tmp_path)
    (tmp_path / "two" / "b.ply").unlink()
    _touch(tmp_path / "two.stl")
    with pytest.raises(ObjectSetError, match="two objects named 'two'"):
        read_object_set(tmp_path)
    (tmp_path / "two.stl").unlink()
    (tmp_path / "empty").mkdir()
    with pytest.raises(ObjectSetError, match="holds no readable file"):
        read_object_set(tmp_path)
    (tmp_path / "empty").rmdir()
    with pytest.raises(ObjectSetError, match="test_fraction"):
        read_object_set(tmp_path, test_fraction=1.5)
    with pytest.raises(ObjectSetError, match=r"'test' split .* is empty"):
        read_object_set(tmp_path, test_fraction=0.0).select("test")
    with pytest.raises(ObjectSetError, match="split must be one of"):
        read_object_set(tmp_path).select("validation")


@pytest.mark.parametrize(
    ("name", "parsed"),
    [
        ("set:/data/ycb", ("/data/ycb", "all")),
        ("set:/data/ycb@train", ("/data/ycb", "train")),
        ("set:~/ycb@test", ("~/ycb", "test")),
        ("set:/data/me@home/ycb", ("/data/me@home/ycb", "all")),  # an '@' of the path
        ("set:/data/me@home/ycb@all", ("/data/me@home/ycb", "all")),
        ("carrot", None),
        ("/data/set:x", None),
        (3, None),
    ],
)
def test_set_names(name, parsed) -> None:
    assert parse_set_name(name) == parsed


def test_an_empty_set_name_is_named() -> None:
    with pytest.raises(ObjectSetError, match="set:<folder>"):
        set_objects("set:")


@pytest.fixture
def scan_set(tmp_path: Path) -> Path:
    """carrot, banana, egg clouds as .npy scans (their fits are the shipped ones: fast);
    banana_scan falls in the test split by the hash rule."""
    for name in ("carrot", "banana", "egg"):
        np.save(tmp_path / f"{name}_scan.npy", load_points(name))
    return tmp_path


def test_an_env_over_a_split(scan_set: Path) -> None:
    assert {o.name: o.split for o in read_object_set(scan_set).objects} == {
        "banana_scan": "test",
        "carrot_scan": "train",
        "egg_scan": "train",
    }
    env = gym.make("RollingContact-v1", object=f"set:{scan_set}@train")
    names = [c.object_name for c in env.unwrapped.engine.configs]
    assert names == ["carrot_scan", "egg_scan"]
    env.reset(seed=0)
    env.close()
    test_env = gym.make("RollingContact-v1", object=f"set:{scan_set}@test")
    assert [c.object_name for c in test_env.unwrapped.engine.configs] == ["banana_scan"]
    test_env.close()


def test_refused_objects_are_left_out_and_named(scan_set: Path) -> None:
    np.save(
        scan_set / "flat.npy", np.random.default_rng(0).uniform(-0.05, 0.05, (2000, 3)) * [1, 1, 0]
    )
    with pytest.warns(ObjectSetWarning, match="left out flat"):
        env = gym.make("RollingContact-v1", object=f"set:{scan_set}")
    assert "flat" not in [c.object_name for c in env.unwrapped.engine.configs]
    env.close()


def test_a_set_that_cannot_be_fitted_is_an_error(tmp_path: Path) -> None:
    np.save(
        tmp_path / "flat.npy", np.random.default_rng(0).uniform(-0.05, 0.05, (2000, 3)) * [1, 1, 0]
    )
    with (
        warnings.catch_warnings(),
        pytest.raises(EnvConfigurationError, match="no object of the set"),
    ):
        gym.make("RollingContact-v1", object=f"set:{tmp_path}")


def test_a_bad_set_is_refused_when_the_env_is_made(tmp_path: Path) -> None:
    with pytest.raises(ObjectSetError, match="is not one"):
        gym.make("RollingContact-v1", object=f"set:{tmp_path / 'missing'}")


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data (real YCB scans) not present")
def test_the_shared_ycb_scans_as_a_set(tmp_path: Path) -> None:
    for folder in sorted(SHARED.glob("ycb_*")):
        (tmp_path / folder.name).symlink_to(folder)
    found = read_object_set(tmp_path)
    assert [o.name for o in found.objects] == [
        "ycb_banana", "ycb_gelatinbox", "ycb_masterchefcan", "ycb_powerdrill"
    ]  # fmt: skip
    assert found.objects[0].path.name == "banana_scan.obj"


def test_the_objects_command_lists_a_set(scan_set: Path, capsys) -> None:
    from rolling_env.__main__ import main

    assert main(["objects", str(scan_set), "--fit"]) == 0
    out = capsys.readouterr().out
    assert "3 objects in" in out and "split by hash 0.25" in out
    assert "test   banana_scan" in out and out.count("fits") == 3
    assert main(["objects", str(scan_set / "missing")]) == 2
    assert "is not one" in capsys.readouterr().err
