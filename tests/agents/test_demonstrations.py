"""Demonstrations of the scripted controller as a Minari dataset (agents/demonstrations.py)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import rolling_env  # noqa: F401  (registers the ids)
from agents.demonstrations import (
    create_dataset,
    main,
    random_action_return,
    record_scripted_episodes,
)
from rolling_env.errors import ConfigError

minari = pytest.importorskip("minari")

pytestmark = pytest.mark.filterwarnings("ignore:`author_email` is set to None")

STEPS = 40  # short episodes keep the test quick; the dataset logic is length-independent


@pytest.fixture(autouse=True)
def datasets_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


def _make(**kwargs):
    return gym.make(
        "RollingContactGoal-Carrot-v1", task="contacts", max_episode_steps=STEPS, **kwargs
    )


def test_the_dataset_holds_the_recorded_episodes(datasets_path: Path) -> None:
    data = create_dataset(
        "RollingContactGoal-Carrot-v1",
        n_episodes=3,
        seed=7,
        env_kwargs={"task": "contacts", "max_episode_steps": STEPS},
        n_reference_episodes=2,
    )
    loaded = minari.load_dataset(data.spec.dataset_id)
    assert loaded.spec.dataset_id == "rolling-env/carrot-contacts/scripted-v0"
    assert loaded.total_episodes == 3 and loaded.total_steps == 3 * STEPS
    env = loaded.recover_environment()
    assert env.spec.id == "RollingContactGoal-Carrot-v1" and env.spec.kwargs["task"] == "contacts"
    for i, episode in enumerate(loaded.iterate_episodes()):
        obs = episode.observations
        assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
        assert obs["observation"].shape == (STEPS + 1, 12)
        assert episode.actions.shape == (STEPS, 3)
        assert np.all(np.abs(episode.actions) <= 1.0)
        # the rewards are the env's compute_reward of the stored goals (HER's relabelling
        # reads the same arrays): an independent check of what was stored
        infos = [{"object_index": 0}] * STEPS
        recomputed = env.unwrapped.compute_reward(
            obs["achieved_goal"][1:], obs["desired_goal"][1:], infos
        )
        np.testing.assert_allclose(episode.rewards, recomputed, rtol=1e-6, atol=1e-6)
        # replay: the same seed and actions give the same observations
        replay = _make()
        first, _ = replay.reset(seed=7 + i)
        np.testing.assert_array_equal(first["observation"], obs["observation"][0])
        for t, action in enumerate(episode.actions):
            step = replay.step(action)[0]
            np.testing.assert_array_equal(step["observation"], obs["observation"][t + 1])
        replay.close()
    card = (Path(loaded.spec.data_path).parent / "DATASET_CARD.md").read_text()
    assert "RollingContactGoal-Carrot-v1" in card and "reset seeds 7..9" in card
    assert f"steps | {3 * STEPS} " in card
    metadata = loaded.storage.metadata
    # ref_min_score: random actions on the 2 seeds after the recorded ones
    assert metadata["ref_min_score"] == pytest.approx(random_action_return(_make(), 2, 10))
    returns = np.array([e.rewards.sum() for e in loaded.iterate_episodes()])
    assert minari.get_normalized_score(loaded, returns.mean()) == pytest.approx(1.0)


def test_the_scripted_episodes_succeed() -> None:
    env = gym.make("RollingContactGoal-Carrot-v1", task="contacts")  # full-length episodes
    episodes = record_scripted_episodes(env, 3, seed=0)
    assert [e.success for e in episodes] == [True, True, True]  # held success 1.00 (RESULTS.md)
    assert all(e.infos["is_success"].shape == (e.actions.shape[0] + 1,) for e in episodes)


def test_bad_requests_are_named(datasets_path: Path) -> None:
    with pytest.raises(ConfigError, match="n_episodes must be an integer >= 1"):
        record_scripted_episodes(_make(), 0)
    with pytest.raises(ConfigError, match="one object per dataset"):
        record_scripted_episodes(gym.make("RollingContact-v1", object=["carrot", "egg"]), 1)
    with pytest.raises(ConfigError, match="RollingContact env"):
        record_scripted_episodes(gym.make("Pendulum-v1"), 1)
    kwargs = {"task": "contacts", "max_episode_steps": 5}
    create_dataset(n_episodes=1, env_kwargs=kwargs, n_reference_episodes=1)
    with pytest.raises(ConfigError, match="exists already"):
        create_dataset(n_episodes=1, env_kwargs=kwargs, n_reference_episodes=1)


def test_the_command_line(datasets_path: Path, capsys) -> None:
    argv = ["--episodes", "1", "--env-kwarg", "task=contacts", "--env-kwarg", "max_episode_steps=5"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "wrote Minari dataset 'rolling-env/carrot-contacts/scripted-v0': 1 episodes" in out
    assert "DATASET_CARD.md" in out
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        main(["--env-kwarg", "task"])
