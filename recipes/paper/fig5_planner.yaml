# Fig. 5, the slow system alone: the CEM planner acting on HalfCheetah under standard
# gravity, its model trained on D_real after every 250-step episode (paper Sec. IV-A).
# FULL SCALE (the paper's budget; not run here: far too slow for a 2-core CPU):
#   fastslow run recipes/paper/fig5_planner.yaml run.seed=0   # seeds 0..2
# Reduced scale for a small CPU: recipes/paper/fig5_planner_reduced.yaml
#
# Numbers the paper does not give, and what we chose:
# - total steps: 125,000, the pretraining length of the paper's Fig. 7 protocol.
# - planner: mbrl-lib's PETS HalfCheetah settings, on which the paper built (population
#   350, elite ratio 0.1, 5 iterations, horizon 30, momentum 0.1), one particle per
#   elite member (TS-inf), plain CEM (white noise, no kept elites).
# - random_steps: one random episode (250) so the first fit has data; the paper's
#   planner "starts training the Dynamics Model directly".
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: planner
  total_steps: 125000
  eval_every: 2500
  eval_episodes: 10
  random_steps: 250
model:
  ensemble_size: 7
  num_elites: 5
  hidden_layers: 2          # the paper's model: 2 hidden layers of 200
  hidden_size: 200
  max_epochs: 100           # "100 epochs with early stopping"
planner:
  prior: zero               # no SAC policy here: plain CEM
  horizon: 30
  population: 350
  elites: 35
  iterations: 5
  momentum: 0.1
  init_std: 0.5
  particles: 1
logging:
  wandb: {enabled: false}
run:
  seed: 0
