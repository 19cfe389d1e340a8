# The results grid of RESULTS.md (issues 13 and 14): python scripts/make_results.py --budget full
#
# PPO (configs/ppo_contacts.yaml, configs/ppo_full.yaml: 128-256 native batched envs,
# 256x256 networks, 10 epochs) on "contacts" x carrot, banana, egg x 5 seeds (2M steps;
# evaluated on all three), "object" x carrot, banana, egg x 5 seeds (200k) and "full" x
# carrot x 5 seeds (600k); the generalists (configs/ppo_random.yaml 2M steps,
# configs/sac_her_random.yaml 20k) on the 64-shape random bank x 5 seeds, evaluated zero-shot
# on carrot, banana, egg, the real scans of ../shared/data and 8 held-out random shapes;
# SAC+HER and TD3 on "contacts" x carrot x 5 seeds with much smaller budgets (they run ~100x
# fewer env steps/s); random actions and the scripted model-based reference on every task and
# evaluated object (the 0 and 1 of the normalised scores). Sized for about two hours on the
# 2-core machine (2 trials at a time; PPO with these settings runs 3.5k-7k env steps/s per
# trial). A changed budget: make_results.py refuses the runs of the old configuration, and
# --retrain-changed moves them aside (runs.changed-N/) and trains them again. Episodes never
# end on success (held success at step 200).
name: results-full
description: PPO contacts and full on carrot, object on 3 objects, x 5 seeds; SAC+HER, TD3 on contacts/carrot
storage: runs/results
search: grid
experiments:
  - config: configs/ppo_contacts.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {hyperparams.n_timesteps: 2000000, eval.eval_freq: 250000}
  - config: configs/ppo_full.yaml
    objects: [carrot]
    seeds: [0, 1, 2, 3, 4]
    set: {hyperparams.n_timesteps: 600000, eval.eval_freq: 150000}
  - config: configs/ppo_contacts.yaml
    objects: [carrot, banana, egg]
    seeds: [0, 1, 2, 3, 4]
    set: {env.kwargs.task: object, hyperparams.n_timesteps: 200000, eval.eval_freq: 50000}
  - config: configs/sac_her.yaml
    objects: [carrot]
    seeds: [0, 1, 2, 3, 4]
    set:
      env.id: RollingContactGoal-v1
      env.kwargs.task: contacts
      hyperparams.n_timesteps: 10000
      eval.eval_freq: 5000
      eval.eval_objects: [carrot]
  - config: configs/td3.yaml
    objects: [carrot]
    seeds: [0, 1, 2, 3, 4]
    set:
      env.id: RollingContact-v1
      env.kwargs.task: contacts
      env.kwargs.terminate_on_success: false
      hyperparams.n_timesteps: 10000
      eval.eval_freq: 5000
      eval.eval_objects: [carrot]
  - config: configs/ppo_random.yaml
    objects: [random]
    seeds: [0, 1, 2, 3, 4]
    set:
      hyperparams.n_timesteps: 2000000
      eval.eval_freq: 250000
      eval.eval_objects:
        [carrot, banana, egg, ../shared/data/ycb_banana/banana_scan.obj,
          ../shared/data/ycb_masterchefcan/scan.obj, random-10000, random-10001, random-10002, random-10003,
          random-10004, random-10005, random-10007, random-10008]
  - config: configs/sac_her_random.yaml
    objects: [random]
    seeds: [0, 1, 2, 3, 4]
    set:
      hyperparams.n_timesteps: 20000
      eval.eval_freq: 10000
      eval.eval_objects:
        [carrot, banana, egg, ../shared/data/ycb_banana/banana_scan.obj,
          ../shared/data/ycb_masterchefcan/scan.obj, random-10000, random-10001, random-10002, random-10003,
          random-10004, random-10005, random-10007, random-10008]
baselines:
  policies: [scripted, random]
  n_episodes: 100
  config: configs/ppo_contacts.yaml
