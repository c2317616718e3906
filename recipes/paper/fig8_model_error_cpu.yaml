# Fig. 8 at the CPU scale: the model-error probe on the model and SAC policy at the end
# of the CPU-scale pretraining (fig5_sac_cpu.yaml), 10 SAC-action and 10 random-action
# episodes per seed.
#   fastslow sweep recipes/paper/fig8_model_error_cpu.yaml --seeds 0 1 2 --threads 1
# Measured wall clock (one thread): 8-9 s per seed after the pretraining, seeds 0-2
# (wall_clock_s in docs/results/data/fig8.csv); 2.5-2.7 s from the kept pretraining, seeds 0-11
# (2026-12-24, AMD EPYC, two at a time; docs/results/data/fig8_kept.csv, fig8_heldout.csv).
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
agent:
  kind: model_error
  total_steps: 30000
  eval_episodes: 10
model:
  max_epochs: 100
sac:
  updates_per_step: 2
  rollouts_initial: 10000
  rollouts_per_epoch: 5000
run:
  seed: 0
  init_from: docs/results/pretrained/fig5_sac_cpu-s{seed}.pt
