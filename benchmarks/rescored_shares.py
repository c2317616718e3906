"""How much of a pair lies inside the re-scored detector's (steady) support, from states alone.

    python benchmarks/rescored_shares.py --runs DIR [--pair RUN:STEP ...] [--change RUN ...] \
        [--episodes 1 3 5 10] [--quantile 0.99] [--out FILE]

:class:`~fastslow.switching.RescoredDetector`'s support gate keeps a pair's state where it
lies near the reference's observations; with ``support_episodes = m``, near observations
of at least ``m`` distinct reference episodes. Which states it keeps depends on the
observations only, not on the model, so this reads them from the runs' ``D_real`` (the
run directories, ``<runs>``, are not in the repository) and prints, per ``m``, the share of
each of the pair's two episodes inside (the detector's own ``_in_support``, at its
defaults otherwise: a 30-episode reference, every 5th observation):

- ``--pair RUN:STEP``: the pair decided at STEP (the two episodes ending there) against
  the 30 before it, from RUN's last checkpoint;
- ``--change RUN``: a Fig. 7 run's change at 30,000, decided at 30,500 (its first two
  episodes) against the pretraining's 30 episodes before it, from RUN's checkpoint at
  35,000.

A pair episode with a smaller share than ``support_min_share`` (0.1 by default) carries no
evidence; the novelty gate drops more (not applied here).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.switching import RescoredDetector
from fastslow.switching.rescored import RescoredState

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rescored_checkpoints import EPISODE


def episodes(rows: object, start: int, stop: int) -> list[torch.Tensor]:
    """The detector's recorded rows (observation, action, next observation, reward) of
    the 250-step episodes in ``[start, stop)``."""
    out = []
    for k in range(start, stop, EPISODE):
        r = rows[k : k + EPISODE]  # type: ignore[index]
        parts = [r["observation"], r["action"], r["next", "observation"], r["next", "reward"]]
        out.append(torch.cat([p.reshape(EPISODE, -1) for p in parts], -1).float())
    return out


def shares(
    eps: list[torch.Tensor], obs: int, ms: list[int], quantile: float
) -> dict[int, tuple[float, float]]:
    """``m -> (share inside of the pair's first episode, of its second)``; ``obs``: the
    observation's width."""
    out = {}
    for m in ms:
        det = RescoredDetector(support_quantile=quantile, support_episodes=m)
        inside = det._in_support(RescoredState(episodes=eps, obs_dim=obs))
        out[m] = (float(inside[0].double().mean()), float(inside[1].double().mean()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--pair", nargs="*", default=[], help="RUN:STEP (RUN under --runs)")
    ap.add_argument("--change", nargs="*", default=[], help="Fig. 7 RUN (under --runs)")
    ap.add_argument("--episodes", type=int, nargs="+", default=[1, 3, 5, 10])
    ap.add_argument("--quantile", type=float, default=0.99)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    n = RescoredDetector().calibration_episodes
    lines = ["# python benchmarks/rescored_shares.py " + " ".join(sys.argv[1:])]
    lines.append("# per support_episodes m: the share of the pair's first / second episode inside")

    def out(name: str, d: dict[int, tuple[float, float]]) -> None:
        line = f"{name}: " + "; ".join(f"m={m} {a:.3f} / {b:.3f}" for m, (a, b) in d.items())
        print(line, flush=True)
        lines.append(line)

    for item in args.pair:
        run, _, step = item.rpartition(":")
        latest = CheckpointStore(args.runs / run / "checkpoints").load_latest()
        rows = latest["parts"]["learner"]["d_real"]["rows"]
        eps = episodes(rows, int(step) - (n + 2) * EPISODE, int(step))
        d = shares(eps, rows["observation"].shape[-1], args.episodes, args.quantile)
        out(f"{run} pair decided at {int(step):,}", d)
    for run in args.change:
        ck = args.runs / run / "checkpoints" / "ckpt-000035000.pt"
        rows = CheckpointStore.load(ck)["parts"]["learner"]["d_real"]["rows"]
        eps = episodes(rows, 30000 - n * EPISODE, 30000 + 2 * EPISODE)
        d = shares(eps, rows["observation"].shape[-1], args.episodes, args.quantile)
        out(f"{run} change decided at 30,500", d)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
