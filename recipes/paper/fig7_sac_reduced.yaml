# The SAC-only comparison of Fig. 7 at reduced scale: the protocol of
# fig7_combined_reduced.yaml (same pretraining run, same change), with MBPO SAC acting
# and training throughout (no planner, no slow phase).
#   fastslow sweep recipes/paper/fig7_sac_reduced.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# Measured: 87-110 s per run after the pretraining (one thread; docs/results.md).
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
  init_from: runs/fig5_sac_reduced/s{seed}
