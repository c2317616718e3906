# Quickstart: a running cheetah whose world changes (the paper's story in minutes).
#
#   fastslow run recipes/quickstart.yaml
#
# It starts from a pretrained MBPO SAC agent (SAC and its dynamics model) that ships with fastslow
# (run.init_from: pretrained:halfcheetah-mbpo-30k, 30,000 steps of MBPO SAC on
# HalfCheetah, eval return 1,027): the first evaluation is a running cheetah. At step
# 30,500 gravity drops from 9.81 to 4.81 m/s^2 (the paper's lower-gravity case, C3b); the
# oracle detector flags it and the SAC-adjusted planner acts (slow) while the model
# refits on the new samples (weighted 5x) -> SAC training resumes 500 steps after the
# change -> after 1,000 planner steps the agent switches back to SAC, which goes on
# learning in the new gravity. curve.png shows the pretraining curve, the slow phase
# shaded and gravity on the right axis.
#
# The paper pretrains 125,000 steps and then runs 20,000+ steps after the change
# (recipes/paper/fig7_combined.yaml); this is the CPU-scale pretraining
# (recipes/paper/fig5_sac_cpu.yaml, seed 1: seed 0 of that recipe diverged, see
# docs/results.md) and 3,000 steps after it, with model refits capped at 200 gradient
# steps (the pretraining's 500 would double the run's time).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250          # the paper's episode length (Sec. IV-A)
  shifts:
    - at_step: 30500
      gravity: 4.81
agent:
  kind: fast_slow
  total_steps: 33000
  eval_every: 750                 # evaluations of the planner (2 episodes, batched) cost 45 s each
  eval_episodes: 2
  random_steps: 0                 # no burn-in: the agent is pretrained
model:
  refit_steps: 200                # gradient steps per refit (the pretraining: 500)
sac:
  updates_per_step: 1
  rollout_length: 10              # the paper's branch length
  rollouts_initial: 5000          # refills D_art (the package carries none)
  rollouts_per_epoch: 2500
planner:
  prior: sac                      # the SAC-adjusted planner (Sec. IV-C)
  horizon: 10
  population: 64
  elites: 8
  iterations: 3
  noise_beta: 2.0
  population_decay: 1.25
  keep_elites: 0.3
switching:
  detector: oracle                # the paper's setting: the agent is told of the change
  planner_steps: 1000
  sac_burn_in: 500
  switch_back: [budget]
logging:
  root_dir: runs
checkpoint:
  every: 1000                     # resume a killed run: fastslow run --resume runs/<run dir>
run:
  seed: 0
  init_from: pretrained:halfcheetah-mbpo-30k
