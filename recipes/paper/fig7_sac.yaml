# The SAC-only comparison of Fig. 7: the same protocol as fig7_combined.yaml (same
# pretraining run, same change), with MBPO SAC acting and training throughout.
#   fastslow sweep recipes/paper/fig7_sac.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 125000
      gravity: 6.81
agent:
  kind: sac
  total_steps: 145000
  eval_every: 2500
  eval_episodes: 10
  random_steps: 7500          # the paper's burn-in
model:
  hidden_layers: 2
  hidden_size: 200
  max_epochs: 100
  weighting: after_change
  new_sample_weight: 5.0
sac:
  rollout_length: 10
  rollouts_initial: 10000
  rollouts_per_epoch: 5000
  updates_per_step: 20
  real_ratio: 0.0
run:
  seed: 0
  init_from: runs/fig5_sac/s{seed}
