# Fig. 6 plain CEM on the SAC-pretrained model, at a scale sized for a 2-core CPU; the
# agent of fig6_planner_pretrained.yaml. Starts from the reduced Fig. 5 SAC run:
#   fastslow sweep recipes/paper/fig6_planner_pretrained_reduced.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# 2,000 planner steps after the change instead of 10,000; iCEM with population 64,
# horizon 15, 3 iterations (the planner of fig7_combined_reduced.yaml) instead of CEM
# with 350 x 30 x 5; 3 evaluation episodes every 500 steps.
# Measured: 256-262 s per run after the pretraining (one thread; docs/results.md).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 10000
      gravity: 6.81
agent:
  kind: planner
  total_steps: 12000
  eval_every: 500
  eval_episodes: 3
  random_steps: 0
model:
  max_epochs: 30
planner:
  prior: zero
  horizon: 15
  population: 64
  elites: 8
  iterations: 3
  noise_beta: 2.0
  population_decay: 1.25
  keep_elites: 0.3
run:
  seed: 0
  init_from: runs/fig5_sac_reduced/s{seed}
