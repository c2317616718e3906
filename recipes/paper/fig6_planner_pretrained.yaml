# Fig. 6 (right, orange), the plain CEM planner on the model pretrained with SAC, after a
# gravity change (paper Sec. IV-B), at the paper's scale. Starts from the end of the
# Fig. 5 SAC run of the same seed (its model and D_real; the SAC policy is not used):
#   fastslow sweep recipes/paper/fig6_planner_pretrained.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# The planner acts for 10,000 real steps under the new gravity; the model is refitted on
# D_real after every episode, samples since the change weighted 5x.
# Planner: the settings of recipes/paper/fig5_planner.yaml (mbrl-lib's PETS HalfCheetah).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 125000
      gravity: 6.81
agent:
  kind: planner
  total_steps: 135000
  eval_every: 1000
  eval_episodes: 10
  random_steps: 0
model:
  hidden_layers: 2
  hidden_size: 200
  max_epochs: 100
  weighting: after_change
  new_sample_weight: 5.0
planner:
  prior: zero
  horizon: 30
  population: 350
  elites: 35
  iterations: 5
  momentum: 0.1
  init_std: 0.5
run:
  seed: 0
  init_from: runs/fig5_sac/s{seed}
