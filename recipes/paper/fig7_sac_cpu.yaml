# Fig. 7, the SAC-only comparison at the CPU scale: the protocol of
# fig7_combined_cpu.yaml (same pretraining, same change) with MBPO SAC acting and
# training throughout. Three seeds (the paper's count; seeds 3-9 as well pair it with the
# combined agent's ten):
#   fastslow sweep recipes/paper/fig7_sac_cpu.yaml --seeds 0 1 2 --threads 1 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
#   (--seeds 0 1 2 3 4 5 6 7 8 9 with "switching.watch=[mbcd,learned,bias,evidence]" for the
#   paired comparison on ten)
# The learned-detector issue's other shifts, every detector watching (its detector table):
#   fastslow sweep recipes/paper/fig7_sac_cpu.yaml --seeds 0 1 2 --threads 1 \
#       --root runs/fig7_sac_mass 'env.shifts=[{at_step: 30000, body_mass_scale: 1.5}]' \
#       "switching.watch=[mbcd,learned,bias,evidence]"
#   (and --root runs/fig7_sac_friction with friction_scale: 0.5)
# Measured wall clock on the 2-core dev machine, one thread, two runs at a time: 766-1,250 s
# (g = 4.81, 6.81 and 12.81, seeds 0-2, with switching.watch=[mbcd,learned,bias,evidence],
# 2026-12-18, AMD EPYC) and 329-419 s (seeds 3-5, the four gravities, the same watchers,
# 2026-12-23, AMD EPYC, after the SAC update path was made faster; beyond the paper's 3
# seeds, for a paired comparison); 160-188 s (seeds 6-7, 2026-12-24, AMD EPYC, the same
# watchers) and 169-231 s (seeds 8-9, the same day); wall_clock_s in docs/results/data/fig7.csv.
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
checkpoint:
  every: 2500
run:
  seed: 0
  init_from: docs/results/pretrained/fig5_sac_cpu-s{seed}.pt
