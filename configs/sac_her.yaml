# SAC + HER on the goal-conditioned variant (Dict observations, sparse reward).
#   python train.py --config configs/sac_her.yaml --object carrot --seed 0
description: SAC with hindsight experience replay, sparse reward, "object" task
algo: sac
env:
  id: RollingContactGoal-v1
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
    reward_type: sparse
hyperparams:
  n_envs: 8
  n_timesteps: !!float 3e4
  policy: MultiInputPolicy
  normalize: false
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs:
    n_sampled_goal: 4
    goal_selection_strategy: future
  buffer_size: 100000
  learning_starts: 2000
  batch_size: 256
  gamma: 0.95
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  learning_rate: !!float 1e-3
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
