# Fig. 7, the combined (fast-slow) agent: 125,000 steps of MBPO SAC under standard
# gravity, then a gravity change; the SAC-adjusted planner acts for 10,000 steps (SAC
# training resumes 2,500 steps after the change) and SAC acts again from step 135,000.
# FULL SCALE (the paper's protocol; 6 seeds in the paper):
#   fastslow sweep recipes/paper/fig7_combined.yaml --seeds 0 1 2 3 4 5 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# Compare with recipes/paper/fig7_sac.yaml (SAC throughout), same seeds and gravities.
#
# Numbers the paper does not give, and what we chose:
# - the four gravities: 4.81, 6.81, 12.81, 14.81 m/s^2 (9.81 -/+ 3 and 5). The paper
#   names 6.81 and shows two gravities above and two below 9.81.
# - total steps 145,000 (10,000 after the switch back), eval every 2,500 x 10 episodes.
# - SAC: MBPO's settings where the paper is silent (20 updates per real step, its
#   Hopper setting; its HalfCheetah config uses 40; D_art only); planner: population 350, 35 elites, 5 iterations, horizon 30.
# - new-sample weight 5 after the change (the paper weights them "higher").
# - shared pretraining: every agent of a seed starts from the end of the Fig. 5 SAC run
#   of that seed (run.init_from; the paper's "identical model and SAC policy at the
#   onset of the gravitational changes"): run `fastslow sweep recipes/paper/fig5_sac.yaml
#   --seeds 0 1 2 3 4 5` first. The fast phase of this agent is that same MBPO SAC.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 125000
      gravity: 6.81
agent:
  kind: fast_slow
  total_steps: 145000
  eval_every: 2500
  eval_episodes: 10
  random_steps: 7500          # the paper's burn-in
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
  real_ratio: 0.0
planner:
  prior: sac
  horizon: 30
  population: 350
  elites: 35
  iterations: 5
switching:
  detector: oracle
  planner_steps: 10000
  sac_burn_in: 2500
  switch_back: [budget]
run:
  seed: 0
  init_from: runs/fig5_sac/s{seed}
