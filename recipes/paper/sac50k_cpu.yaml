# MBPO SAC to 50,000 real steps at the CPU scale (the science issue's item 2; the
# sac50k curve of docs/results.md): the kept pretraining of each seed
# (fig5_sac_cpu.yaml, 30,000 steps, docs/results/pretrained/fig5_sac_cpu-s<seed>.pt)
# continued for 20,000 more steps with nothing changed, so that steps 0-50,000 are one
# MBPO SAC run with the bounded refits:
#   fastslow sweep recipes/paper/sac50k_cpu.yaml --seeds 0 1 2 --threads 1
# The run also watches with every detector (switching.watch; they change no metric) and
# warm-starts them on the pretraining's held-out past (switching.warm_start), so its
# 20,000 stationary steps of a learning agent count the detectors' false alarms
# (benchmarks/detector_table.py; the learned-detector issue).
# Measured wall clock on the 2-core dev machine, one thread: 6,060 s for seed 0's 20,000 steps
# (2026-12-18, AMD EPYC, beside one to three other processes) and 753-757 s for seeds 1-2
# (2026-12-24, AMD EPYC with bf16 units, the two at once; the faster SAC path); wall_clock_s
# in docs/results/data/sac50k.csv; docs/results.md, SAC to 50,000 steps.
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
agent:
  kind: sac
  total_steps: 50000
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
  init_from: docs/results/pretrained/fig5_sac_cpu-s{seed}.pt
