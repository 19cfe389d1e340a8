"""GoalFrameHerReplayBuffer (agents/her.py): relabelled transitions with a consistent
goal-frame block (issue 22).

Independent reference for the relabelled block: a fresh goal env reset to the transition's
configuration (``info["state"]``, stored with ``copy_info_dict``) and to the new goal decoded
here in numpy from its encoding; its observation is the step's block towards that goal.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC, HerReplayBuffer

from agents.config import load_config
from agents.envs import make_training_env
from agents.her import GoalFrameHerReplayBuffer
from agents.models import build_model
from rolling_env.envs import kernels
from rolling_env.envs.registration import ATLAS_VERSIONS, VERSIONS
from rolling_env.envs.sb3_vec_env import RollingContactSB3VecEnv

# The block of a stored float32 observation relabelled vs the step's (both float32): see
# tests/envs/test_goal_frame_relabel.py (one output ulp measured, 1e-5 allowed).
ATOL = 1e-5
KWARGS = {"task": "full", **VERSIONS["v1"]}


def _venv(**kwargs: Any) -> RollingContactSB3VecEnv:
    return RollingContactSB3VecEnv(
        3, goal_conditioned=True, seed=0, max_episode_steps=15, **{**KWARGS, **kwargs}
    )


def _fill(venv: RollingContactSB3VecEnv, buffers: list[HerReplayBuffer], steps: int) -> None:
    """Random-action transitions stored as SB3's off-policy loop stores them."""
    rng = np.random.default_rng(0)
    obs = venv.reset()
    for _ in range(steps):
        action = rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32)
        new_obs, reward, done, infos = venv.step(action)
        next_obs = copy.deepcopy(new_obs)
        for i, info in enumerate(infos):
            if done[i] and info.get("terminal_observation") is not None:
                for key in next_obs:
                    next_obs[key][i] = info["terminal_observation"][key]
        for buffer in buffers:
            buffer.add(obs, next_obs, action, reward, done, infos)
        obs = new_obs


def _buffer(cls: type, venv: RollingContactSB3VecEnv) -> HerReplayBuffer:
    buffer: HerReplayBuffer = cls(
        600, venv.observation_space, venv.action_space, env=venv, n_envs=venv.num_envs,
        n_sampled_goal=4, goal_selection_strategy="future", copy_info_dict=True,
    )  # fmt: skip
    return buffer


def _goal_state(code: np.ndarray, v_range: tuple[float, float]) -> np.ndarray:
    """Chart state of a "full" goal encoding ``cos u, sin u, v_n, n_s, cos psi, sin psi``."""
    half = 0.5 * (v_range[1] - v_range[0])
    n = code[3:6] / np.linalg.norm(code[3:6])
    return np.array(
        [
            np.arctan2(code[1], code[0]),
            v_range[0] + (code[2] + 1.0) * half,
            np.arcsin(np.clip(n[2], -1, 1)),
            np.arctan2(-n[1], n[0]),
            np.arctan2(code[7], code[6]),
        ]
    )


def _virtual_samples(buffer: Any, size: int) -> tuple[Any, ...]:
    """``size`` relabelled transitions drawn reproducibly from the filled ``buffer``: the
    samples, their (batch, env) indices, observations and next observations as numpy dicts,
    the stored next observations and the infos."""
    np.random.seed(0)  # noqa: NPY002  (SB3 draws the future goals from numpy's global state)
    valid = np.flatnonzero(buffer.ep_length > 0)
    picked = np.random.default_rng(0).choice(valid, size=size)
    batch, env_index = np.unravel_index(picked, buffer.ep_length.shape)
    data = buffer._get_virtual_samples(batch, env_index)
    obs = {k: v.numpy() for k, v in data.observations.items()}
    nxt = {k: v.numpy() for k, v in data.next_observations.items()}
    stored = buffer.next_observations["observation"][batch, env_index]
    return data, batch, env_index, obs, nxt, stored, buffer.infos[batch, env_index]


def _check_observation_and_reward(
    venv: Any, buffer: Any, data: Any, batch: Any, env_index: Any, obs: dict, nxt: dict,
    infos: Any,
) -> None:  # fmt: skip
    """The relabelled observation (the state before the step) is the env's own
    relabel_observations of the stored one, and the reward pays the new goal:
    compute_reward of the next achieved goal."""
    again = venv.engine.relabel_observations(
        buffer.observations["observation"][batch, env_index], obs["desired_goal"], list(infos)
    )
    np.testing.assert_array_equal(obs["observation"], again)
    rewards = venv.engine.compute_reward(nxt["achieved_goal"], nxt["desired_goal"], list(infos))
    np.testing.assert_array_equal(data.rewards.numpy()[:, 0], rewards.astype(np.float32))


