"""Which dense reward PPO learns the v1 "contacts" task with (issue 13): a quick A/B.

Trains PPO on the batched SB3 env (carrot, ``task="contacts"``, the v1 ids' defaults with
the reward settings below) and evaluates it every sixth of the budget on 200
deterministic 200-step episodes: held success (``is_success`` at the last step), reach
rate, and how the failures split (object contact inside / sphere contact outside
tolerance: the local optimum of the v0 reward). Prints one JSON line per evaluation.
Outputs stay out of git (``--output`` writes the curve as JSON wherever you say).

Usage::

    python benchmarks/reward_ppo.py --reward tolerance --steps 6e5        # v1 reward
    python benchmarks/reward_ppo.py --reward total --bonus 0               # v0's reward
    python benchmarks/reward_ppo.py --reward per_term --goal-tolerance 0.01  # loose tier
    python benchmarks/reward_ppo.py --v0                                   # the v0 id
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np

import rolling_env  # noqa: F401 - registers the ids
from rolling_env.envs.registration import VERSIONS


def evaluate(model: Any, venv: Any, env_id: str, kwargs: dict[str, Any], seed: int) -> dict:
    """Held success, reach rate and the failure split over 200 test episodes."""
    n = 200
    envs = gym.make_vec(env_id, num_envs=n, **kwargs)
    obs, _ = envs.reset(seed=10_000 + seed)
    tol_object, tol_sphere, _ = envs.unwrapped.engine.config.goals.tolerances
    done = np.zeros(n, bool)
    reached = np.zeros(n, bool)
    final = {k: np.zeros(n) for k in ("is_success", "distance_object", "distance_sphere")}
    for _ in range(200):
        action, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
        obs, _, terminated, truncated, info = envs.step(action)
        live = ~done
        reached |= live & info["is_success"]
        for key in final:
            final[key][live] = info[key][live]
        final["is_success"][live & terminated] = 0.0  # ended off the surface: a failure
        done |= terminated | truncated
    envs.close()
    fail = final["is_success"] < 0.5
    inside_out = (final["distance_object"] <= tol_object) & (final["distance_sphere"] > tol_sphere)
    return {
        "held": float(np.mean(~fail)),
        "reach": float(reached.mean()),
        "failures_object_in_sphere_out": float(np.mean(inside_out[fail])) if fail.any() else 0.0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reward", default="tolerance", choices=["total", "per_term", "tolerance"])
    parser.add_argument("--bonus", type=float, default=VERSIONS["v1"]["success_bonus"])
    parser.add_argument("--goal-tolerance", type=float, default=None, help="v0-style, metres")
    parser.add_argument("--v0", action="store_true", help="the RollingContact-Carrot-v0 id as is")
    parser.add_argument("--steps", type=float, default=6e5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", help="write the learning curve (JSON) here")
    args = parser.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from rolling_env.envs import RollingContactSB3VecEnv

    torch.set_num_threads(1)
    if args.v0:
        env_id, kwargs = "RollingContact-Carrot-v0", {"task": "contacts", **VERSIONS["v0"]}
    else:
        env_id = "RollingContact-Carrot-v1"
        kwargs = {**VERSIONS["v1"], "task": "contacts", "dense_scaling": args.reward}
        kwargs.update(success_bonus=args.bonus, goal_tolerance=args.goal_tolerance)
    start = time.time()
    venv = RollingContactSB3VecEnv(32, seed=args.seed, object="carrot", **kwargs)
    venv = VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True, gamma=0.98)
    model = PPO(
        "MlpPolicy", venv, n_steps=128, batch_size=1024, n_epochs=10, gamma=0.98,
        gae_lambda=0.95, learning_rate=lambda left: 1e-3 * left, clip_range=0.2, seed=args.seed,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]},
                       "activation_fn": torch.nn.Tanh, "log_std_init": -0.5},
    )  # fmt: skip
    chunk = int(args.steps) // 6
    curve = []
    for k in range(6):
        model.learn(chunk, reset_num_timesteps=k == 0)
        point = evaluate(model, venv, env_id, kwargs, args.seed)
        point.update(steps=(k + 1) * chunk, wall_s=round(time.time() - start))
        curve.append(point)
        print(json.dumps(point), flush=True)
    if args.output:
        with open(args.output, "w") as handle:
            json.dump({"args": vars(args), "curve": curve}, handle)


if __name__ == "__main__":
    main()
