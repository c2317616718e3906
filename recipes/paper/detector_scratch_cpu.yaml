# The change detectors while SAC learns from scratch (the learned-detector issue's item 2,
# "from scratch"), stage 1 of 2: MBPO SAC as in fig5_sac_cpu.yaml (the pretraining),
# every detector watching from the first model fit on, stopped at 15,000 real steps
# (10,000 of them learning) -- halfway through the pretraining, while SAC is still
# learning its gait. Stage 2, detector_shift_cpu.yaml, starts each shift from this run's
# last checkpoint (run.init_from) and continues its detectors, so one 15,000-step run per
# seed serves all six shifts:
#   fastslow sweep recipes/paper/detector_scratch_cpu.yaml --seeds 0 1 2 --threads 1
# The watchers change no metric (docs/fast_slow.md): the evaluations of seeds 0-2 here
# (seed 0: -0.3 at 250 steps ... 185.4 at 15,000) are those of the kept pretraining's
# seeds to the decimal (docs/results/data/pretrain_kept.csv, run without watchers), so each
# shift from here starts from the kept pretraining's state at 15,000 (model, D_real, SAC;
# run.init_from draws the envs and RNGs afresh from run.seed).
# Measured wall clock on the 2-core dev machine, one thread, another one-thread run on
# the other core: 909 s for seed 0 and 730 s for seed 1; seed 2 1,203 s with a CI run on
# the cores for part of it (2026-12-21, AMD EPYC, commit afbf8ba;
# benchmarks/results/detector-scratch-wall.txt).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: sac
  total_steps: 15000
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
switching:
  watch: [mbcd, learned, bias, evidence]
checkpoint:
  every: 2500
run:
  seed: 0
