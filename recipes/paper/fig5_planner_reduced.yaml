# Fig. 5 planner curve at a scale sized for a 2-core CPU (wall clock: see docs/planner.md):
#   fastslow run recipes/paper/fig5_planner_reduced.yaml run.seed=0
# Same agent as fig5_planner.yaml; 10,000 real steps instead of 125,000, iCEM with a
# population of 100 (iCEM reaches plain CEM's planned return with far fewer samples;
# see docs/performance.md), 3 evaluation episodes instead of 10.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: planner
  total_steps: 10000
  eval_every: 2500
  eval_episodes: 3
  random_steps: 250
model:
  hidden_layers: 2
  hidden_size: 200
  max_epochs: 50
planner:
  prior: zero
  horizon: 30
  population: 100
  elites: 10
  iterations: 5
  momentum: 0.1
  noise_beta: 2.0
  population_decay: 1.25
  keep_elites: 0.3
logging:
  wandb: {enabled: false}
run:
  seed: 0
