# The change detectors while SAC learns from scratch, stage 2 of 2: each seed's
# detector_scratch_cpu.yaml run (15,000 real steps, every detector watching from the
# start) continued for 5,000 steps with the dynamics changed at 15,000, SAC learning
# throughout. The detectors are continued from that run's checkpoint, not warm-started
# (run.json's "detectors_continued" lists them), so a false alarm or a delay here is one
# of a detector that has watched this agent learn since its first model fit; a detector
# that was recalibrating after an alarm at the checkpoint is warm-started instead
# ("detectors_not_continued" says so: seed 1's bias detector). A change is
# "missed" when no alarm comes within these 5,000 steps, as in docs/results/data/detector.csv.
#   fastslow sweep recipes/paper/detector_shift_cpu.yaml --seeds 0 1 2 --threads 1 \
#       --grid env.shifts.0.gravity=4.81,6.81,12.81,14.81
#   fastslow sweep recipes/paper/detector_shift_cpu.yaml --seeds 0 1 2 --threads 1 \
#       --root runs/detector_shift_mass 'env.shifts=[{at_step: 15000, body_mass_scale: 1.5}]'
#   fastslow sweep recipes/paper/detector_shift_cpu.yaml --seeds 0 1 2 --threads 1 \
#       --root runs/detector_shift_friction 'env.shifts=[{at_step: 15000, friction_scale: 0.5}]'
#   python benchmarks/detector_table.py ...   # the rows of detector.csv (see its --help)
# Run from the directory that holds runs/detector_scratch_cpu (run.init_from below).
# Measured wall clock on the 2-core dev machine, one thread, two runs at a time: 304-342 s
# for the 5,000 steps after the change (16 of the 18 runs, seeds 0-2, 2026-12-21, AMD
# EPYC, afbf8ba; the other two took 390 and 395 s beside a test run;
# benchmarks/results/detector-scratch-wall.txt).
env:
  name: HalfCheetah-v5
  max_episode_steps: 250
  shifts:
    - at_step: 15000
      gravity: 4.81
agent:
  kind: sac
  total_steps: 20000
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
  init_from: runs/detector_scratch_cpu/s{seed}
