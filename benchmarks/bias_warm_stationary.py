"""Live episodes against the warm-started reference: stationary drift vs a real change.

    python benchmarks/bias_warm_stationary.py RUN_DIR [RUN_DIR ...] [--episodes N]

A run from a kept pretraining warm-starts :class:`~fastslow.switching.BiasDetector` on the
held-out rows of the pretraining's last episodes (:mod:`fastslow.switching.warm`); its
first decisions standardise each live episode's gated mean residual by that warm
reference's mean and spread. This script asks whether that reference describes live
episodes when nothing changes. Per run (its seed's packaged pretraining, as
``benchmarks/bias_warm_offline.py`` loads it; the episodes from the run's
``watch/evidence`` rows), it prints:

- the ratio of the live episodes' spread to the warm reference's, per dimension (with
  rows independent, ``sqrt(held-out rows per episode / live rows per episode)``, about
  0.45 at 250-step episodes with a 20 % holdout, is what a matching reference gives);
- each of the first ``N`` live episodes' largest standardised component ``|z|``, its
  dimension, how many dimensions exceed 3, and the run's own bias watcher's score and
  alarm at that episode (``watch/bias/*``).

The summary line per run is the largest ``|z|`` over those episodes (for a stationary
run: the excursion a threshold must stay above; for a changed one: the first episode's
evidence a threshold must stay below).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from bias_warm_offline import _from_run, warm_detector

from fastslow.config import load_config


def _live_bias(run: Path) -> dict[int, tuple[float, int | None]]:
    """The run's own bias watcher per episode: ``step -> (score, alarm_at or None)``."""
    out = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        r = json.loads(line) if line else {}
        if "watch/bias/score" in r:
            out[int(r["step"])] = (r["watch/bias/score"], r.get("watch/bias/alarm_at"))
    return out


def _alarms(run: Path) -> dict[str, list[int]]:
    """Every watcher's alarm steps in the run (``watch/<name>/alarm_at``)."""
    cfg = load_config(run / "config.yaml")
    out: dict[str, list[int]] = {n: [] for n in cfg.switching.watch if n != "evidence"}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        r = json.loads(line) if line else {}
        for n in out:
            if f"watch/{n}/alarm_at" in r:
                out[n].append(int(r[f"watch/{n}/alarm_at"]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=12)
    args = parser.parse_args()
    torch.set_printoptions(precision=2, linewidth=200, sci_mode=False)
    warmed: dict[int, torch.Tensor] = {}
    for run in args.runs:
        seed = load_config(run / "config.yaml").run.seed
        if seed not in warmed:
            det, n = warm_detector(seed, {})
            warmed[seed] = torch.tensor(det.envs[0].history, dtype=torch.float64)
            print(f"# seed {seed}: warm reference of {len(warmed[seed])} episodes, {n} rows")
        ref = warmed[seed]
        mean, std = ref.mean(0), ref.std(0).clamp_min(1e-3)
        eps = sorted(_from_run(run), key=lambda r: int(r["step"]))
        live = torch.tensor(
            [[float(r[f"rg{d}"]) for d in range(ref.shape[1])] for r in eps], dtype=torch.float64
        )
        z = (live - mean) / std
        print(f"## {run.parent.name}/{run.name}: {len(eps)} live episodes")
        print(f"alarms of the run's watchers (watch/*/alarm_at): {_alarms(run)}")
        print(f"live spread / warm spread per dimension: {live.std(0) / std}")
        live_bias = _live_bias(run)
        for r, zz in list(zip(eps, z, strict=True))[: args.episodes]:
            i = int(zz.abs().argmax())
            score, alarm = live_bias.get(int(r["step"]), (None, None))
            print(
                f"  step {r['step']}: max |z| {zz.abs().max():5.1f} (dimension {i:2d}, "
                f"z {zz[i]:+5.1f}), dimensions over 3: {int((zz.abs() > 3).sum())}"
                + ("" if score is None else f"; the run's bias watcher: score {score:.2f}")
                + (f", ALARM at {alarm}" if alarm else "")
            )
        top = z[: args.episodes].abs().amax(1)
        print(
            f"  largest |z| over the first {min(args.episodes, len(eps))} episodes: "
            f"{top.max():.1f} (episode {int(top.argmax()) + 1}); first episode {top[0]:.1f}"
        )


if __name__ == "__main__":
    main()
