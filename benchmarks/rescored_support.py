"""The re-scored detector's support gate on the real transitions of the runs' checkpoints.

    python benchmarks/rescored_support.py --runs DIR --seeds 25 26 27 28 \
        [--quantile 0.99] [--min-share 0.1] [--out benchmarks/results/rescored-support.txt]

:class:`~fastslow.switching.RescoredDetector`'s support gate (``support_quantile``) counts
a pair's transition only where its observation lies inside the reference's state support.
It was written after seed 27's false alarm at 22,000, on two training episodes of a
cheetah on its back. This replays the detector with and without the gate on what the
runs' checkpoints hold (``<runs>`` is not in the repository; the layout of
``benchmarks/rescored_checkpoints.py``, with ``--pretrain``, ``--gravity``, ``--mass``
and ``--friction`` naming the sweep directories):

- **state support, stationary**: over each pretraining's ``D_real``, for every pair from
  18,000 on (the detector's first possible alarm), the smaller share of its two episodes'
  observations inside the support of the 30 episodes before it (states only: no model);
- **the changes** at 30,000 (four gravities, body mass x1.5, friction x0.5): the decision
  at 30,500, on the change's first two episodes, with the model of 30,000 (the one the
  live detector read: ``rescored_checkpoints.py --live-seeds`` checks it), without the gate
  (beside the statistic the run logged, equal where the watcher continued the
  pretraining's) and with it, and the threshold the live detector had there;
- **stationary decisions** at 28,000-30,000 with the model of 27,500 (as
  ``rescored_checkpoints.py``'s null fresh and stale), without and with the gate;
- ``--flip SEED:STEP``: a pair decided at STEP scored by the model of 27,500 (which was
  fitted on it: not the live model), without and with the gate.

The threshold compared with is the one the live watcher had at the pretraining's end
(its last checkpoint's state, ``max(4, 1.5 x`` its recent decisions``)``): the threshold of
the decision at 30,250, one before the one replayed; a watcher still calibrating there
could not alarm at all (marked; such a watcher is warm-started in the Fig. 7 runs, so the
logged statistic is another reference's). With the gate on, a whole run's recent
decisions would differ too, so every ``*`` is an estimate.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import torch

from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.switching import RescoredDetector
from fastslow.switching.rescored import RescoredState

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rescored_checkpoints import EPISODE, add_run_arguments, change_runs, feed, logged, model_at

CHANGE = 30000


def live_bar(pretrain: Path) -> tuple[float, bool]:
    """The threshold the live watcher's next decision had at the pretraining's end, and
    whether it was still calibrating (its next decisions could not alarm)."""
    ck = CheckpointStore.load(pretrain / "checkpoints" / "ckpt-000030000.pt")
    state = ck["parts"]["envs"]["watch"]["rescored"]["state"]["_extra_state"]
    det = RescoredDetector()
    det.set_extra_state(state)  # migrates older states
    c = det.envs[0]
    return det._bar(c), len(c.recent) < det.calibration_decisions


def shares(det: RescoredDetector, obs: torch.Tensor, start: int, end: int) -> list[float]:
    """The smaller in-support share of each pair decided from ``start`` to ``end``."""
    n, out = det.calibration_episodes, []
    for stop in range(start, end + 1, EPISODE):
        first = stop - (n + 2) * EPISODE
        if first < 0:
            continue
        eps = [obs[a : a + EPISODE] for a in range(first, stop, EPISODE)]
        c = RescoredState(episodes=eps, obs_dim=obs.shape[-1])
        out.append(min(float(m.double().mean()) for m in det._in_support(c)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(ap)
    ap.add_argument("--quantile", type=float, default=0.99)
    ap.add_argument("--min-share", type=float, default=0.1)
    ap.add_argument("--flip", nargs="*", default=[], help="SEED:STEP pairs to score")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    lines = [
        f"# python benchmarks/rescored_support.py --seeds {' '.join(map(str, args.seeds))} "
        f"--quantile {args.quantile:g} --min-share {args.min_share:g}"
        + (f" --flip {' '.join(args.flip)}" if args.flip else ""),
        "# statistic without the gate / with it (support share of the pair's smaller), the live "
        "threshold at the change; * = above it",
    ]

    def out(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    def det(model, gate: bool) -> RescoredDetector:
        return RescoredDetector(
            model,
            calibration_decisions=0,
            margin=0.0,
            threshold=math.inf,  # never alarms, so its last pair's support share stays
            support_quantile=args.quantile if gate else None,
            support_min_share=args.min_share,
        )

    def decide(model, rows, gate: bool) -> tuple[float, float]:
        d = det(model, gate)
        v = feed(d, rows)[-1]
        return v, d.envs[0].support

    for seed in args.seeds:
        pre = args.runs / args.pretrain / f"s{seed}"
        c27 = CheckpointStore.load(pre / "checkpoints" / "ckpt-000027500.pt")
        c30 = CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt")
        m27, m30 = model_at(c27), model_at(c30)
        rows = c30["parts"]["learner"]["d_real"]["rows"]
        bar, calibrating = live_bar(pre)
        stat = shares(det(None, True), rows["observation"].float(), 18000, CHANGE)
        low = sorted(stat)[:3]
        out(
            f"seed {seed}: live threshold at the change {bar:.2f}"
            + (" (calibrating: no alarm possible)" if calibrating else "")
            + "; stationary pairs 18,000-30,000: "
            f"{len(stat)}, support share lowest {', '.join(f'{v:.3f}' for v in low)}"
        )
        n = RescoredDetector().calibration_episodes
        null_off = feed(det(m27, False), rows[28000 - (n + 2) * EPISODE : CHANGE])[n + 1 :]
        null_on = feed(det(m27, True), rows[28000 - (n + 2) * EPISODE : CHANGE])[n + 1 :]
        fmt = lambda v: "-" if math.isnan(v) else f"{v:.2f}"  # noqa: E731
        out(
            f"  stationary 28,000-30,000 (model of 27,500): without "
            f"{' '.join(fmt(v) for v in null_off)}; with {' '.join(fmt(v) for v in null_on)}"
        )
        for name, run in change_runs(args, seed):
            ck = CheckpointStore.load(run / "checkpoints" / "ckpt-000035000.pt")
            buf = ck["parts"]["learner"]["d_real"]["rows"]
            window = buf[CHANGE - n * EPISODE : CHANGE + 2 * EPISODE]
            off, _ = decide(m30, window, False)
            on, share = decide(m30, window, True)
            live = logged(run, "watch/rescored/score").get(CHANGE + 2 * EPISODE, float("nan"))
            status = json.loads((run / "run.json").read_text())
            how = "warm-started" if "rescored" in (status.get("warm_start") or {}) else ""
            out(
                f"  {name:14s} without {off:6.2f}{'*' if off > bar else ' '} (logged "
                f"{live:6.2f}{' ' + how if how else ''}) | with {on:6.2f}"
                f"{'*' if on > bar else ' '} (share {share:.3f})"
            )
    for item in args.flip:
        seed, step = (int(x) for x in item.split(":"))
        pre = args.runs / args.pretrain / f"s{seed}"
        m27 = model_at(CheckpointStore.load(pre / "checkpoints" / "ckpt-000027500.pt"))
        rows = CheckpointStore.load(pre / "checkpoints" / "ckpt-000030000.pt")
        rows = rows["parts"]["learner"]["d_real"]["rows"]
        n = RescoredDetector().calibration_episodes
        window = rows[step - (n + 2) * EPISODE : step]
        off, _ = decide(m27, window, False)
        on, share = decide(m27, window, True)
        out(
            f"seed {seed} pair decided at {step:,} (model of 27,500): without {off:.2f} | "
            f"with {on:.2f} (share {share:.3f})"
        )
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
