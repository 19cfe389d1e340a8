# PPO on the Box variant with the native batched env (RollingContactSB3VecEnv).
# Layout close to an RL Baselines3 Zoo hyperparams file; see docs/training.md.
#   python train.py --config configs/ppo.yaml --object carrot --seed 0
description: PPO, dense reward, "object" task by default, v1 (held success) (--task via env.kwargs or objects.*)
algo: ppo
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
  n_envs: 32
  n_timesteps: !!float 3e5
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
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -0.5
eval:
  eval_freq: 20000
  n_eval_episodes: 50
  n_eval_envs: 50
  n_final_eval_episodes: 100
  checkpoint_freq: 100000
  eval_objects: [carrot, banana, egg]
# Per-object overrides, deep-merged over everything above for --object NAME, e.g.
#   objects:
#     banana:
#       hyperparams: {n_timesteps: !!float 5e5}
#       env: {kwargs: {sphere_radius: 0.015}}
objects: {}
