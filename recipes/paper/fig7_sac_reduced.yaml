# The SAC-only comparison of Fig. 7: the same protocol as fig7_combined_reduced.yaml,
# with MBPO SAC acting and training throughout (no planner, no slow phase).
# Measured on the 2-core machine: 363 s (seed 0; docs/fast_slow.md).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 10000
      gravity: 6.81
agent:
  kind: sac
  total_steps: 12000
  eval_every: 500
  eval_episodes: 3
  random_steps: 1000
model:
  max_epochs: 30
sac:
  updates_per_step: 2
  rollouts_initial: 5000
  rollouts_per_epoch: 2500
run:
  seed: 0
