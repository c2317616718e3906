"""MBCD's detector on the point mass: a fixed random policy, and inside the learning agent.

    python benchmarks/mbcd_pointmass.py fixed        # 4 seeds, gravity changed at 4,000
    python benchmarks/mbcd_pointmass.py agent        # seeds 0, 1, 3: gravity 3 at 1,500
    python benchmarks/mbcd_pointmass.py stationary   # seeds 3, 0: no change, 2,200 steps

Prints one line per seed (the steps at which a change was flagged); the figures in
docs/fast_slow.md ("MBCD's detector") are this script's output, stored in
benchmarks/results/mbcd-pointmass.txt. One thread.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def fixed() -> None:
    """A model fitted to 1,000 random transitions; 5,000 random steps through MBCD."""
    from torchrl.envs.utils import RandomPolicy

    from fastslow.config import EnvConfig, ShiftConfig
    from fastslow.envs import make_env
    from fastslow.models import EnsembleTrainer, GaussianEnsemble
    from fastslow.seeding import seed_everything
    from fastslow.switching import MBCDDetector

    for seed, gravity in [(0, 3.0), (1, 15.0), (2, 3.0), (3, 15.0)]:
        seed_everything(seed)
        base = EnvConfig(name="fastslow/PointMass-v0", max_episode_steps=50)
        train_env = make_env(base, seed=seed)
        policy = RandomPolicy(train_env.action_spec)
        data = train_env.rollout(1000, policy, break_when_any_done=False)
        model = GaussianEnsemble(2, 1, members=5, elites=3, hidden_size=64)
        EnsembleTrainer(model, max_epochs=50).fit(
            data, generator=torch.Generator().manual_seed(seed)
        )
        shift = [ShiftConfig(at_step=4000, gravity=gravity)]
        env = make_env(
            EnvConfig(name=base.name, max_episode_steps=50, shifts=shift), seed=seed + 100
        )
        env.append_transform(MBCDDetector(model, min_steps=500))
        td = env.rollout(5000, RandomPolicy(env.action_spec), break_when_any_done=False)
        flags = (td["next", "change"].reshape(-1).nonzero().flatten() + 1).tolist()
        score = td["next", "change_score"].reshape(-1)
        print(seed, gravity, flags[:5], "max stat before 4000:", float(score[:4000].max()))


def agent(seeds: tuple[int, ...], shifts: str) -> None:
    """The fast-slow agent of tests/test_fast_slow.py's learned-detector test, with MBCD."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_fast_slow import LEARNED

    from fastslow.config import load_config
    from fastslow.experiments import read_metrics, run_experiment

    drop = ("switching.detector", "model.holdout_split", "model.refit_steps", "env.shifts")
    for seed in seeds:
        ov = [x for x in LEARNED if not x.startswith(drop)] + [
            f"env.shifts={shifts}",
            "switching.detector=mbcd",
            "switching.mbcd.min_steps=500",
            f"run.seed={seed}",
            "logging.root_dir=/tmp/mbcd-pointmass",
            "run.threads=1",
        ]
        cfg = load_config(ROOT / "recipes" / "quickstart_scratch.yaml", ov)
        rows = read_metrics(run_experiment(cfg, recipe="q.yaml").run_dir.path)
        alarms = [r["switch/change_detected_at"] for r in rows if "switch/change_detected_at" in r]
        print(seed, "alarms:", alarms, flush=True)


def main() -> None:
    """Command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=["fixed", "agent", "stationary"])
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.mode == "fixed":
        fixed()
    elif args.mode == "agent":
        agent((0, 1, 3), "[{at_step: 1500, gravity: 3.0}]")
    else:
        agent((3, 0), "[]")


if __name__ == "__main__":
    main()
