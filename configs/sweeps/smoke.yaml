# A 30-trial smoke sweep with tiny budgets (PPO, 3 objects x 5 seeds x 2 learning rates, 2048
# env steps each): checks that a sweep fills every CPU and ends with a results table.
# Recorded run: benchmarks/results/sweep.md.
#   python train.py sweep --config configs/sweeps/smoke.yaml                    # 2 CPUs
#   python train.py sweep --config configs/sweeps/smoke.yaml --address HEAD_IP:6379
name: smoke
description: PPO, 30 short trials (objects x seeds x learning rate), object task
storage: runs/sweeps
experiments:
  - config: configs/ppo.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set:
      env.kwargs.task: object
      hyperparams.n_timesteps: 2048
      hyperparams.n_envs: 8
      hyperparams.n_steps: 64
      hyperparams.batch_size: 256
      hyperparams.n_epochs: 2
      eval.eval_freq: 0
      eval.checkpoint_freq: 1024
      eval.n_final_eval_episodes: 10
      eval.n_eval_envs: 10
    grid:
      hyperparams.learning_rate: [3.0e-4, 1.0e-3]
