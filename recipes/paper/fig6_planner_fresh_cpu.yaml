# Fig. 6, plain CEM (iCEM) on a fresh model under the changed gravity, at the CPU
# scale: the planner of fig6_planner_pretrained_cpu.yaml, 5,000 real steps from
# scratch (the first episode random).
#   fastslow sweep recipes/paper/fig6_planner_fresh_cpu.yaml --seeds 0 1 2 \
#       --threads 1 --grid env.shifts.0.gravity=6.81,12.81
# Measured wall clock on the 2-core dev machine, one thread, two runs at a time: 621 s
# (g = 6.81 seed 0, 2026-12-17, AMD EPYC) and 1,457-2,265 s (g = 12.81 seeds 0-1, 6.81
# seeds 1-2, 2026-12-18, the same kind of host, slower that day; 4,721 s for g = 12.81
# seed 2 beside three other processes); wall_clock_s in docs/results/data/fig6.csv.
# Seeds 3-9 at both gravities, 2026-12-24 (AMD EPYC with avx512_bf16, two at a time, at
# times beside a CI run): 367-597 s per run.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 0
      gravity: 6.81
agent:
  kind: planner
  total_steps: 5000
  eval_every: 500
  eval_episodes: 5
  random_steps: 250
model:
  max_epochs: 100
planner:
  prior: zero
  horizon: 15
  population: 64
  elites: 8
  iterations: 3
  noise_beta: 2.0
  population_decay: 1.25
  keep_elites: 0.3
checkpoint:
  every: 2500
run:
  seed: 0