def test_relabelled_transitions_are_consistent() -> None:
    venv = _venv(observation="goal_frame")
    buffer = _buffer(GoalFrameHerReplayBuffer, venv)
    _fill(venv, [buffer], 60)
    data, batch, env_index, obs, nxt, stored, infos = _virtual_samples(buffer, 40)
    check = gym.make("RollingContactGoal-Carrot-v1", task="full", observation="goal_frame")
    v_range = venv.engine.config.v_range
    changed = 0
    for i in range(len(batch)):
        goal = _goal_state(nxt["desired_goal"][i], v_range)
        reference, _ = check.reset(options={"initial_state": infos[i]["state"], "goal": goal})
        np.testing.assert_allclose(nxt["observation"][i], reference["observation"], atol=ATOL)
        np.testing.assert_allclose(nxt["achieved_goal"][i], reference["achieved_goal"], atol=1e-6)
        changed += np.abs(stored[i] - nxt["observation"][i]).max() > 1e-3
    assert changed >= len(batch) // 2, changed  # most relabelled goals are other goals
    np.testing.assert_array_equal(obs["desired_goal"], nxt["desired_goal"])
    _check_observation_and_reward(venv, buffer, data, batch, env_index, obs, nxt, infos)


def test_default_observation_samples_exactly_as_her() -> None:
    venv = _venv()
    plain, framed = _buffer(HerReplayBuffer, venv), _buffer(GoalFrameHerReplayBuffer, venv)
    _fill(venv, [plain, framed], 60)
    # SB3 draws transitions and goals from numpy's global state: the same seed, the same draws
    np.random.seed(1)  # noqa: NPY002
    a = plain.sample(64)
    np.random.seed(1)  # noqa: NPY002
    b = framed.sample(64)
    for key in a.observations:
        torch.testing.assert_close(a.observations[key], b.observations[key], rtol=0, atol=0)
        torch.testing.assert_close(
            a.next_observations[key], b.next_observations[key], rtol=0, atol=0
        )
    for name in ("actions", "rewards", "dones"):
        torch.testing.assert_close(getattr(a, name), getattr(b, name), rtol=0, atol=0)


def test_config_selects_the_buffer_and_trains() -> None:
    config = load_config("configs/tqc_her.yaml", object_name="carrot")
    assert config.algo_kwargs["replay_buffer_class"] == "GoalFrameHerReplayBuffer"
    assert config.env_kwargs["observation"] == "goal_frame"
    assert config.uses_her
    # episodes are 200 steps: 2 envs end their first ones at 400 steps, then training starts
    small = {"learning_starts": 450, "batch_size": 32, "buffer_size": 2000, "n_envs": 2}
    raw = config.to_dict()
    raw["hyperparams"].update(small)
    raw["hyperparams"]["policy_kwargs"] = {"net_arch": [16], "n_critics": 2, "n_quantiles": 5}
    from agents.config import parse_config

    tiny = parse_config(raw)
    env = make_training_env(tiny, seed=0)
    model = build_model(tiny, env, seed=0)
    assert isinstance(model.replay_buffer, GoalFrameHerReplayBuffer)
    model.learn(600)
    assert model.replay_buffer.size() > 0


@pytest.mark.parametrize("name", ["HerReplayBuffer", "GoalFrameHerReplayBuffer"])
def test_her_buffers_need_multi_input_policy(name: str) -> None:
    from agents.config import parse_config
    from rolling_env.errors import ConfigError

    raw = {
        "algo": "sac",
        "env": {"id": "RollingContactGoal-Carrot-v1"},
        "hyperparams": {"policy": "MlpPolicy", "replay_buffer_class": name},
    }
    with pytest.raises(ConfigError, match=f"{name} needs a Dict observation"):
        parse_config(raw)


def test_sac_builds_with_the_class_directly() -> None:
    venv = _venv(observation="goal_frame")
    model = SAC(
        "MultiInputPolicy", venv, replay_buffer_class=GoalFrameHerReplayBuffer,
        learning_starts=10**6, buffer_size=500, policy_kwargs={"net_arch": [8]}, device="cpu",
    )  # fmt: skip
    model.learn(60)
    sample = model.replay_buffer.sample(8)
    width = kernels.N_FEATURES + kernels.goal_frame_width(True, True)
    assert sample.observations["observation"].shape == (8, width)


def test_dummy_vec_env_of_goal_envs_relabels_as_the_native_env() -> None:
    """HER calls ``env_method(..., indices=[0])``: through a DummyVecEnv of gymnasium.make
    goal envs (wrappers included) it reaches the same engine method."""
    from agents.envs import make_vec_env

    kwargs = {"task": "full", "observation": "goal_frame"}
    dummy = make_vec_env("RollingContactGoal-Carrot-v1", kwargs, 2, seed=0, vec_env="dummy")
    native = make_vec_env("RollingContactGoal-Carrot-v1", kwargs, 2, seed=0, vec_env="native")
    obs = native.reset()
    goals = obs["desired_goal"][::-1].copy()
    a = dummy.env_method("relabel_observations", obs["observation"], goals, None, indices=[0])
    b = native.env_method("relabel_observations", obs["observation"], goals, None, indices=[0])
    np.testing.assert_array_equal(a[0], b[0])
    assert np.abs(a[0] - obs["observation"]).max() > 1e-3  # the goals differ


