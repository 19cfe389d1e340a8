"""Rendering: headless rgb_array frames, human mode, RecordVideo."""

from __future__ import annotations

import importlib.util

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rolling_env  # noqa: F401 - registers the ids
from rolling_env import _optional
from rolling_env.envs import RollingContactEnv, RollingContactVectorEnv
from rolling_env.envs.rendering import display_available
from rolling_env.errors import EnvConfigurationError, MissingDependencyError
from rolling_env.surfaces import FourierSurface


def test_rgb_array_frames_show_the_motion(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="contacts", render_mode="rgb_array")
    env.reset(seed=0, options={"initial_state": [0.0, 1.0, 0.0, 0.0, 0.0]})
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    assert first.std() > 1.0  # not a blank canvas
    for _ in range(10):
        env.step(np.array([1.0, 1.0, 0.0], np.float32))
    second = env.render()
    assert second.shape == first.shape and np.any(second != first)
    assert env.metadata["render_fps"] == 20
    env.close()


def test_render_without_mode_warns_and_returns_none(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.skipif(display_available(), reason="a display is available here")
def test_human_mode_without_display_is_a_clear_error(prism: FourierSurface) -> None:
    with pytest.raises(EnvConfigurationError, match="needs a display"):
        RollingContactEnv(object=prism, render_mode="human")
    assert "human" not in RollingContactEnv(object=prism).metadata["render_modes"]


def test_batched_env_tiles_its_rows_in_one_frame(prism: FourierSurface) -> None:
    # was test_batched_env_renders_its_first_row ((480, 480, 3) of row 0): the batched env
    # now tiles its first render_rows rows (here both) side by side
    vec = RollingContactVectorEnv(2, object=prism, render_mode="rgb_array")
    vec.reset(seed=0)
    (frame,) = vec.render()
    assert frame.shape == (238, 2 * 238 + 2, 3) and frame.dtype == np.uint8


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="RecordVideo needs moviepy")
def test_record_video_writes_a_file(tmp_path) -> None:
    env = gym.wrappers.RecordVideo(
        gym.make("RollingContact-Egg-v0", render_mode="rgb_array", task="object"),
        str(tmp_path / "videos"),
        episode_trigger=lambda episode: episode == 0,
        disable_logger=True,
    )
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


#: every registered id: the two variants x (v0, v1) x (default, carrot, banana, egg) + Random-v1
ALL_IDS = sorted(i for i in gym.registry if i.startswith("RollingContact"))


def _make_checked(env_id: str) -> gym.Env:
    # a 2-shape bank keeps the Random ids quick (the 64-shape default fits 64 surfaces)
    extra = {"random_objects": 2} if "-Random-" in env_id else {}
    return gym.make(env_id, **extra)


def test_every_id_family_is_checked() -> None:
    """ALL_IDS (read from the registry) holds every family: both variants, both versions,
    the default and the three objects, and the random banks."""
    families = {
        f"{variant}-{obj}{version}"
        for variant in ("RollingContact", "RollingContactGoal")
        for version in ("v0", "v1")
        for obj in ("", "Carrot-", "Banana-", "Egg-")
    } | {"RollingContact-Random-v1", "RollingContactGoal-Random-v1"}
    assert families <= set(ALL_IDS)


@pytest.mark.parametrize("env_id", ALL_IDS)
@pytest.mark.usefixtures("without_matplotlib")
def test_check_env_passes_without_matplotlib(monkeypatch: pytest.MonkeyPatch, env_id: str) -> None:
    """The core install (no [render] extra) offers rgb_array (numpy only) and no window, and
    Gymnasium's check_env (which renders in every advertised mode) passes on every id.
    (Before the numpy renderer the core install advertised no mode: ``[]``.)"""
    assert not _optional.available("matplotlib")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = _make_checked(env_id)
    # the v2 ids (the atlas engine) render their closed object too (they advertised no mode
    # before its renderer: ``[] if env_id.endswith("-v2")``)
    assert env.metadata["render_modes"] == ["rgb_array"]
    check_env(env.unwrapped)
    env.close()


@pytest.mark.usefixtures("without_matplotlib")
def test_without_matplotlib_human_mode_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, prism: FourierSurface
) -> None:
    # was test_without_matplotlib_a_render_mode_names_the_extra: rgb_array no longer needs
    # matplotlib, so only the window (human, even with a display) names the [render] extra
    monkeypatch.setenv("DISPLAY", ":0")
    with pytest.raises(MissingDependencyError, match=r"rolling-env\[render\]"):
        RollingContactEnv(object=prism, render_mode="human")
    assert RollingContactEnv(object=prism).metadata["render_modes"] == ["rgb_array"]
    frame = RollingContactEnv(object=prism, render_mode="rgb_array")
    frame.reset(seed=0)
    assert frame.render().shape == (480, 480, 3)
    vec = RollingContactVectorEnv(2, object=prism, render_mode="rgb_array")
    assert vec.metadata["render_modes"] == ["rgb_array"]
    vec.reset(seed=0)
    assert vec.render()[0].ndim == 3


@pytest.mark.parametrize("env_id", ["RollingContact-Egg-v1", "RollingContactGoal-Random-v1"])
def test_check_env_renders_where_matplotlib_is_installed(
    monkeypatch: pytest.MonkeyPatch, env_id: str
) -> None:
    pytest.importorskip("matplotlib")
    monkeypatch.delenv("DISPLAY", raising=False)  # headless: rgb_array only, no window
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = _make_checked(env_id)
    # the v2 ids (the atlas engine) render their closed object too (they advertised no mode
    # before its renderer: ``[] if env_id.endswith("-v2")``)
    assert env.metadata["render_modes"] == ["rgb_array"]
    check_env(env.unwrapped)  # renders a frame in rgb_array and checks it
    env.close()
