"""`rolling-env view`: rollouts, their files, the headless scene and the fit panel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rolling_env import viewer
from rolling_env.__main__ import main
from rolling_env.envs.rendering import contact_frame
from rolling_env.errors import EnvConfigurationError

ENV_ID = "RollingContact-Carrot-v1"  # a shipped fit: no fitting in the tests


@pytest.fixture(scope="module")
def rollout() -> viewer.Rollout:
    return viewer.record_rollout(ENV_ID, "random", steps=12, seed=3, task="object")


def test_a_rollout_records_the_episode(rollout: viewer.Rollout) -> None:
    assert rollout.steps == 12
    assert rollout.poses.shape == (13, 6) and rollout.goal_states.shape == (13, 5)
    assert rollout.rewards.shape == (12,) and rollout.successes.shape == (13,)
    assert np.all(np.isfinite(rollout.poses)) and np.any(rollout.poses[0] != rollout.poses[-1])
    # the last frame carries the trajectory of every step so far
    trajectory = rollout.poses[:, :2].copy()
    trajectory[:, 1] = np.clip(trajectory[:, 1], *rollout.config.v_range)
    expected = contact_frame(rollout.config, rollout.poses[-1], rollout.goal_states[-1], trajectory)
    np.testing.assert_array_equal(rollout.frame(12), expected)
    with pytest.raises(EnvConfigurationError, match=r"step must lie in \[0, 12\], got 13"):
        rollout.frame(13)


def test_the_same_seed_records_the_same_episode(rollout: viewer.Rollout) -> None:
    again = viewer.record_rollout(ENV_ID, "random", steps=12, seed=3, task="object")
    np.testing.assert_array_equal(again.poses, rollout.poses)  # same process, same seed
    np.testing.assert_array_equal(again.rewards, rollout.rewards)


def test_a_saved_rollout_reads_back(rollout: viewer.Rollout, tmp_path: Path) -> None:
    path = rollout.save(tmp_path / "episode.npz")
    back = viewer.load_rollout(path)
    assert (back.env_id, back.env_kwargs, back.object_index) == (ENV_ID, {"task": "object"}, 0)
    for name in ("poses", "goal_states", "rewards", "successes"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rollout, name))
    np.testing.assert_array_equal(back.frame(5), rollout.frame(5))  # config rebuilt from id


def test_a_bad_rollout_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(EnvConfigurationError, match="cannot read a rollout"):
        viewer.load_rollout(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    np.savez(bad, poses=np.zeros((3, 6)))
    with pytest.raises(EnvConfigurationError, match="cannot read a rollout"):
        viewer.load_rollout(bad)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"env_id": "CartPole-v1"}, "the viewer shows RollingContact envs"),
        ({"env_id": "RollingContact-Egg-v2"}, r"the viewer shows the tube ids \(-v0, -v1\)"),
        ({"env_id": "RollingContact-v1", "geometry": "atlas"}, "geometry='atlas'"),
        ({"policy": "greedy"}, "policy must be one of"),
        ({"steps": 0}, "steps must be a positive int"),
    ],
)
def test_bad_rollout_arguments_are_named(kwargs: dict, message: str) -> None:
    with pytest.raises(EnvConfigurationError, match=message):
        viewer.record_rollout(**kwargs)


def test_the_scene_builds_headless_and_follows_its_slider(rollout: viewer.Rollout) -> None:
    pytest.importorskip("matplotlib")
    scene = viewer.build_figure(rollout)  # an Agg figure: no window
    assert scene.fit_axes is not None  # the carrot's scan is known: the fit panel is shown
    scene.slider.set_val(7)
    assert scene.step == 7
    np.testing.assert_array_equal(np.asarray(scene.image.get_array()), rollout.frame(7))
    assert "step 7/12" in scene.title.get_text()
    scene.tick()  # not playing: stays
    assert scene.step == 7
    scene.toggle()
    scene.tick()
    assert scene.step == 8 and scene.button.label.get_text() == "pause"
    scene.slider.set_val(12)
    scene.tick()  # wraps after the last step
    assert scene.step == 0
    scene.figure.canvas.draw()  # the whole figure renders


def test_the_fit_panel_draws_scan_points_where_they_project(rollout: viewer.Rollout) -> None:
    config = rollout.config
    points = viewer.scan_points(config)
    assert points is not None and points.shape[1] == 3
    image = viewer.fit_image(config, points)
    marked = np.all(image == viewer.POINT_COLOUR, axis=-1)
    assert marked.sum() > 500  # visible scan points of the 5000 drawn
    # a point on the fitted surface that faces the camera is drawn at its projection
    from rolling_env.envs.rendering import object_image

    cam = object_image(config, (480, 480)).camera
    u = np.linspace(-np.pi, np.pi, 64, endpoint=False)
    facing = config.surface.normal(u, 1.5) @ cam.axes[2]
    best = float(u[np.argmax(facing)])
    on_surface = config.surface.point(best, 1.5)[None]
    image = viewer.fit_image(config, on_surface)
    x, y, _ = cam.project(on_surface[0])
    assert np.all(image[int(y), int(x)] == viewer.POINT_COLOUR)
    assert np.all(image == viewer.POINT_COLOUR, axis=-1).sum() == 1


def test_the_cli_writes_an_episode_and_a_view_and_reads_it_back(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("matplotlib")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    episode, png = tmp_path / "episode.npz", tmp_path / "view.png"
    argv = ["view", "--steps", "4", "--task", "object", "--png", str(png)]
    assert main([*argv, "--save-trajectory", str(episode)]) == 0
    out = capsys.readouterr()
    assert "4 steps" in out.out and "no display available" in out.err
    assert png.stat().st_size > 10_000 and episode.is_file()
    again = tmp_path / "again.png"
    argv = ["view", "--trajectory", str(episode), "--no-fit", "--no-window", "--png", str(again)]
    assert main(argv) == 0
    assert again.stat().st_size > 10_000
    assert main(["view", "--trajectory", str(tmp_path / "nothing.npz"), "--no-window"]) == 2
    assert "cannot read a rollout" in capsys.readouterr().err


def test_the_scripted_policy_reaches_the_goal() -> None:
    pytest.importorskip("stable_baselines3")
    # the object task's deadbeat feedback reaches the held-success tolerance in a few dozen
    # steps (random starts and goals on the carrot; the controller's own tests pin its rate)
    rollout = viewer.record_rollout(ENV_ID, "scripted", steps=150, seed=0, task="object")
    assert rollout.successes[-1]
