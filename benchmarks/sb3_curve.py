"""Stable-Baselines3 SAC's learning curve on the protocol of ``sac_model_free_cpu.yaml``.

    python benchmarks/sb3_curve.py --seeds 0 1 2 --out docs/results/data/sac50k_sb3.csv

The reference of the science issue's item 2 (its goal, >= 830 at 25,000 real steps, is
what SB3 SAC with its defaults scores at 50,000 on HalfCheetah-v5 with 250-step
episodes): ``SAC("MlpPolicy", env)`` with its defaults but ``learning_starts`` = 5,000
(uniform-random actions until then, as our burn-in), one update per real step, evaluated
like ours — 10 deterministic episodes every 2,500 real steps, on a separate env with reset
seeds ``10_000 + i`` (:func:`fastslow.bench.peers.evaluate_actions`) — but not after
the first episode, where our runs also evaluate (step 250), so an early-window score
over its evaluations has one untrained point fewer than ours. One row per
evaluation in the columns of ``docs/results/data/sac50k.csv`` (``agent`` = ``sb3``,
``run`` = ``sb3/s<seed>``, the training's wall clock without evaluations), appended to
``--out`` as each seed finishes (seeds already there are skipped). One thread
(``torch.set_num_threads(1)``), CPU. Needs the ``peers`` extra (stable-baselines3).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import time
from pathlib import Path

import gymnasium as gym
import torch

from fastslow.bench.peers import ENV, EPISODE, evaluate_actions

COLUMNS = ["figure", "agent", "gravity", "seed", "step", "eval_return", "label", "env",
           "episode_steps", "run", "commit", "wall_clock_s", "sb3"]  # fmt: skip


def curve(seed: int, steps: int, random_steps: int, every: int, episodes: int) -> list[dict]:
    """Train SB3 SAC for ``steps`` real steps, evaluating every ``every``; one row each."""
    import stable_baselines3
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    rows: list[dict] = []
    evaluating = [0.0]  # seconds spent evaluating, subtracted from the wall clock

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % every == 0:
                start = time.perf_counter()
                score = evaluate_actions(
                    lambda obs: self.model.predict(obs, deterministic=True)[0], episodes
                )
                evaluating[0] += time.perf_counter() - start
                rows.append({"step": self.num_timesteps, "eval_return": score})
                print(f"seed {seed} step {self.num_timesteps}: {score:.1f}", flush=True)
            return True

    start = time.perf_counter()
    env = gym.make(ENV, max_episode_steps=EPISODE)
    model = SAC("MlpPolicy", env, learning_starts=random_steps, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=steps, callback=Evaluate())
    wall = time.perf_counter() - start - evaluating[0]
    env.close()
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    base = {"figure": "sac50k", "agent": "sb3", "gravity": 9.81, "seed": seed,
            "label": "SB3 SAC (defaults)", "env": ENV, "episode_steps": EPISODE,
            "run": f"sb3/s{seed}", "commit": commit, "wall_clock_s": round(wall, 3),
            "sb3": stable_baselines3.__version__}  # fmt: skip
    return [base | r for r in rows]


def main() -> None:
    """Command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--random-steps", type=int, default=5_000)
    parser.add_argument("--every", type=int, default=2_500)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    done = set()
    if args.out.is_file():
        with args.out.open(encoding="utf-8") as f:
            done = {int(r["seed"]) for r in csv.DictReader(f)}
    for seed in args.seeds:
        if seed in done:
            print(f"seed {seed}: in {args.out}, skipped")
            continue
        rows = curve(seed, args.steps, args.random_steps, args.every, args.episodes)
        new = not args.out.is_file()
        with args.out.open("a", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, COLUMNS)
            if new:
                writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
