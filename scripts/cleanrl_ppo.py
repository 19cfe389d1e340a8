"""CleanRL-style single-file PPO (continuous actions) over ``gymnasium.make_vec``.

One file, only torch + gymnasium + numpy, in the spirit of CleanRL's
``ppo_continuous_action.py``, run on the native batched env (``gym.make_vec`` of a
``RollingContact-*`` id returns :class:`rolling_env.envs.RollingContactVectorEnv`). The defaults
are the PPO settings of configs/ppo.yaml (32 envs x 128 steps, 10 epochs, minibatch 1024,
gamma 0.98, GAE 0.95, lr 1e-3 annealed linearly, clip 0.2, tanh 64x64 actor and critic,
log std -0.5, observation and reward normalisation)::

    python scripts/cleanrl_ppo.py --env-id RollingContact-Carrot-v1 --total-timesteps 300000

Autoreset. Both Gymnasium 1.x modes are handled, read from ``envs.metadata["autoreset_mode"]``:

- NEXT_STEP (the native env's mode today): the step after an episode ends only resets that
  row (its action is ignored, reward 0). Such "reset steps" are masked out of the loss, and a
  truncated episode bootstraps from the observation returned with ``truncated`` (the true last
  observation in this mode).
- SAME_STEP: the reset happens inside the ending step; the last observation is
  ``infos["final_obs"]`` (rows where ``infos["_final_obs"]``), used for the truncation bootstrap.

Prints one line per update (success rate and return of the episodes that ended) and returns
the per-update statistics from :func:`main` (used by tests/test_ecosystem.py).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from torch import nn
from torch.distributions.normal import Normal


@dataclass
class Args:
    env_id: str = "RollingContact-Carrot-v1"
    task: str = "object"
    seed: int = 0
    total_timesteps: int = 300_000
    num_envs: int = 32
    num_steps: int = 128
    learning_rate: float = 1e-3
    anneal_lr: bool = True
    gamma: float = 0.98
    gae_lambda: float = 0.95
    update_epochs: int = 10
    minibatch_size: int = 1024
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -0.5
    torch_threads: int = 1


def parse_args(argv: Sequence[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for name, default in vars(Args()).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(default, bool):
            parser.add_argument(flag, type=lambda s: s.lower() in ("1", "true", "yes"))
        else:
            parser.add_argument(flag, type=type(default))
    parser.set_defaults(**vars(Args()))
    return Args(**vars(parser.parse_args(argv)))


def layer_init(layer: nn.Linear, std: float = np.sqrt(2), bias: float = 0.0) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, log_std_init: float) -> None:
        super().__init__()
        self.critic = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, act_dim), std=0.01),
        )
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), log_std_init))

    def get_value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x)

    def get_action_and_value(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.critic(x)


class RunningMeanStd:
    """Running mean and variance (parallel Welford update), as CleanRL's wrappers keep."""

    def __init__(self, shape: tuple[int, ...] = ()) -> None:
        self.mean = np.zeros(shape)
        self.var = np.ones(shape)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        batch_mean, batch_var, n = x.mean(axis=0), x.var(axis=0), x.shape[0]
        delta, total = batch_mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.var, self.count = m2 / total, total


