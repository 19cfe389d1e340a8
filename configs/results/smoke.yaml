# Smoke grid of scripts/make_results.py (tests/agents/test_results.py runs it end to end):
# two PPO layouts x "contacts" x carrot x 3 seeds with tiny budgets, a generalist on a bank of
# 2 random shapes x 2 seeds (evaluated zero-shot on carrot and a held-out shape), plus the
# random and scripted baselines. Checks the pipeline (sweep, evaluation, statistics, curves, report),
# not the policies: its numbers mean nothing.
#   python scripts/make_results.py --budget smoke
name: results-smoke
description: smoke grid of make_results.py (tiny budgets; numbers meaningless)
storage: runs/results
search: grid
experiments:
  - config: configs/ppo_contacts.yaml
    objects: [carrot]
    seeds: [0, 1, 2]
    set: &tiny
      hyperparams.n_timesteps: 2048
      hyperparams.n_envs: 16
      hyperparams.n_steps: 64
      hyperparams.batch_size: 512
      hyperparams.n_epochs: 2
      eval.eval_freq: 1024
      eval.n_eval_episodes: 8
      eval.n_eval_envs: 8
      eval.n_final_eval_episodes: 8
      eval.checkpoint_freq: 0
      eval.eval_objects: [carrot]
  - config: configs/ppo.yaml
    objects: [carrot]
    seeds: [0, 1, 2]
    set:
      <<: *tiny
      hyperparams.n_envs: 8
      hyperparams.n_steps: 128
      hyperparams.batch_size: 256
      hyperparams.n_epochs: 4
      env.id: RollingContact-v1
      env.kwargs.task: contacts
      env.kwargs.terminate_on_success: false
  - config: configs/ppo_random.yaml
    objects: [random]
    seeds: [0, 1]
    set:
      <<: *tiny
      env.kwargs.random_objects: 2
      eval.eval_objects: [carrot, random-10000]
baselines:
  policies: [scripted, random]
  n_episodes: 8
  config: configs/ppo_contacts.yaml
