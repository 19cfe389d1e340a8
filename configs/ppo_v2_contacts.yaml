# ppo_contacts_precision on the whole closed surface (the -v2 ids, geometry="atlas"): the
# same PPO, observation (v2's goal-frame default, the atlas log map), precision reward and
# tolerances, with starts and goals anywhere on the object, caps included (issues 22, 23).
#   python train.py --config configs/ppo_v2_contacts.yaml --object egg --seed 0
description: PPO on the whole surface (v2), goal-frame observation, precision reward, "contacts" task
algo: ppo
env:
  id: RollingContact-v2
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
    reward_type: dense
    terminate_on_success: false
    observation: goal_frame
    precision_bonus: 1.0
hyperparams:
  n_envs: 128
  n_timesteps: !!float 2e6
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
  eval_objects: [carrot, banana, egg]
objects: {}
