# Fig. 6, plain CEM (iCEM, no SAC prior) on the SAC-pretrained model after a gravity
# change, at the CPU scale. Starts from fig5_sac_cpu.yaml's end (model and D_real):
#   fastslow sweep recipes/paper/fig6_planner_pretrained_cpu.yaml --seeds 0 1 2 \
#       --threads 1 --grid env.shifts.0.gravity=6.81,12.81
# 5,000 planner steps after the change (the paper: 10,000); the planner of every
# CPU-scale recipe; 5 evaluation episodes every 500 steps.
# Measured wall clock on the 2-core dev machine, one thread, two runs at a time: 797-1,112 s
# per run after the pretraining (5 runs, 2026-12-17, AMD EPYC), 2,698 s (g = 12.81 seed 2,
# 2026-12-18, beside a second run and the test suite); wall_clock_s in
# docs/results/data/fig6.csv.
# Seeds 3-9 at both gravities, 2026-12-24 (AMD EPYC with avx512_bf16, two at a time, at
# times beside a CI run): 436-703 s per run.
# The pretraining of each seed is kept in the repository, made small with all of its
# D_real (docs/results/pretrained/fig5_sac_cpu-s<seed>.pt; run from the repository root).
# Seeds without a file there: pretrain and package them first:
#   fastslow sweep recipes/paper/fig5_sac_cpu.yaml --seeds 3 --threads 1 \
#       "switching.watch=[mbcd,learned,bias,evidence]"  # watchers the runs from it continue
#   fastslow package runs/fig5_sac_cpu/s3 fig5_sac_cpu-s3 --keep-real 30000 \
#       --out docs/results/pretrained
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 30000
      gravity: 6.81
agent:
  kind: planner
  total_steps: 35000
  eval_every: 500
  eval_episodes: 5
  random_steps: 0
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
  init_from: docs/results/pretrained/fig5_sac_cpu-s{seed}.pt
