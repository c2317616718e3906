# Fig. 6, the SAC-adjusted planner after a gravity change, at the CPU scale: iCEM whose
# sampling mean is the pretrained SAC policy's sequence on the model (Sec. IV-C),
# acting for the whole window, SAC not trained. Starts from fig5_sac_cpu.yaml's end:
#   fastslow sweep recipes/paper/fig6_sac_planner_cpu.yaml --seeds 0 1 2 \
#       --threads 1 --grid env.shifts.0.gravity=6.81,12.81
# 5,000 steps after the change (the first episode SAC's, while the oracle flags it);
# 5 evaluation episodes every 500 steps.
# Measured wall clock on the 2-core dev machine, one thread: 3,405-4,013 s per run after
# the pretraining (seeds 0-2 at both gravities, 2026-12-18, AMD EPYC, with two to four
# other processes sharing the two cores; wall_clock_s in docs/results/data/fig6.csv).
# Seeds 3-9 at both gravities, 2026-12-24 (AMD EPYC with avx512_bf16, two at a time, at
# times beside a CI run): 457-1,239 s per run.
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
  planner_steps: 100000       # never back to SAC within the window
  sac_burn_in: 100000         # SAC is not trained within the window
  switch_back: [budget]
checkpoint:
  every: 2500
run:
  seed: 0
  init_from: docs/results/pretrained/fig5_sac_cpu-s{seed}.pt
