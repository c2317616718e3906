# Fig. 8, the model's one-step error and bias on SAC actions vs random actions (paper
# Sec. V), on the model and SAC policy at the end of the Fig. 5 SAC run (standard
# gravity), 10 episodes of each. Writes model_error.json, model_error.png (RMSE and bias
# per state dimension) and model_error_traces.png (real vs predicted along an episode).
#   fastslow sweep recipes/paper/fig8_model_error.yaml --seeds 0 1 2
#   fastslow plot runs/fig8_model_error --figure 8
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: model_error
  total_steps: 125000
  eval_episodes: 10
model:
  hidden_layers: 2
  hidden_size: 200
run:
  seed: 0
  init_from: runs/fig5_sac/s{seed}
