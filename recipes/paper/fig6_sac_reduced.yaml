# Fig. 6 SAC adaptation at a scale sized for a 2-core CPU; the agent of fig6_sac.yaml.
# Starts from the end of the reduced Fig. 5 SAC run of the same seed (10,000 steps):
#   fastslow sweep recipes/paper/fig5_sac_reduced.yaml --seeds 0 1 2
#   fastslow sweep recipes/paper/fig6_sac_reduced.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# The window after the change is 2,000 steps instead of 10,000, the model-only burn-in
# 500 instead of 2,500; 2 SAC updates per real step; 3 evaluation episodes every 500.
# Measured: 97-103 s per run after the pretraining (one thread; docs/results.md).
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
  retrain_delay: 500
run:
  seed: 0
  init_from: runs/fig5_sac_reduced/s{seed}
