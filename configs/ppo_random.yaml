# The generalist (issue 14): PPO on the "contacts" task over the bank of 64 seeded random
# shapes (RollingContact-Random-v1: object="random", random_seed 0; each episode rolls on one
# shape, redrawn at every reset), with the settings of configs/ppo_contacts.yaml. The final
# evaluation is zero-shot: the built-in carrot, banana and egg, and 8 held-out random shapes
# (the first 8 seeds >= 10000 whose fit passes the quality check; the bank never draws them).
# RESULTS.md adds the real scans of ../shared/data (configs/results/full.yaml).
#   python train.py --config configs/ppo_random.yaml --seed 0
description: PPO generalist on 64 random shapes, "contacts" task, v1 (exact rolling)
algo: ppo
env:
  id: RollingContact-Random-v1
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
    reward_type: dense
    terminate_on_success: false
hyperparams:
  n_envs: 128
  n_timesteps: !!float 3e6
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 64
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [256, 256], vf: [256, 256]}
    activation_fn: tanh
    log_std_init: -0.5
eval:
  eval_freq: 100000
  n_eval_episodes: 50
  n_eval_envs: 50
  n_final_eval_episodes: 100
  checkpoint_freq: 250000
  eval_objects:
    [carrot, banana, egg, random-10000, random-10001, random-10002, random-10003,
     random-10004, random-10005, random-10007, random-10008]
objects: {}
