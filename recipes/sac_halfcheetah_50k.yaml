# MBPO SAC vs model-free SAC on HalfCheetah-250 to 50,000 real steps (the SAC issue's
# learning curve; docs/results.md "SAC at 50k steps"). One-thread runs, two at a time:
#   fastslow run recipes/sac_halfcheetah_50k.yaml run.seed=0 run.threads=1
#   fastslow run recipes/sac_halfcheetah_50k.yaml sac.model_based=false \
#       sac.updates_per_step=1 run.seed=0 run.threads=1            # model-free SAC
# Between fig5_sac_reduced.yaml (10,000 steps) and fig5_sac.yaml (125,000): a 5,000-step
# random burn-in, 2 SAC updates per real step (MBPO's authors use 40 on HalfCheetah,
# 20 on Hopper: ten to twenty times the hours on this CPU), model fits capped at 30 epochs,
# 10 evaluation episodes every 2,500 steps as in the paper's figures.
# Measured wall clock on the 2-core dev machine, one thread, another one-thread run on the
# other core: 3,865, 3,208 and 2,664 s with the bounded refits, 4,582, 3,691 and 3,269 s
# with model.holdout_split=redrawn model.refit_steps=null (seeds 0-2, 2026-12-21/22, AMD EPYC;
# docs/results/data/refits_50k.csv, docs/results.md "SAC to 50,000 steps").
# With sac.updates_per_step=4 agent.total_steps=25000 (a setting that meets the science
# issue's 25,000-step return goal at 3 seeds, mean 859.4 over seeds 0-2; 795.3 over
# seeds 0-4): 4,274-4,304 s with three runs at once on the two cores, 1,899 and 1,915 s
# with two (2026-12-23, AMD EPYC; docs/results/data/sac50k_u4_runs.csv).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: sac
  total_steps: 50000
  eval_every: 2500
  eval_episodes: 10
  random_steps: 5000
model:
  max_epochs: 30
sac:
  model_based: true
  rollout_length: 10
  rollouts_initial: 10000
  rollouts_per_epoch: 5000
  updates_per_step: 2
run:
  seed: 0
