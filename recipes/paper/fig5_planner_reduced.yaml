# Fig. 5 planner curve at a scale sized for a 2-core CPU (wall clock: docs/results.md):
#   fastslow sweep recipes/paper/fig5_planner_reduced.yaml --seeds 0 1 2
# Same agent as fig5_planner.yaml; 10,000 real steps instead of 125,000, and the iCEM
# planner of every reduced recipe (population 64, horizon 15, 3 iterations, colored
# noise, kept elites) instead of CEM with 350 x 30 x 5 (iCEM reaches plain CEM's planned
# return with far fewer samples: docs/performance.md); 3 evaluation episodes per 1,000
# steps. (An earlier version with population 100, horizon 30, 5 iterations took 1,769 s
# for seed 0 and reached an eval return of 35.2 at 10,000 steps.)
# Measured: 1,082-1,442 s per run (one thread, two runs at a time; docs/results.md).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: planner
  total_steps: 10000
  eval_every: 1000
  eval_episodes: 3
  random_steps: 250
model:
  hidden_layers: 2
  hidden_size: 200
  max_epochs: 50
planner:
  prior: zero
  horizon: 15
  population: 64
  elites: 8
  iterations: 3
  noise_beta: 2.0
  population_decay: 1.25
  keep_elites: 0.3
logging:
  wandb: {enabled: false}
run:
  seed: 0
