# Fig. 8 at a scale sized for a 2-core CPU: the probe of fig8_model_error.yaml on the
# model and SAC policy of the reduced Fig. 5 SAC run (10,000 steps), 5 episodes each.
#   fastslow sweep recipes/paper/fig8_model_error_reduced.yaml --seeds 0 1 2
# Measured: 3-5 s per probe after the pretraining (docs/results.md).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: model_error
  total_steps: 10000
  eval_episodes: 5
run:
  seed: 0
  init_from: runs/fig5_sac_reduced/s{seed}
