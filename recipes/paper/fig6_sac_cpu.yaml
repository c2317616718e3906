# Fig. 6, SAC adapting to a gravity change, at the CPU scale. Starts from the end of the
# CPU-scale pretraining (fig5_sac_cpu.yaml) of the same seed:
#   fastslow sweep recipes/paper/fig6_sac_cpu.yaml --seeds 0 1 2 --threads 1 \
#       --grid env.shifts.0.gravity=6.81,12.81
# Two gravities (one below 9.81, one above; the paper shows four) and 5,000 real steps
# after the change instead of 10,000, with the paper's model-only burn-in scaled with
# it: 1,250 steps instead of 2,500 (sac.retrain_delay). 5 evaluation episodes every
# 500 steps (the paper: 10 every 2,500; its window has 4 evaluations, ours 10).
# Measured wall clock on the 2-core dev machine, one thread, two runs at a time: 363-459 s
# per run after the pretraining (6 runs from the kept pretraining, 2026-12-17, AMD EPYC;
# wall_clock_s in docs/results/data/fig6.csv; 542-722 s from the first pretraining on an
# Intel Xeon, docs/results/data/archive/fig6-first-pretraining.csv).
# Seeds 3-9 at both gravities, 2026-12-24 (AMD EPYC with avx512_bf16, two at a time, at
# times beside a CI run): 187-238 s per run.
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
  kind: sac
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
  retrain_delay: 1250
checkpoint:
  every: 2500
run:
  seed: 0
  init_from: docs/results/pretrained/fig5_sac_cpu-s{seed}.pt
