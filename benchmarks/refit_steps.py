"""How far can a model refit be bounded before the model gets worse? (``model.refit_steps``)

    python benchmarks/refit_steps.py [--threads 1] [--episodes 60] [--out FILE]

One stream of real HalfCheetah-v5 transitions (250-step episodes: 20 of uniform random
actions, the burn-in, then episodes of random linear tanh policies, a new one per
episode, so the state distribution keeps moving as a learning agent's does) is fed to
the ensemble trainer one episode at a time, exactly as the agents do: after the
burn-in, each new episode is first scored by the current model (``model/episode_error``:
the one-step error on data it has not trained on) and then appended to ``D_real``,
and the model is refitted on all of it. Every setting sees the same stream and the
same model initialisation; the settings differ only in the holdout split and the
refit bound:

- ``redrawn, no cap``: the library's behaviour before 2026-12-15 (a fresh random
  holdout each fit, every fit to ``max_epochs``) with the 50k recipe's
  ``max_epochs: 30``;
- ``fixed, no cap``: the fixed per-row holdout alone;
- ``fixed, cap N``: plus at most ``N`` gradient steps per refit.

Reported per setting: mean episode error over the refits (and over the last half),
the fit seconds in all, gradient steps per refit, how many refits stopped early. The
JSON report (date, CPU, threads, command, git commit) goes to ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict

from fastslow.bench.common import machine_info
from fastslow.models import EnsembleTrainer, GaussianEnsemble, episode_error

STEPS = 250
BURN_IN = 20


def stream(episodes: int, seed: int = 0) -> list[TensorDict]:
    """``episodes`` episodes of real HalfCheetah-v5 transitions (see the module doc)."""
    env = gym.make("HalfCheetah-v5")
    rng = np.random.default_rng(seed)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    out = []
    obs, _ = env.reset(seed=seed)
    for ep in range(episodes):
        w = rng.normal(0, 1.0 / np.sqrt(obs_dim), (act_dim, obs_dim))
        rows: dict[str, list[np.ndarray]] = {"o": [], "a": [], "n": [], "r": []}
        for _ in range(STEPS):
            if ep < BURN_IN:
                act = rng.uniform(-1, 1, act_dim)
            else:
                act = np.tanh(w @ obs + rng.normal(0, 0.3, act_dim))
            nxt, rew, term, trunc, _ = env.step(act.astype(np.float32))
            for k, v in zip("oanr", (obs, act, nxt, [rew]), strict=True):
                rows[k].append(np.asarray(v, dtype=np.float32))
            obs = nxt
            if term or trunc:
                obs, _ = env.reset()
        obs, _ = env.reset()
        t = {k: torch.from_numpy(np.stack(v)) for k, v in rows.items()}
        out.append(
            TensorDict(
                {
                    "observation": t["o"],
                    "action": t["a"],
                    "next": {"observation": t["n"], "reward": t["r"]},
                },
                [STEPS],
            )
        )
    return out


def run(data: list[TensorDict], split: str, cap: int | None, max_epochs: int) -> dict:
    """Feed the stream to a fresh model; refit after each episode past the burn-in."""
    torch.manual_seed(0)
    model = GaussianEnsemble(17, 6, members=7, elites=5, hidden_size=200)
    trainer = EnsembleTrainer(model, max_epochs=max_epochs, refit_steps=cap, split=split)
    gen = torch.Generator().manual_seed(0)
    errors, steps, early, fit_s = [], [], 0, 0.0
    for i in range(BURN_IN, len(data) + 1):
        if i > BURN_IN:
            errors.append(episode_error(model, data[i - 1]))
        start = time.perf_counter()
        fit = trainer.fit(torch.cat(data[:i]), generator=gen)
        fit_s += time.perf_counter() - start
        if i > BURN_IN:
            steps.append(fit.grad_steps)
            early += fit.stopped_early
    half = len(errors) // 2
    return {
        "split": split,
        "refit_steps": cap,
        "max_epochs": max_epochs,
        "refits": len(errors),
        "episode_error_mean": float(np.mean(errors)),
        "episode_error_last_half": float(np.mean(errors[half:])),
        "episode_errors": errors,
        "fit_seconds": fit_s,
        "grad_steps_per_refit": float(np.mean(steps)),
        "stopped_early": early,
    }


def main() -> None:
    """Run every setting on one stream; print a table and write the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--episodes", type=int, default=60, help="episodes incl. 20 burn-in")
    parser.add_argument("--caps", type=int, nargs="+", default=[125, 250, 500, 1000])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/refit-steps.json"))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    data = stream(args.episodes)
    settings = [("redrawn", None), ("fixed", None)] + [("fixed", c) for c in args.caps]
    rows = []
    for split, cap in settings:
        rows.append(run(data, split, cap, max_epochs=30))
        r = rows[-1]
        print(
            f"{split:8s} cap={cap!s:>5s}  error {r['episode_error_mean']:.4f} "
            f"(last half {r['episode_error_last_half']:.4f})  fits {r['fit_seconds']:7.1f} s  "
            f"steps/refit {r['grad_steps_per_refit']:7.1f}  early {r['stopped_early']}"
            f"/{r['refits']}",
            flush=True,
        )
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    report = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": "python " + " ".join(sys.argv),
        "commit": commit,
        "machine": machine_info(),
        "episodes": args.episodes,
        "burn_in_episodes": BURN_IN,
        "settings": rows,
    }
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
