# Fig. 6 (left), SAC adapting to a gravity change (paper Sec. IV-B), at the paper's scale.
# Starts from the end of the Fig. 5 SAC run of the same seed (shared pretraining: every
# Fig. 6/7/8 agent of a seed gets the identical model, D_real and SAC policy):
#   fastslow sweep recipes/paper/fig5_sac.yaml --seeds 0 1 2            # -> runs/fig5_sac/s<seed>
#   fastslow sweep recipes/paper/fig6_sac.yaml --seeds 0 1 2 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# Then gravity changes at step 125,000 and the agent trains on 10,000 new real samples:
# for the first 2,500 only the model is refitted ("a burn-in phase of 2500 real samples
# ... to adapt the Dynamics Model"), SAC acting; then MBPO SAC trains again.
#
# Numbers the paper does not give, and what we chose:
# - the four gravities: 4.81, 6.81, 12.81, 14.81 m/s^2 (9.81 -/+ 3 and 5); the paper
#   names 6.81 and shows two above and two below 9.81. 6.81 is the default here.
# - evaluation every 1,000 steps (10 points over the window), 10 episodes each.
# - samples since the change weighted 5x in model fits (the paper: "higher").
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 125000
      gravity: 6.81
agent:
  kind: sac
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
  real_ratio: 0.0
  retrain_delay: 2500
run:
  seed: 0
  init_from: runs/fig5_sac/s{seed}
