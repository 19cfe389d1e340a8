# TQC (sb3-contrib: SAC with truncated quantile critics) + HER on the goal-conditioned variant
# (Dict observations, sparse reward), "contacts" task, with the goal-frame observation
# (observation="goal_frame") and the replay buffer that recomputes its goal-frame block for
# relabelled goals (GoalFrameHerReplayBuffer, agents/her.py; SB3's HerReplayBuffer would keep
# the errors towards the episode's own goal); critic and batch sizes of the RL Zoo's
# TQC+HER robotics settings scaled to this env (3x256 networks instead of 3x512, batch 512 instead of 2048: CPU budget), 25 quantiles,
# 2 critics, 2 of 25 top quantiles dropped per critic, tau 0.05, gamma 0.95, lr 1e-3.
#   python train.py --config configs/tqc_her.yaml --object carrot --seed 0
description: TQC with hindsight experience replay (goal-frame relabelling), goal-frame observation, sparse reward, "contacts" task
algo: tqc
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
    task: contacts
    reward_type: sparse
    observation: goal_frame
hyperparams:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: MultiInputPolicy
  normalize: false
  replay_buffer_class: GoalFrameHerReplayBuffer
  replay_buffer_kwargs:
    n_sampled_goal: 4
    goal_selection_strategy: future
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 512
  gamma: 0.95
  tau: 0.05
  train_freq: 1
  gradient_steps: 2
  learning_rate: !!float 1e-3
  top_quantiles_to_drop_per_net: 2
  policy_kwargs:
    net_arch: [256, 256, 256]
    n_critics: 2
    n_quantiles: 25
eval:
  eval_freq: 25000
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
