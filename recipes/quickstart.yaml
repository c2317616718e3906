# Quickstart: the random-action floor baseline on HalfCheetah through a gravity change.
#
#   fastslow run recipes/quickstart.yaml
#
# The learning agents (model-based SAC, the CEM planner, the fast-slow agent) replace
# this agent as they land; the random baseline stays as the floor of every plot.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250          # the paper's episode length (Sec. IV-A)
  shifts:
    - at_step: 5000               # halfway through the run ...
      gravity: 15.0               # ... gravity jumps from 9.81 to 15 m/s^2
agent:
  kind: random
  total_steps: 10000
  eval_every: 2500                # the paper evaluates every 2,500 real steps
  eval_episodes: 10               # ... over 10 episodes (Sec. IV-D)
logging:
  root_dir: runs
run:
  seed: 0
