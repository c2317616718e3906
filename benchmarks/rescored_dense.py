"""The re-scored detector replayed exactly on a run that kept a checkpoint after every refit.

    python benchmarks/rescored_dense.py RUN [RUN ...] [--variant NAME:KEY=VALUE,...] \
        [--from 18000] [--show STEP ...] [--out FILE]

:class:`~fastslow.switching.RescoredDetector` scores each decision with the model of the
pair's start. The kept runs save a checkpoint every 2,500 steps, so a false alarm between
two of them (seed 27's at 22,000, seed 31's at 23,750: a cheetah on its back) could not
be replayed: the model its pair was scored by was gone. A run trained with
``checkpoint.every=250 checkpoint.keep=200`` (one checkpoint per episode on HalfCheetah's
250-step episodes) keeps every model the live detector read: the checkpoint at step
``s`` holds the model refitted at ``s``, the one that began the episode starting at ``s``.

For each ``RUN`` (a run directory of ``recipes/paper/fig5_sac_cpu.yaml``) this feeds the
real transitions of its last checkpoint's ``D_real``, episode by episode, through the
detector's own ``_step`` with, at each episode's start, the model of that step's
checkpoint, from the end of the random burn-in (``agent.random_steps``: the first fit,
where the live watcher is armed) to the run's end: every decision, adaptive threshold
and alarm as live.

- **live**: the detector configured as the run's ``switching.rescored`` section; its
  statistics are compared with the logged ``watch/rescored/score`` at every decided step
  (the largest difference is printed), and its decided steps and alarms with the steps
  where the logged ``watch/rescored/decisions`` and ``alarms`` counts rose: it checks
  the replay;
- each ``--variant NAME:KEY=VALUE,...``: the same with those detector arguments changed
  (e.g. ``steady5:support_episodes=5``); none of a variant's decisions changes the run.

Printed per configuration: its alarms, its largest statistic from ``--from`` on (the
rescored detector's first possible alarm after arming at 5,000 is at about 18,000) with
the threshold then, and the statistic and threshold at each ``--show`` step.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import torch

from fastslow import keys
from fastslow.config import load_config
from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.models import GaussianEnsemble
from fastslow.switching import RescoredDetector
from fastslow.switching.warm import _replay

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rescored_checkpoints import EPISODE, logged


def checkpoints(run: Path) -> dict[int, Path]:
    """``step -> checkpoint file`` of the run."""
    return {int(p.stem.split("-")[1]): p for p in CheckpointStore(run / "checkpoints").files()}


def parse_variant(text: str) -> tuple[str, dict[str, object]]:
    """``NAME:KEY=VALUE,...`` -> ``(NAME, {KEY: VALUE})`` (values read as JSON, else text)."""
    name, _, rest = text.partition(":")
    if not name or not rest:
        raise SystemExit(f"--variant {text!r}: expected NAME:KEY=VALUE[,KEY=VALUE...]")
    out: dict[str, object] = {}
    for item in rest.split(","):
        key, eq, value = item.partition("=")
        if not eq:
            raise SystemExit(f"--variant {text!r}: {item!r} is not KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return name, out


def load_run(run: Path, armed_at: int) -> tuple[object, dict[int, dict]]:
    """The last checkpoint's ``D_real`` rows and ``step -> model weights`` from ``armed_at``."""
    ckpts = checkpoints(run)
    rows = CheckpointStore.load(ckpts[max(ckpts)])["parts"]["learner"]["d_real"]["rows"]
    models = {
        s: CheckpointStore.load(p)["parts"]["learner"]["model"]
        for s, p in sorted(ckpts.items())
        if s >= armed_at
    }
    return rows, models


def replay(
    rows: object, models: dict[int, dict], settings: dict[str, object]
) -> dict[int, tuple[float, float, bool]]:
    """``episode end step -> (statistic, threshold, alarm)`` of every decision, as live.

    Episodes are fed from the first step with a model on while each next episode's start
    has one (a gap ends the replay: a decision needs the model of its pair's start).
    """
    det = RescoredDetector(**settings)
    out: dict[int, tuple[float, float, bool]] = {}
    start = min(models)
    while start in models and start + EPISODE <= len(rows):
        model = GaussianEnsemble(17, 6)
        model.load_state_dict(models[start])
        det.model = model.eval()
        ep = rows[start : start + EPISODE].clone()
        ep.set(keys.EPISODE, torch.zeros(EPISODE, dtype=torch.long))
        before, alarms = det.decisions, len(det.alarms)
        _replay(det, ep)
        if det.decisions > before:
            c = det.envs[0]
            out[start + EPISODE] = (c.last_decision, c.threshold, len(det.alarms) > alarms)
        start += EPISODE
    return out


def stepped(counts: dict[int, float]) -> list[int]:
    """The steps where a logged running count rose (a decision, an alarm)."""
    out, last = [], 0.0
    for step in sorted(counts):
        if counts[step] > last:
            out.append(step)
        last = counts[step]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--variant", action="append", default=[], help="NAME:KEY=VALUE,...")
    ap.add_argument("--from", dest="start", type=int, default=18000)
    ap.add_argument("--show", type=int, nargs="*", default=[])
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    variants = [parse_variant(v) for v in args.variant]
    lines = ["# python benchmarks/rescored_dense.py " + " ".join(sys.argv[1:])]

    def out(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    for run in args.runs:
        cfg = load_config(run / "config.yaml")
        live = dataclasses.asdict(cfg.switching.rescored)
        steps = sorted(checkpoints(run))
        rows, models = load_run(run, cfg.agent.random_steps)
        out(f"{run}: checkpoints {steps[0]:,}-{steps[-1]:,} ({len(steps)}); live settings "
            + ", ".join(f"{k}={v}" for k, v in live.items() if v is not None))  # fmt: skip
        scores = logged(run, "watch/rescored/score")
        counts = logged(run, "watch/rescored/decisions")
        alarmed = logged(run, "watch/rescored/alarms")
        for name, change in [("live", {}), *variants]:
            decided = replay(rows, models, {**live, **change})
            alarms = [s for s, (_, _, a) in decided.items() if a]
            late = {s: v for s, v in decided.items() if s >= args.start and not v[2]}
            top = max(late, key=lambda s: late[s][0], default=None)
            text = f"  {name:12s}: {len(decided)} decisions, alarms at " + (
                ", ".join(f"{s:,} ({decided[s][0]:.2f} > {decided[s][1]:.2f})" for s in alarms)
                or "none"
            )
            if top is not None:
                text += (
                    f"; largest from {args.start:,} without alarm {late[top][0]:.2f} at "
                    f"{top:,} (threshold {late[top][1]:.2f})"
                )
            if name == "live":
                diff = max(
                    (abs(v[0] - scores[s]) for s, v in decided.items() if s in scores),
                    default=math.nan,
                )
                same = sorted(decided) == stepped(counts) and alarms == stepped(alarmed)
                text += f"; largest |replay - logged| {diff:.2g}; " + (
                    "decided steps and alarms as logged" if same else "DECISIONS OR ALARMS DIFFER"
                )
            for s in args.show:
                if s in decided:
                    text += f"; at {s:,}: {decided[s][0]:.2f} (threshold {decided[s][1]:.2f})"
            out(text)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
