"""Does a change move the residual evidence out of its stationary range, summed over dimensions?

    python benchmarks/evidence_energy.py [--evidence CSV] [--window 4]

The bias detector (:class:`~fastslow.switching.BiasDetector`) runs one CUSUM per
dimension, so a change that moves several dimensions a little each (friction ×0.5 moves
the front leg's joint velocities, `docs/fast_slow.md`) can stay under every threshold
while the evidence, summed over the dimensions, has moved. This script asks whether any
statistic of that evidence could flag such a change: per episode the *energy*
``E = sum_d u_d**2``, where ``u_d`` is the standardised gated mean residual exactly as the
detector computes it (reference: the 10 scored episodes before the newest 5, mean and
unbiased standard deviation clamped at 1e-3; episodes with a gated share below 0.5 or a
non-finite residual skipped). Without recalibration: this is a property of the evidence,
not a detector.

For every run of the committed evidence table (default
``docs/results/data/evidence_cpu.csv``) with a change and at least 20 scored
episodes before it, it prints the mean energy of the first ``--window`` scored episodes
after the change (``after``) against the stationary range before it: the largest and the
95th percentile of the same rolling mean over the scored episodes before the change
(``before max``, ``before p95``). Where ``after`` is below ``before max``, a rule that
flagged a window as high as this one would have flagged the stationary part of the
same run already: no statistic of the summed evidence separates that change from the
run's own stationary fluctuation. Then, per protocol and shift, how many runs have
``after`` above ``before max``.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

CALIBRATION, LAG, MIN_SHARE, DIMS = 10, 5, 0.5, 18


def energies(rows: list[dict[str, str]]) -> list[tuple[int, float]]:
    """``(step, E)`` per scored episode after the first reference window, in step order."""
    history: list[list[float]] = []
    out = []
    for r in sorted(rows, key=lambda r: int(r["step"])):
        share = float(r["gated"]) if r["gated"] else math.nan
        m = [float(r[f"rg{d}"]) if r[f"rg{d}"] else math.nan for d in range(DIMS)]
        if not share >= MIN_SHARE or not all(math.isfinite(v) for v in m):
            continue
        ready = len(history) >= CALIBRATION + LAG
        reference = history[:CALIBRATION]
        history = [*history, m][-(CALIBRATION + LAG) :]
        if not ready:
            continue
        t = np.array(reference)
        u = (np.array(m) - t.mean(0)) / np.maximum(t.std(0, ddof=1), 1e-3)
        out.append((int(r["step"]), float((u**2).sum())))
    return out


def protocol(run: str) -> str:
    """The protocol a run's name says: from scratch (change at 15,000) or continued."""
    return "from scratch" if run.startswith("detector_shift") else "from the kept pretraining"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evidence", type=Path, default=Path("docs/results/data/evidence_cpu.csv"))
    ap.add_argument("--window", type=int, default=4)
    args = ap.parse_args()
    runs: dict[str, list[dict[str, str]]] = defaultdict(list)
    with args.evidence.open() as f:
        for r in csv.DictReader(f):
            runs[r["run"]].append(r)
    w = args.window
    print(f"# {args.evidence}; energy E = sum over {DIMS} dimensions of u_d^2; window {w}")
    print(f"{'run':44s} {'after':>7s} {'before max':>10s} {'before p95':>10s} {'episodes':>8s}")
    tally: dict[tuple[str, str], list[bool]] = defaultdict(list)
    for name, rows in sorted(runs.items()):
        change = rows[0]["change_step"]
        if not change:
            continue
        series = energies(rows)
        before = [e for s, e in series if s <= int(float(change))]
        after = [e for s, e in series if s > int(float(change))][:w]
        if len(before) < 20 or len(after) < w:
            continue
        rolling = np.convolve(before, np.ones(w) / w, "valid")
        a = float(np.mean(after))
        print(
            f"{name:44s} {a:7.1f} {rolling.max():10.1f} {np.percentile(rolling, 95):10.1f} "
            f"{len(before):8d}"
        )
        tally[(protocol(name), rows[0]["shift"])].append(a > rolling.max())
    print(f"\nruns whose first {w} episodes after the change are above the stationary maximum:")
    for (proto, shift), above in sorted(tally.items()):
        print(f"  {proto}, {shift}: {sum(above)} of {len(above)}")


if __name__ == "__main__":
    main()
