# Quickstart: PPO on the default object (carrot), "object" task of the v1 env (exact
# rolling, the tight v1 tolerance: 5 mm on the object), held success (episodes do not end on
# success). Large-batch layout of configs/ppo_contacts.yaml. Measured (seed 0, 2 shared cores
# at load 7): held success 0.90 on carrot (0.04 before training) after 18 s of training.
#   python train.py --config configs/quickstart.yaml
description: quickstart PPO on carrot, "object" task, v1 (held success, 5 mm)
algo: ppo
env:
  id: RollingContact-Carrot-v1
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
    object: carrot
    task: object
    reward_type: dense
    terminate_on_success: false
hyperparams:
  n_envs: 128
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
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
