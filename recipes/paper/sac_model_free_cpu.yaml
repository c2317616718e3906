# Model-free SAC on the CPU-scale pretraining's protocol: the other side of the paper's
# premise that model-based SAC is the more sample-efficient (Sec. VI; docs/results.md,
# "Verdicts at the CPU scale"). fig5_sac_cpu.yaml with SAC trained on real transitions
# only, at the usual model-free rate of 1 update per real step: 30,000 real steps, the
# same 5,000-step random burn-in, 10 evaluation episodes every 2,500 steps. Ten seeds
# against the kept pretraining's ten (docs/results/data/pretrain_kept.csv):
#   fastslow sweep recipes/paper/sac_model_free_cpu.yaml --seeds 0 1 2 3 4 5 6 7 8 9 --threads 1
# Measured wall clock on the 2-core dev machine, one thread, two runs at a time: 984-1,063 s
# per seed (seeds 0-2, 2026-12-18, AMD EPYC) and 439-478 s (seeds 3-5, 2026-12-23, AMD
# EPYC, after the SAC update path was made faster; a re-run of seed 0 gave the
# evaluations of 2026-12-18; the two days' wall clocks are not a speed comparison),
# 223-225 s (seeds 6-7, 2026-12-24, AMD EPYC) and 285-290 s (seeds 8-9, the same day);
# wall_clock_s in docs/results/data/sample_efficiency_cpu.csv.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: sac
  total_steps: 30000
  eval_every: 2500
  eval_episodes: 10
  random_steps: 5000
sac:
  model_based: false
  updates_per_step: 1
checkpoint:
  every: 2500
run:
  seed: 0
