# Fig. 6 (green), the SAC-adjusted planner after a gravity change (paper Sec. IV-C), at
# the paper's scale: CEM whose sampling mean is the SAC policy rolled through the model.
# Starts from the end of the Fig. 5 SAC run of the same seed:
#   fastslow sweep recipes/paper/fig6_sac_planner.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# It is the fast-slow agent held in its slow phase for the whole window: the oracle
# flags the change during the first episode after it (SAC acts that one episode, as in
# Algorithm 1), then the planner acts for the remaining 9,750 steps, SAC is not trained
# (sac_burn_in longer than the window) and the model refits after every episode.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 125000
      gravity: 6.81
agent:
  kind: fast_slow
  total_steps: 135000
  eval_every: 1000
  eval_episodes: 10
  random_steps: 7500
model:
  hidden_layers: 2
  hidden_size: 200
  max_epochs: 100
  weighting: after_change
  new_sample_weight: 5.0
sac:
  rollout_length: 10
  rollouts_initial: 10000
  rollouts_per_epoch: 5000
  updates_per_step: 20
planner:
  prior: sac
  horizon: 30
  population: 350
  elites: 35
  iterations: 5
  momentum: 0.1
  init_std: 0.5
switching:
  detector: oracle
  planner_steps: 100000       # never back to SAC within the window
  sac_burn_in: 100000         # SAC is not trained within the window
  switch_back: [budget]
run:
  seed: 0
  init_from: runs/fig5_sac/s{seed}