def main(argv: Sequence[str] | None = None) -> list[dict[str, float]]:
    import rolling_env  # noqa: F401 - registers the ids

    args = parse_args(argv)
    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)  # minibatch shuffling
    envs = gym.make_vec(
        args.env_id, num_envs=args.num_envs, task=args.task, terminate_on_success=True
    )
    mode = envs.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    obs_dim = envs.single_observation_space.shape[0]
    act_dim = envs.single_action_space.shape[0]
    low, high = envs.single_action_space.low, envs.single_action_space.high
    agent = Agent(obs_dim, act_dim, args.log_std_init)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    obs_rms, ret_rms = RunningMeanStd((obs_dim,)), RunningMeanStd()
    returns_acc = np.zeros(args.num_envs)

    def normalize_obs(o: np.ndarray, update: bool = True) -> torch.Tensor:
        if update:
            obs_rms.update(o)
        clipped = np.clip((o - obs_rms.mean) / np.sqrt(obs_rms.var + 1e-8), -10, 10)
        return torch.as_tensor(clipped, dtype=torch.float32)

    shape = (args.num_steps, args.num_envs)
    obs = torch.zeros((*shape, obs_dim))
    actions = torch.zeros((*shape, act_dim))
    logprobs, rewards, dones, values, valid = (torch.zeros(shape) for _ in range(5))

    batch_size = args.num_envs * args.num_steps
    num_updates = max(1, args.total_timesteps // batch_size)
    raw_obs, _ = envs.reset(seed=args.seed)
    next_obs = normalize_obs(raw_obs)
    next_done = torch.zeros(args.num_envs)
    resetting = np.zeros(args.num_envs, dtype=bool)  # NEXT_STEP: this row's next step resets
    ep_return, ep_length = np.zeros(args.num_envs), np.zeros(args.num_envs, dtype=int)
    history: list[dict[str, float]] = []
    start = time.perf_counter()

    for update in range(1, num_updates + 1):
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = (1.0 - (update - 1.0) / num_updates) * (
                args.learning_rate
            )
        finished_returns, finished_success = [], []
        for step in range(args.num_steps):
            obs[step], dones[step] = next_obs, next_done
            valid[step] = torch.as_tensor(~resetting, dtype=torch.float32)
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            values[step], actions[step], logprobs[step] = value.flatten(), action, logprob
            clipped_action = np.clip(action.numpy(), low, high)
            raw_obs, reward, terminated, truncated, infos = envs.step(clipped_action)
            reward = np.where(resetting, 0.0, reward)
            ended = (terminated | truncated) & ~resetting

            ep_return += reward
            ep_length += ~resetting
            for i in np.flatnonzero(ended):
                finished_returns.append(ep_return[i])
                finished_success.append(float(infos["is_success"][i]))
            ep_return[ended], ep_length[ended] = 0.0, 0

            # reward normalisation: divide by the std of the discounted return
            returns_acc = returns_acc * args.gamma * (~ended) + reward
            ret_rms.update(returns_acc[~resetting] if (~resetting).any() else returns_acc)
            scaled = np.clip(reward / np.sqrt(ret_rms.var + 1e-8), -10, 10)

            # truncation: bootstrap from the true last observation of the episode
            if truncated.any():
                last = raw_obs
                if mode == AutoresetMode.SAME_STEP and "final_obs" in infos:
                    last = np.array(raw_obs, copy=True)
                    rows = np.flatnonzero(infos["_final_obs"])
                    last[rows] = np.stack([infos["final_obs"][i] for i in rows])
                trunc_rows = np.flatnonzero(truncated & ~terminated & ~resetting)
                if trunc_rows.size:
                    with torch.no_grad():
                        v_last = agent.get_value(normalize_obs(last[trunc_rows], update=False))
                    scaled[trunc_rows] += args.gamma * v_last.flatten().numpy()

            rewards[step] = torch.as_tensor(scaled, dtype=torch.float32)
            next_obs = normalize_obs(raw_obs)
            next_done = torch.as_tensor(ended, dtype=torch.float32)
            resetting = ended if mode == AutoresetMode.NEXT_STEP else np.zeros_like(ended)

        # generalised advantage estimation; a done (or reset) step cuts the bootstrap
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            lastgaelam = torch.zeros(args.num_envs)
            for t in reversed(range(args.num_steps)):
                if t == args.num_steps - 1:
                    nextnonterminal, nextvalues = 1.0 - next_done, next_value[0]
                else:
                    nextnonterminal, nextvalues = 1.0 - dones[t + 1], values[t + 1]
                delta = rewards[t] + args.gamma * nextvalues * nextnonterminal - values[t]
                lastgaelam = delta + args.gamma * args.gae_lambda * nextnonterminal * lastgaelam
                advantages[t] = lastgaelam * valid[t]
            returns = advantages + values

        b_obs, b_actions = obs.reshape(-1, obs_dim), actions.reshape(-1, act_dim)
        b_logprobs, b_advantages = logprobs.reshape(-1), advantages.reshape(-1)
        b_returns, b_valid = returns.reshape(-1), valid.reshape(-1)
        b_inds = np.flatnonzero(b_valid.numpy())  # reset steps carry no transition
        for _epoch in range(args.update_epochs):
            rng.shuffle(b_inds)
            for start_i in range(0, len(b_inds), args.minibatch_size):
                mb = b_inds[start_i : start_i + args.minibatch_size]
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(
                    b_obs[mb], b_actions[mb]
                )
                ratio = (newlogprob - b_logprobs[mb]).exp()
                mb_adv = b_advantages[mb]
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                pg_loss = torch.max(
                    -mb_adv * ratio,
                    -mb_adv * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef),
                ).mean()
                v_loss = 0.5 * ((newvalue.flatten() - b_returns[mb]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()

        stats = {
            "update": float(update),
            "global_step": float(update * batch_size),
            "episodes": float(len(finished_returns)),
            "success_rate": float(np.mean(finished_success)) if finished_success else np.nan,
            "episode_return": float(np.mean(finished_returns)) if finished_returns else np.nan,
            "value_loss": float(v_loss.item()),
            "steps_per_s": update * batch_size / (time.perf_counter() - start),
        }
        history.append(stats)
        print(
            f"update {update}/{num_updates} step {update * batch_size}: "
            f"{len(finished_returns)} episodes, success {stats['success_rate']:.2f}, "
            f"return {stats['episode_return']:.1f}, {stats['steps_per_s']:.0f} steps/s",
            flush=True,
        )
    envs.close()
    return history


if __name__ == "__main__":
    main()
