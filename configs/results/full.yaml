# The results grid of RESULTS.md (issue 13): python scripts/make_results.py --budget full
#
# PPO (configs/ppo_contacts.yaml, configs/ppo_full.yaml: 128-256 native batched envs, large
# batches, 5 epochs) on the "object", "contacts" and "full" tasks x carrot, banana, egg x 5
# seeds; SAC+HER and TD3 on "contacts" x carrot x 5 seeds with much smaller budgets (they run
# ~100x fewer env steps/s); random actions and the scripted model-based reference on every
# task and object (the 0 and 1 of the normalised scores).
#
# Sized for ~40 min on the 2-core machine (2 trials at a time), estimated from the measured
# training speeds (benchmarks/results/ppo_configs.md): PPO ~20k env steps/s per core with two
# trials side by side, so 1.5M steps ~75 s + ~15 evaluations; SAC/TD3 ~300-500 steps/s.
# Episodes never end on success (held success at step 200).
name: results-full
description: PPO (object, contacts, full) x 3 objects x 5 seeds; SAC+HER, TD3 on contacts/carrot
storage: runs/results
search: grid
experiments:
  - config: configs/ppo_contacts.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {hyperparams.n_timesteps: 1500000, eval.eval_freq: 100000}
  - config: configs/ppo_full.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {hyperparams.n_timesteps: 1500000, eval.eval_freq: 100000}
  - config: configs/ppo_contacts.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {env.kwargs.task: object, hyperparams.n_timesteps: 500000, eval.eval_freq: 50000}
  - config: configs/sac_her.yaml
    objects: [carrot]
    seeds: [0, 1, 2, 3, 4]
    set:
      env.id: RollingContactGoal-v1
      env.kwargs.task: contacts
      hyperparams.n_timesteps: 30000
      eval.eval_freq: 5000
      eval.eval_objects: [carrot]
  - config: configs/td3.yaml
    objects: [carrot]
    seeds: [0, 1, 2, 3, 4]
    set:
      env.id: RollingContact-v1
      env.kwargs.task: contacts
      env.kwargs.terminate_on_success: false
      hyperparams.n_timesteps: 30000
      eval.eval_freq: 5000
      eval.eval_objects: [carrot]
baselines:
  policies: [scripted, random]
  n_episodes: 100
  config: configs/ppo_contacts.yaml
