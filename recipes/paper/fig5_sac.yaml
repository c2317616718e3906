# Fig. 5, SAC curve: MBPO SAC on standard gravity (paper Sec. IV-A), at the paper's scale.
#   fastslow run recipes/paper/fig5_sac.yaml run.seed=0
#   fastslow run recipes/paper/fig5_sac.yaml sac.model_based=false    # model-free SAC
# The paper: 7,500 random real steps pretrain the model, then per epoch the model is
# refitted on D_real (up to 100 epochs, early stopping), 10,000 model transitions seed
# D_art and 5,000 more join each epoch, branches of length 10. It gives no number of
# SAC updates per real step: 20, MBPO's Hopper setting (the paper's ref. [5]); MBPO's
# HalfCheetah config uses 40 (n_train_repeat), twice these hours.
# 125,000 real steps matches recipes/paper/fig5_planner.yaml; 10 evaluation episodes
# every 2,500 steps as in the paper's figures.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: sac
  total_steps: 125000
  eval_every: 2500
  eval_episodes: 10
  random_steps: 7500
model:
  hidden_layers: 2
  hidden_size: 200
  max_epochs: 100
sac:
  model_based: true
  rollout_length: 10
  rollouts_initial: 10000
  rollouts_per_epoch: 5000
  updates_per_step: 20
  real_ratio: 0.0
run:
  seed: 0
