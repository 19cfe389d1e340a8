# Quickstart: PPO that reaches a useful "object"-task policy on the default object (carrot)
# in under two minutes on 2 CPU cores (40 s on an unloaded machine, see RESULTS.md).
#   python train.py --config configs/quickstart.yaml
description: quickstart PPO on carrot, "object" task
algo: ppo
env:
  id: RollingContact-Carrot-v0
  kwargs:
    # physical settings pinned so results do not move with library defaults
    sphere_radius: 0.01
    control_dt: 0.05
    substeps: 1
    max_angular_speed: 5.0
    goal_tolerance: 0.01
    object: carrot
    task: object
    reward_type: dense
    terminate_on_success: true
hyperparams:
  n_envs: 32
  n_timesteps: !!float 2.5e5
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: lin_1e-3
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -0.5
eval:
  eval_freq: 25000
  n_eval_episodes: 50
  n_eval_envs: 50
  n_final_eval_episodes: 100
  checkpoint_freq: 50000