# ----------------------------------------------------------------------------- v2 (atlas)
# tests/envs/test_atlas_relabel.py: the atlas engine's relabelled block is the step's to
# float32 storage (measured 5.2e-6 worst, 2e-5 allowed); here the reference goal is also
# decoded from its float32 encoding (its point, n_s and R move by ~1e-7), the same order.
ATOL_V2 = 2e-5


def _v2_goal_state(engine: Any, code: np.ndarray) -> np.ndarray:
    """The atlas state vector ``[chart, a, b, q]`` of a "full" goal encoding ``(p - c) /
    size, n_s, R[:, 0], R[:, 1]``: the point located on the atlas (the kernels' locate),
    the rest in numpy (``A* = F R*``, ``F`` the contact frame rows there)."""
    from rolling_env.envs import atlas_kernels as ak
    from rolling_env.envs.atlas_config import contact_frames
    from rolling_env.kinematics.orientation import rotation_to_quaternion

    geometry = engine.config.geometry
    point = geometry.centre + geometry.size * code[:3].astype(np.float64)
    chart, a, b, margin = ak.locate_encoded(geometry.packed, point, engine.aconsts)
    assert margin > 0.0
    _, frames, _ = contact_frames(engine.config, np.array([chart]), np.array([a]), np.array([b]))
    c0 = code[6:9] / np.linalg.norm(code[6:9])
    c1 = code[9:12] - (c0 @ code[9:12]) * c0
    c1 /= np.linalg.norm(c1)
    rotation = np.stack([c0, c1, np.cross(c0, c1)], axis=1)  # R* (body -> object frame)
    quaternion = rotation_to_quaternion(frames[0] @ rotation)  # A* = F R*
    return np.array([chart, a, b, *quaternion])


def test_v2_relabelled_transitions_are_consistent() -> None:
    """GoalFrameHerReplayBuffer on a v2 goal env (the atlas engine, the capsule): the
    relabelled next observations are those of a fresh v2 env reset to the stored state and
    the new goal, the rewards compute_reward's of the new goal."""
    venv = RollingContactSB3VecEnv(
        3, goal_conditioned=True, seed=0, max_episode_steps=15, object="capsule", task="full",
        **ATLAS_VERSIONS["v2"],
    )  # fmt: skip
    buffer = _buffer(GoalFrameHerReplayBuffer, venv)
    _fill(venv, [buffer], 60)
    data, batch, env_index, obs, nxt, stored, infos = _virtual_samples(buffer, 30)
    check = gym.make("RollingContactGoal-v2", object="capsule", task="full")
    changed = 0
    for i in range(len(batch)):
        goal = _v2_goal_state(venv.engine, nxt["desired_goal"][i])
        reference, _ = check.reset(options={"initial_state": infos[i]["state"], "goal": goal})
        np.testing.assert_allclose(reference["desired_goal"], nxt["desired_goal"][i], atol=1e-6)
        np.testing.assert_allclose(
            nxt["observation"][i], reference["observation"], rtol=0, atol=ATOL_V2
        )
        np.testing.assert_array_equal(nxt["achieved_goal"][i], reference["achieved_goal"])
        changed += np.abs(stored[i] - nxt["observation"][i]).max() > 1e-3
    assert changed >= len(batch) // 2, changed  # most relabelled goals are other goals
    _check_observation_and_reward(venv, buffer, data, batch, env_index, obs, nxt, infos)
    sample = buffer.sample(16)  # SB3's own sampling path (real and virtual) runs
    assert sample.observations["observation"].shape == (16, venv.engine.obs_dim - 12)


def test_v2_dummy_vec_env_of_goal_envs_relabels_as_the_native_env() -> None:
    from agents.envs import make_vec_env

    kwargs = {"object": "capsule", "task": "full"}
    dummy = make_vec_env("RollingContactGoal-v2", kwargs, 2, seed=0, vec_env="dummy")
    native = make_vec_env("RollingContactGoal-v2", kwargs, 2, seed=0, vec_env="native")
    obs = native.reset()
    goals = obs["desired_goal"][::-1].copy()
    a = dummy.env_method("relabel_observations", obs["observation"], goals, None, indices=[0])
    b = native.env_method("relabel_observations", obs["observation"], goals, None, indices=[0])
    np.testing.assert_array_equal(a[0], b[0])
    assert np.abs(a[0] - obs["observation"]).max() > 1e-3  # the goals differ
