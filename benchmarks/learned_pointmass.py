"""The surprise detectors (``switching.detector: learned``) on the point mass, fixed policy.

    python benchmarks/learned_pointmass.py

For each detector and seed: a model fitted to 1,000 random transitions at g = 9.81
(50-step episodes), then 5,000 random steps of a fresh env whose gravity changes at step
4,000, through the detector — :class:`~fastslow.switching.ModelErrorDetector` per
transition (calibration 1,000 steps, margin 1.5; 8 seeds, g -> 3) and
:class:`~fastslow.switching.EpisodeErrorDetector` per episode (its defaults: 30
calibration episodes; 12 seeds g -> 3 and 6 seeds g -> 15). Prints one line per seed
(the steps at which a change was flagged), then per group the false alarms before the
change over its stationary steps (after calibration) and the delays. The table of
docs/fast_slow.md ("Learned change detection") is this script's output, stored in
benchmarks/results/learned-pointmass.txt. One thread.
"""

from __future__ import annotations

import torch
from torchrl.envs.utils import RandomPolicy

from fastslow.config import EnvConfig, ShiftConfig
from fastslow.envs import make_env
from fastslow.models import EnsembleTrainer, GaussianEnsemble
from fastslow.seeding import seed_everything
from fastslow.switching import EpisodeErrorDetector, ModelErrorDetector

CHANGE, STEPS, EPISODE = 4000, 5000, 50
GROUPS = [  # name, detector factory, calibration steps, seeds, gravity after the change
    ("per step (calibration 1,000, margin 1.5)", lambda m: ModelErrorDetector(
        m, calibration_steps=1000, margin=1.5), 1000, range(8), 3.0),
    ("per episode (defaults)", EpisodeErrorDetector, 30 * EPISODE, range(12), 3.0),
    ("per episode (defaults)", EpisodeErrorDetector, 30 * EPISODE, range(6), 15.0),
]  # fmt: skip


def _flags(make, seed: int, gravity: float) -> list[int]:
    seed_everything(seed)
    base = EnvConfig(name="fastslow/PointMass-v0", max_episode_steps=EPISODE)
    train_env = make_env(base, seed=seed)
    data = train_env.rollout(1000, RandomPolicy(train_env.action_spec), break_when_any_done=False)
    model = GaussianEnsemble(2, 1, members=5, elites=3, hidden_size=64)
    EnsembleTrainer(model, max_epochs=50).fit(data, generator=torch.Generator().manual_seed(seed))
    shift = [ShiftConfig(at_step=CHANGE, gravity=gravity)]
    env = make_env(
        EnvConfig(name=base.name, max_episode_steps=EPISODE, shifts=shift), seed=seed + 100
    )
    env.append_transform(make(model))
    td = env.rollout(STEPS, RandomPolicy(env.action_spec), break_when_any_done=False)
    return (td["next", "change"].reshape(-1).nonzero().flatten() + 1).tolist()


def main() -> None:
    """Command line."""
    torch.set_num_threads(1)
    for name, make, calibration, seeds, gravity in GROUPS:
        false, delays, missed = 0, [], 0
        for seed in seeds:
            flags = _flags(make, seed, gravity)
            before = [f for f in flags if f <= CHANGE]
            after = [f - CHANGE for f in flags if f > CHANGE]
            false += len(before)
            delays += after[:1]
            missed += not after
            print(f"{name}, g -> {gravity:g}, seed {seed}: flags {flags[:6]}", flush=True)
        stationary = len(seeds) * (CHANGE - calibration)
        print(
            f"## {name}, g -> {gravity:g}, {len(seeds)} seeds: {false} false alarms in "
            f"{stationary} stationary steps; flagged after {sorted(delays)} steps; "
            f"{missed} missed (after the change, within {STEPS - CHANGE})",
            flush=True,
        )


if __name__ == "__main__":
    main()
