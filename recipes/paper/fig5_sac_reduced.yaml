# Fig. 5, SAC curve, at a scale sized for a 2-core CPU; the same agent as fig5_sac.yaml.
#   fastslow run recipes/paper/fig5_sac_reduced.yaml run.seed=0
#   fastslow run recipes/paper/fig5_sac_reduced.yaml sac.model_based=false   # model-free
# 10,000 real steps (as fig5_planner_reduced.yaml) instead of 125,000; a 1,000-step
# burn-in instead of 7,500; 2 SAC updates per real step instead of 20 (SAC updates are
# the largest share of a run's time: docs/performance.md); 3 evaluation episodes every
# 1,000 steps. Measured on the 2-core machine: 294 s (seed 0; docs/sac.md).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: sac
  total_steps: 10000
  eval_every: 1000
  eval_episodes: 3
  random_steps: 1000
model:
  max_epochs: 30
sac:
  model_based: true
  rollout_length: 10
  rollouts_initial: 5000
  rollouts_per_epoch: 2500
  updates_per_step: 2
run:
  seed: 0
