# Fig. 7, the combined (fast-slow) agent after a gravity change, at the CPU scale. Six
# seeds (the paper's count; seeds 6-9 as well pair it with SAC on ten), each from the
# CPU-scale pretraining of its seed:
#   fastslow sweep recipes/paper/fig5_sac_cpu.yaml --seeds 0 1 2 3 4 5 6 7 8 9 --threads 1 \
#       "switching.watch=[mbcd,learned,bias,evidence]"
#   fastslow sweep recipes/paper/fig7_combined_cpu.yaml --seeds 0 1 2 3 4 5 6 7 8 9 \
#       --threads 1 --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
# The paper's protocol scaled by 1/4 after the change: 5,000 steps instead of 20,000,
# the SAC-adjusted planner acting for 2,500 (paper 10,000), SAC training again from 750
# steps after the change (paper 2,500; 625 scaled, rounded up to the episode), then SAC
# acting. 5 evaluation episodes every 500 steps (the paper: 10 every 2,500).
# Measured wall clock on the 2-core dev machine, one thread, two runs at a time and nothing
# else: 1,006-1,058 s (6.81 seed 5, 12.81 seeds 3-5, 14.81 seeds 3-4; 2026-12-21, AMD EPYC). With more
# on the cores: 1,613-2,874 s (seeds 0-2 at 4.81, 6.81 and 12.81, 4.81 seeds 3-5, 6.81
# seeds 3-4; an offline replay, a CI run or tests beside), 4,781 s for 6.81 seed 1 (three
# other processes), 2,549-3,351 s at 14.81 seeds 0-2 (a CI run and two other runs);
# Seeds 6-7 (2026-12-24, AMD EPYC, two runs at a time, light work beside): 326-368 s;
# seeds 8-9 (the same day, beside a bias-grid replay and tests for part): 435-490 s;
# wall_clock_s in docs/results/data/fig7.csv.
# With switching.detector=learned (2026-12-23, AMD EPYC, one thread, two runs at a time):
# 290-327 s where the agent never switched, 629-689 s where it did
# (wall_clock_s in docs/results/data/fig7_learned_detector.csv).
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
  kind: fast_slow
  total_steps: 35000
  eval_every: 500
  eval_episodes: 5
  random_steps: 5000
model:
  max_epochs: 100
sac:
  updates_per_step: 2
  rollouts_initial: 10000
  rollouts_per_epoch: 5000
planner:
  prior: sac
  horizon: 15
  population: 64
  elites: 8
  iterations: 3
  noise_beta: 2.0
  population_decay: 1.25
  keep_elites: 0.3
switching:
  detector: oracle
  planner_steps: 2500
  sac_burn_in: 750
  switch_back: [budget]
checkpoint:
  every: 2500
run:
  seed: 0
  init_from: docs/results/pretrained/fig5_sac_cpu-s{seed}.pt
