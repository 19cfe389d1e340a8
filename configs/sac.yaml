# SAC on the Box variant (off-policy: small budgets on this 2-core machine).
#   python train.py --config configs/sac.yaml --object carrot --seed 0
description: SAC, dense reward, "object" task, v1 (held success)
algo: sac
env:
  id: RollingContact-v1
  kwargs:
    # physical settings pinned so results do not move with library defaults
    sphere_radius: 0.01
    control_dt: 0.05
    substeps: 1
    max_angular_speed: 5.0
    # the v1 tolerances (tight tier): 5 mm on the object, 0.3 rad on the sphere, 0.2 rad spin
    goal_tolerance: null
    object_tolerance: 0.005
    sphere_tolerance: 0.3
    spin_tolerance: 0.2
    task: object
    reward_type: dense
    # held success: episodes do not end on success (success = within tolerance at step 200)
    terminate_on_success: false
hyperparams:
  n_envs: 8
  n_timesteps: !!float 4e4
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  buffer_size: 100000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  learning_rate: !!float 1e-3
  ent_coef: auto
  policy_kwargs:
    net_arch: [128, 128]
eval:
  eval_freq: 5000
  n_eval_episodes: 50
  n_eval_envs: 50
  n_final_eval_episodes: 100
  checkpoint_freq: 20000
# Per-object overrides, deep-merged over everything above for --object NAME, e.g.
#   objects:
#     banana:
#       hyperparams: {n_timesteps: !!float 5e5}
#       env: {kwargs: {sphere_radius: 0.015}}
objects: {}
