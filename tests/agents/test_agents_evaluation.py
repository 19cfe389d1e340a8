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
    assert "| carrot | 2 | 0.50 | 0.50 | 0.00 | 0.0270 ± 0.0230 |" in table
    assert table == markdown_table({"carrot": summary}, "policy=x")
    with pytest.raises(ValueError, match=r"at least one"):
        summarize([])


class ScriptedSuccessVecEnv:
    """A duck-typed VecEnv replaying fixed per-step ``is_success`` sequences, one per sub-env
    (each sequence is one episode; its last entry is the episode's last step)."""

    def __init__(self, episodes):
        self.episodes = episodes
        self.num_envs = len(episodes)
        self.t = np.zeros(self.num_envs, dtype=int)

    def seed(self, seed):
        pass

    def reset(self):
        self.t[:] = 0
        return np.zeros((self.num_envs, 1))

    def step(self, actions):
        infos, dones = [], []
        for i, episode in enumerate(self.episodes):
            success = episode[self.t[i] % len(episode)]
            self.t[i] += 1
            done = self.t[i] % len(episode) == 0
            infos.append({"is_success": success, "distance": 0.0 if success else 1.0})
            dones.append(done)
        return np.zeros((self.num_envs, 1)), np.zeros(self.num_envs), np.array(dones), infos


class ZeroPolicy:
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(observation), 1)), None


def test_held_reach_time_to_reach_and_time_in_tolerance_by_hand():
    # env 0: reaches at step 2, leaves, back at the end (held); env 1: touches once (step 3)
    # and ends outside (reach, not held); env 2: never within tolerance
    episodes = [
        [False, True, False, True, True],
        [False, False, True, False, False, False],
        [False, False, False, False],
    ]
    records = run_episodes(ZeroPolicy(), ScriptedSuccessVecEnv(episodes), 3)
    by_length = {r.length: r for r in records}
    assert [by_length[n].is_success for n in (5, 6, 4)] == [True, False, False]
    assert [by_length[n].first_success_step for n in (5, 6, 4)] == [2, 3, None]
    assert [by_length[n].steps_in_tolerance for n in (5, 6, 4)] == [3, 1, 0]
    summary = summarize(records, dt=0.05)
    assert summary["success_rate"] == pytest.approx(1 / 3)  # held
    assert summary["reach_rate"] == pytest.approx(2 / 3)
    assert summary["time_to_reach_steps_mean"] == pytest.approx(2.5)  # over those that reach
    assert summary["time_to_reach_s_mean"] == pytest.approx(0.125)
    assert summary["time_in_tolerance_mean"] == pytest.approx((3 / 5 + 1 / 6 + 0) / 3)
    row = by_length[5].to_dict(dt=0.05)
    assert row["held"] and row["reached"] and row["time_to_reach_s"] == pytest.approx(0.1)
    assert by_length[4].to_dict(dt=0.05)["time_to_reach_s"] is None
    # second episodes of the same sub-envs start their bookkeeping afresh
    again = run_episodes(ZeroPolicy(), ScriptedSuccessVecEnv(episodes), 6)
    assert sorted((r.length, r.first_success_step) for r in again) == sorted(
        [(5, 2), (6, 3), (4, None)] * 2
    )
    never = summarize([by_length[4]])
    assert never["reach_rate"] == 0.0 and never["time_to_reach_steps_mean"] is None


