# Fig. 6 (right, gray), the plain CEM planner with a freshly initialised model under the
# changed gravity (paper Sec. IV-B), at the paper's scale: what the pretrained model is
# worth. The gravity holds from the first step; 10,000 real steps, the first episode
# random so that the first fit has data, the model refitted after every episode.
#   fastslow sweep recipes/paper/fig6_planner_fresh.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# `fastslow plot --figure 6` aligns all Fig. 6 runs on the steps since the change.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 0
      gravity: 6.81
agent:
  kind: planner
  total_steps: 10000
  eval_every: 1000
  eval_episodes: 10
  random_steps: 250
model:
  hidden_layers: 2
  hidden_size: 200
  max_epochs: 100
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
