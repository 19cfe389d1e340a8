# RL Baselines3 Zoo hyperparameters for PPO, the settings of configs/ppo.yaml in Zoo format
# (tests/test_ecosystem.py checks that the two agree). One entry per registered Box id; the
# env_kwargs pin the physical settings, the v1 tolerances (5 mm, 0.3 rad, 0.2 rad), held
# success (terminate_on_success: false) and the "object" task (the ids' default task is
# "contacts", which this small-batch PPO learns slowly; configs/ppo_contacts.yaml).
#
#   python -m rl_zoo3.train --algo ppo --env RollingContact-Carrot-v1 \
#       --gym-packages rolling_env -conf configs/zoo/ppo.yml
#
# Differences from train.py (Zoo's own machinery): Zoo steps 32 single envs in a DummyVecEnv
# (train.py uses the native batched env, same dynamics, faster) and evaluates with its own
# EvalCallback. See docs/ecosystem.md.
RollingContact-v1: &ppo
  n_envs: 32
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: lin_1e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-0.5)"
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_kwargs: &physics
    sphere_radius: 0.01
    control_dt: 0.05
    substeps: 1
    max_angular_speed: 5.0
    goal_tolerance: null
    object_tolerance: 0.005
    sphere_tolerance: 0.3
    spin_tolerance: 0.2
    task: object
    reward_type: dense
    terminate_on_success: false

RollingContact-Carrot-v1: *ppo
RollingContact-Banana-v1: *ppo
RollingContact-Egg-v1: *ppo