def test_held_success_differs_from_reach_on_the_rolling_env():
    """Random actions on the real env (no termination on success): held <= reach, and the
    control step is read through the VecNormalize wrapper."""
    from agents.envs import wrap_normalize
    from agents.evaluation import control_dt_of

    venv = make_vec_env(
        "RollingContact-v1",
        {"object": "egg", "task": "object", "terminate_on_success": False,
         "goal_tolerance": 0.02, "control_dt": 0.04},
        8,
        seed=0,
    )  # fmt: skip
    wrapped = wrap_normalize(venv, {"norm_obs": True, "norm_reward": False}, gamma=0.99)
    assert control_dt_of(wrapped) == pytest.approx(0.04)
    records = run_episodes(RandomPolicy(venv.action_space, seed=0), wrapped, 8, seed=5)
    summary = summarize(records, dt=control_dt_of(wrapped))
    assert summary["success_rate"] <= summary["reach_rate"]
    for r in records:
        assert r.steps_in_tolerance <= r.length
        assert r.is_success <= r.reached
        if r.is_success:  # held: the last step is within tolerance
            assert r.final["distance"] <= 0.02 + 1e-12


def test_tier_scorer_by_hand():
    """Per-step tier success from the info's per-term distances; a missing distance never
    counts as within tolerance."""
    from agents.evaluation import TierScorer
    from rolling_env.envs.tasks import TASKS

    scorer = TierScorer.standard(TASKS["contacts"], 0.01)
    infos = [
        {"distance_object": 0.004, "distance_sphere": 0.002, "spin_error": 3.0},  # both
        {"distance_object": 0.008, "distance_sphere": 0.002, "spin_error": 0.0},  # loose
        {"distance_object": 0.004, "distance_sphere": 0.02, "spin_error": 0.0},  # neither
        {"distance_sphere": 0.0},  # no object distance: neither
    ]
    hits = scorer.success(infos)
    assert hits["tight"].tolist() == [True, False, False, False]
    assert hits["loose"].tolist() == [True, True, False, False]


@pytest.mark.parametrize(
    ("version", "tier"), [("v1", "tight"), ("v0", "loose")], ids=["v1-tight", "v0-loose"]
)
def test_tiers_match_the_env_success_at_the_same_tolerances(version, tier):
    """The tier that equals the env's own tolerances reproduces its compiled is_success
    step by step: tight on v1 (its defaults), loose on v0 (1 cm everywhere with R_s = 1 cm);
    the loose tier holds whenever the tight one does."""
    from agents.evaluation import control_dt_of
    from agents.scripted import ScriptedController
    from rolling_env.envs import RollingContactSB3VecEnv
    from rolling_env.envs.registration import VERSIONS

    venv = RollingContactSB3VecEnv(
        6, seed=3, object="egg", task="contacts", max_goal_distance=0.04, **VERSIONS[version]
    )
    records = run_episodes(ScriptedController.for_vec_env(venv), venv, 6, seed=3)
    for r in records:
        assert r.tiers[tier] == r.trace
        assert r.tiers["tight"].steps_in_tolerance <= r.tiers["loose"].steps_in_tolerance
        assert r.tiers["tight"].held <= r.tiers["loose"].held
    summary = summarize(records, dt=control_dt_of(venv))
    assert summary["tiers"][tier]["success_rate"] == summary["success_rate"]
    assert summary["tiers"][tier]["time_to_reach_s_mean"] == summary["time_to_reach_s_mean"]
    assert summary["tiers"][tier]["reach_rate"] > 0  # the scripted controller reaches
    row = records[0].to_dict()
    assert row[f"held_{tier}"] == row["held"]
    json.dumps(summary)


def test_no_tiers_when_the_sphere_radius_is_randomised() -> None:
    """The tiers scale with the sphere radius: with a radius range (domain randomisation)
    the rows' spheres differ, so no single tier scorer applies (before, the lowest radius of
    the range was used for every row)."""
    from agents.evaluation import tier_scorer_of
    from rolling_env.envs import RollingContactSB3VecEnv

    fixed = RollingContactSB3VecEnv(2, seed=0, object="egg")
    assert tier_scorer_of(fixed) is not None
    varied = RollingContactSB3VecEnv(
        2, seed=0, object="egg", sphere_radius_range=(0.008, 0.012), randomisation_levels=2
    )
    assert tier_scorer_of(varied) is None
