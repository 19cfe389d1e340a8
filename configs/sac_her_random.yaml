# The SAC + HER generalist (issue 14): the goal-conditioned variant over the bank of 64 seeded
# random shapes (RollingContactGoal-Random-v1), "contacts" task, sparse reward; HER relabels
# with compute_reward, which reads each transition's info["object_index"]. Zero-shot final
# evaluation as configs/ppo_random.yaml (carrot, banana, egg, 8 held-out random shapes).
#   python train.py --config configs/sac_her_random.yaml --seed 0
description: SAC + HER generalist on 64 random shapes, sparse reward, "contacts" task
algo: sac
env:
  id: RollingContactGoal-Random-v1
  kwargs:
    object: random
    random_objects: 64
    random_seed: 0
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
hyperparams:
  n_envs: 8
  n_timesteps: !!float 3e4
  policy: MultiInputPolicy
  normalize: false
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs:
    n_sampled_goal: 4
    goal_selection_strategy: future
    # HER relabels through compute_reward, whose distance is the transition's object's:
    # the stored infos (object_index) must reach it
    copy_info_dict: true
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
  eval_objects:
    [carrot, banana, egg, random-10000, random-10001, random-10002, random-10003,
     random-10004, random-10005, random-10007, random-10008]
objects: {}
