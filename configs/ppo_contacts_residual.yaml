# Residual RL (issue 22): the scripted model-based reference action plus a learned PPO
# correction, a = clip(a_ref + 0.3 c, -1, 1) (env.residual, agents/residual.py), on the
# settings of ppo_contacts_precision (goal-frame observation, precision reward). A zero
# correction is the scripted reference exactly, so training starts from the reference and
# learns what improves on it. Reported as its own row, separate from pure RL; the
# exploration noise is kept small (log_std_init -1.0: std 0.37 x 0.3 of the action range).
#   python train.py --config configs/ppo_contacts_residual.yaml --object carrot --seed 0
description: residual RL, the scripted reference plus a PPO correction (scale 0.3), goal-frame observation, precision reward, "contacts" task, v1 (exact rolling)
algo: ppo
env:
  id: RollingContact-v1
  residual: {scale: 0.3}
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
  n_timesteps: !!float 1e6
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
    log_std_init: -1.0
eval:
  eval_freq: 100000
  n_eval_episodes: 50
  n_eval_envs: 50
  n_final_eval_episodes: 100
  checkpoint_freq: 250000
  eval_objects: [carrot, banana, egg]
objects: {}
