# The baseline grid of RESULTS.md (formerly scripts/run_grid.py): PPO and SAC + HER on the
# "object" and "contacts" tasks, every built-in object, seeds 0-2, plus the scripted
# controller and random actions on each task. 36 training trials + 4 evaluations.
#   python train.py sweep --config configs/sweeps/baselines.yaml              # local, 2 CPUs
#   python train.py sweep --config configs/sweeps/baselines.yaml --address HEAD_IP:6379
#   python train.py sweep --resume runs/sweeps/baselines                      # after a stop
#   RESULTS.md itself: python scripts/make_results.py --budget full (configs/results/full.yaml)
name: baselines
description: PPO and SAC+HER baselines, 2 tasks x 3 objects x 3 seeds, with scripted/random
storage: runs/sweeps
search: grid
experiments:
  - config: configs/ppo.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2]
    set: {env.kwargs.task: object, hyperparams.n_timesteps: 300000}
  - config: configs/ppo.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2]
    set: {env.kwargs.task: contacts, hyperparams.n_timesteps: 600000}
  - config: configs/sac_her.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2]
    set: {env.kwargs.task: object, hyperparams.n_timesteps: 25000}
  - config: configs/sac_her.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2]
    set: {env.kwargs.task: contacts, hyperparams.n_timesteps: 40000}
baselines:
  policies: [scripted, random]
  n_episodes: 100
  config: configs/ppo.yaml
