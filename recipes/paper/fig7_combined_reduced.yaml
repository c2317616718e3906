# Fig. 7 at a scale sized for a 2-core CPU (9 min measured end to end, seed 0):
#   fastslow run recipes/paper/fig7_combined_reduced.yaml env.shifts.0.gravity=6.81
# The protocol of fig7_combined.yaml shrunk 12.5x in steps: 10,000 pretraining steps,
# 800 planner steps with SAC training from 200 steps after the change, 2,000 steps in
# all after the change; 2 SAC updates per real step; iCEM (population 64) for planning.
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
