# The results grid of RESULTS.md (issue 13): python scripts/make_results.py --budget full
#
# PPO (configs/ppo_contacts.yaml, configs/ppo_full.yaml: 128-256 native batched envs, large
# batches, 5 epochs) on the "object", "contacts" and "full" tasks x carrot, banana, egg x 5
# seeds; SAC+HER and TD3 on "contacts" x carrot x 5 seeds with much smaller budgets (they run
# ~100x fewer env steps/s); random actions and the scripted model-based reference on every
# task and object (the 0 and 1 of the normalised scores).
#
# Sized for ~40 min on the 2-core machine (2 trials at a time), estimated from measured runs
# (not yet run as a whole): PPO ppo_contacts 400k steps took 27-33 s of training per trial
# with two trials side by side at load 9 (~13k env steps/s each), so a 1.2M-step run is
# ~90 s + 12 periodic and 3 final evaluations, ~115 s per trial: 30 such trials + 15 short
# "object" trials ~65 min of CPU; SAC+HER and TD3 (~300 env steps/s, RESULTS.md of 0.1.0) 20k
# steps ~100 s each, 10 trials ~17 min of CPU; total ~82 min of CPU over 2 cores ~41 min.
# A changed budget: make_results.py refuses the runs of the old configuration, and
# --retrain-changed moves them aside (runs.changed-N/) and trains them again.
# Episodes never end on success (held success at step 200).
name: results-full
description: PPO (object, contacts, full) x 3 objects x 5 seeds; SAC+HER, TD3 on contacts/carrot
storage: runs/results
search: grid
experiments:
  - config: configs/ppo_contacts.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {hyperparams.n_timesteps: 1200000, eval.eval_freq: 100000}
  - config: configs/ppo_full.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {hyperparams.n_timesteps: 1200000, eval.eval_freq: 100000}
  - config: configs/ppo_contacts.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {env.kwargs.task: object, hyperparams.n_timesteps: 300000, eval.eval_freq: 50000}
  - config: configs/sac_her.yaml
    objects: [carrot]
    seeds: [0, 1, 2, 3, 4]
    set:
      env.id: RollingContactGoal-v1
      env.kwargs.task: contacts
      hyperparams.n_timesteps: 20000
      eval.eval_freq: 5000
      eval.eval_objects: [carrot]
  - config: configs/td3.yaml
    objects: [carrot]
    seeds: [0, 1, 2, 3, 4]
    set:
      env.id: RollingContact-v1
      env.kwargs.task: contacts
      env.kwargs.terminate_on_success: false
      hyperparams.n_timesteps: 20000
      eval.eval_freq: 5000
      eval.eval_objects: [carrot]
baselines:
  policies: [scripted, random]
  n_episodes: 100
  config: configs/ppo_contacts.yaml
