"""Episode bookkeeping and reports (agents/evaluation.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.envs import make_vec_env
from agents.evaluation import (
    EpisodeRecord,
    RandomPolicy,
    markdown_table,
    run_episodes,
    summarize,
    write_report,
)

TINY_GOAL_ID = "TinyGoal-v0"  # registered by conftest.py


class GreedyGoalPolicy:
    """Moves straight to the goal of TinyGoal-v0 (an oracle for the bookkeeping tests)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        delta = observation["desired_goal"] - observation["achieved_goal"]
        return np.clip(delta / 0.2, -1, 1), None


def test_run_episodes_counts_lengths_returns_and_success():
    venv = make_vec_env(TINY_GOAL_ID, {}, 3, seed=0)
    records = run_episodes(GreedyGoalPolicy(), venv, 7, seed=1)
    assert len(records) == 7
    assert all(r.length == 20 for r in records)  # TinyGoal-v0 never terminates early
    assert all(r.is_success for r in records)
    # sparse reward: -1 per step until within tolerance, so return = -(steps outside)
    assert all(-20 <= r.episode_return <= 0 for r in records)
    assert all(r.final["distance"] < 0.15 for r in records)
    random = run_episodes(RandomPolicy(venv.action_space, seed=0), venv, 6, seed=1)
    assert np.mean([r.is_success for r in random]) < 0.5
    assert np.mean([r.episode_return for r in random]) < np.mean(
        [r.episode_return for r in records]
    )


def test_same_seed_same_episodes():
    venv = make_vec_env(TINY_GOAL_ID, {}, 2, seed=0)
    first = run_episodes(RandomPolicy(venv.action_space, seed=3), venv, 4, seed=11)
    second = run_episodes(RandomPolicy(venv.action_space, seed=3), venv, 4, seed=11)
    assert first == second


def test_summary_and_reports(tmp_path):
    records = [
        EpisodeRecord(-10.0, 100, True, {"distance": 0.004, "distance_object": 0.004}),
        EpisodeRecord(-30.0, 200, False, {"distance": 0.05, "distance_object": 0.05}),
    ]
    summary = summarize(records)
    assert summary["n_episodes"] == 2
    assert summary["success_rate"] == 0.5
    assert summary["return_mean"] == pytest.approx(-20.0)
    assert summary["return_std"] == pytest.approx(10.0)
    assert summary["length_mean"] == pytest.approx(150.0)
    assert summary["final_distance_mean"] == pytest.approx(0.027)
    assert "final_spin_error_mean" not in summary
    json_path, md_path = write_report({"carrot": summary}, tmp_path, metadata={"policy": "x"})
    assert json.loads(json_path.read_text())["results"]["carrot"]["success_rate"] == 0.5
    table = md_path.read_text()
    assert "| carrot | 2 | 0.50 | 0.0270 ± 0.0230 |" in table
    assert table == markdown_table({"carrot": summary}, "policy=x")
    with pytest.raises(ValueError, match=r"at least one"):
        summarize([])
