# Fig. 5, planner curve, at the CPU scale (docs/results.md "CPU-scale protocol"): the
# SAC-free iCEM planner on standard gravity, its model trained on its own real data
# only, against the SAC curve of fig5_sac_cpu.yaml (same evaluation protocol).
#   fastslow sweep recipes/paper/fig5_planner_cpu.yaml --seeds 0 1 2 --threads 1
# 15,000 real steps (the paper: 125,000); iCEM with population 64, horizon 15, 3
# iterations, colored noise and kept elites (the planner of every CPU-scale recipe;
# the paper's CEM samples 350 x 30 x 5: docs/performance.md shows iCEM reaching its
# planned return with far fewer samples); one random episode before the first fit; the
# paper's 100 epochs with early stopping for the first fit, refits bounded by
# model.refit_steps; 10 evaluation episodes every 2,500 steps as in the paper.
# Measured wall clock (2-core dev machine, one thread, two runs at a time): 1,002-1,283 s
# per seed, seeds 0-2 (wall_clock_s in docs/results/data/fig5.csv); 729-1,006 s, seeds 3-9
# (2026-12-24, AMD EPYC; docs/results/data/fig5_kept.csv).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: planner
  total_steps: 15000
  eval_every: 2500
  eval_episodes: 10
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
