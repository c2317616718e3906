# Fig. 7 at a scale sized for a 2-core CPU; the protocol of fig7_combined.yaml shrunk
# 12.5x in steps. Starts from the end of the reduced Fig. 5 SAC run of the same seed
# (10,000 steps, shared with fig7_sac_reduced.yaml and the Fig. 6 and 8 recipes):
#   fastslow sweep recipes/paper/fig5_sac_reduced.yaml --seeds 0 1 2
#   fastslow sweep recipes/paper/fig7_combined_reduced.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# After the change: 800 planner steps with SAC training from 200 steps after the change,
# 2,000 steps in all; 2 SAC updates per real step; iCEM (population 64) for planning.
# Measured: 195-333 s per run after the pretraining (one thread; docs/results.md).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 10000
      gravity: 6.81
agent:
  kind: fast_slow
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
planner:
  prior: sac
  horizon: 15
  population: 64
  elites: 8
  iterations: 3
  noise_beta: 2.0
  population_decay: 1.25
  keep_elites: 0.3
switching:
  planner_steps: 800
  sac_burn_in: 200
  switch_back: [budget]
run:
  seed: 0
  init_from: runs/fig5_sac_reduced/s{seed}
