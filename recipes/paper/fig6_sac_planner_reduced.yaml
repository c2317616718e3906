# Fig. 6 SAC-adjusted planner at a scale sized for a 2-core CPU; the agent of
# fig6_sac_planner.yaml with the planner of fig7_combined_reduced.yaml, 2,000 steps
# after the change (the first episode SAC's, while the oracle flags the change).
#   fastslow sweep recipes/paper/fig6_sac_planner_reduced.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# Measured: 293-317 s per run after the pretraining (one thread; docs/results.md).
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
  detector: oracle
  planner_steps: 100000       # never back to SAC within the window
  sac_burn_in: 100000         # SAC is not trained within the window
  switch_back: [budget]
run:
  seed: 0
  init_from: runs/fig5_sac_reduced/s{seed}
