# Fig. 6 plain CEM on a fresh model under the changed gravity, at a scale sized for a
# 2-core CPU; the agent of fig6_planner_fresh.yaml with the planner of
# fig6_planner_pretrained_reduced.yaml, 2,000 steps (the first episode random).
#   fastslow sweep recipes/paper/fig6_planner_fresh_reduced.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# Measured: 207-213 s per run (one thread; docs/results.md).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 0
      gravity: 6.81
agent:
  kind: planner
  total_steps: 2000
  eval_every: 500
  eval_episodes: 3
  random_steps: 250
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
