# The fast-slow agent (the paper's Algorithm 1) from scratch on HalfCheetah through a
# gravity change, sized to finish in a few minutes on a 2-core CPU. The quickstart
# (recipes/quickstart.yaml) starts from a pretrained agent instead; this one shows the
# whole machinery from the first step, but SAC cannot learn a gait in 6,000 steps.
#
#   fastslow run recipes/quickstart_scratch.yaml
#
# What happens: 1,000 random steps (burn-in) -> MBPO SAC learns and acts (fast) ->
# at step 3,500 gravity jumps from 9.81 to 15 m/s^2; the oracle detector flags it and
# the SAC-adjusted planner acts (slow) while the model refits on the new samples
# (weighted 5x) -> SAC training resumes 500 steps after the change -> after 1,500
# planner steps the agent switches back to SAC. The run directory gets curve.png: eval
# return over steps, the slow phase shaded, gravity on the right axis.
#
# This is a demonstration of the machinery at a tiny budget, not a tuned result: the
# paper pretrains for 125,000 steps (recipes/paper/fig7_combined.yaml).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250          # the paper's episode length (Sec. IV-A)
  shifts:
    - at_step: 3500
      gravity: 15.0
agent:
  kind: fast_slow
  total_steps: 6000
  eval_every: 500
  eval_episodes: 2
  random_steps: 1000
model:
  max_epochs: 20
sac:
  updates_per_step: 1
  rollout_length: 10              # the paper's branch length
  rollouts_initial: 2000
  rollouts_per_epoch: 1000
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
  planner_steps: 1500
  sac_burn_in: 500
  switch_back: [budget]
logging:
  root_dir: runs
checkpoint:
  every: 1000                     # resume a killed run: fastslow run --resume runs/<run dir>
run:
  seed: 0
