# Fig. 5, SAC curve, at the CPU scale (docs/results.md "CPU-scale protocol"); also the
# shared pretraining of the CPU-scale Figs. 6-8, which start from its end through
# run.init_from (one run per seed):
#   fastslow sweep recipes/paper/fig5_sac_cpu.yaml --seeds 0 1 2 3 4 5 6 7 8 9 --threads 1 \
#       "switching.watch=[mbcd,learned,bias,evidence]"
# (the watchers change no metric; the runs from its end continue them:
# switching.continue_detectors. Seeds 0-2 were pretrained before that, without them.)
# 30,000 real steps instead of the paper's 125,000: where MBPO SAC runs on this CPU
# (469 at 15k, 812 at 30k in the 50k curve) in hours, not days. Departs from the paper
# in two numbers, both for time: a 5,000-step random burn-in instead of 7,500, so that SAC gets 25,000 of the 30,000 steps; 2 SAC updates
# per real step instead of the paper's MBPO setting (MBPO's authors use 40 on
# HalfCheetah): SAC updates are the largest share of a run's time. Model fits: the
# paper's 100 epochs with early stopping for the first fit, then refits bounded by
# model.refit_steps (docs/model.md). 10 evaluation episodes every 2,500 steps, as in
# the paper's figures. Ten seeds: Fig. 7 needs six independent combined agents (seeds
# 6-7 added 2026-12-23 and 8-9 2026-12-24 to pair Fig. 7 on ten).
# Measured wall clock (2-core dev machine, one thread, two runs at a time): 2,275-2,620 s
# per seed, seeds 0-2 of the kept pretraining (2026-12-17, AMD EPYC; wall_clock_s in
# docs/results/data/pretrain_kept.csv); 1,733-1,744 s for seeds 6-7 (2026-12-23, AMD EPYC,
# light work beside); 1,201-1,207 s for seeds 8-9 (2026-12-24, AMD EPYC with AVX-512, part
# beside a CI run); 2,238-3,523 s on an Intel Xeon, 2026-12-15
# (docs/results/data/refits_cpu.csv, summary rows; the longest with tests sharing the
# cores); docs/results.md (CPU-scale protocol).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: sac
  total_steps: 30000
  eval_every: 2500
  eval_episodes: 10
  random_steps: 5000
model:
  max_epochs: 100
sac:
  model_based: true
  rollout_length: 10
  rollouts_initial: 10000
  rollouts_per_epoch: 5000
  updates_per_step: 2
checkpoint:
  every: 2500
run:
  seed: 0
