"""Does a change lift the residual evidence, summed over dimensions, above its recent range?

    python benchmarks/evidence_energy.py [--evidence CSV] [--window 4] [--trailing 40]

The bias detector (:class:`~fastslow.switching.BiasDetector`) runs one CUSUM per
dimension, so a change that moves several dimensions a little each (friction ×0.5 moves
the front leg's joint velocities, `docs/fast_slow.md`) can stay under every threshold
while the evidence, summed over the dimensions, has moved. This script measures one
statistic of that summed evidence. Per scored episode, the *energy* ``E = sum_d u_d**2``,
where ``u_d`` is the detector's own standardised gated mean residual
(``BiasDetector._standardised`` with the detector's default reference and lag and its
minimum gated share; no alarms, no recalibration: a property of the evidence, not a
detector). Then the mean energy of ``--window`` consecutive scored episodes, and its
*ratio* to the largest such mean over the ``--trailing`` windows before it (the recent
range: with 250-step episodes, 40 windows are the last 10,000 steps).

For every run of the committed evidence table (default
``docs/results/data/evidence_cpu.csv``) with a change and at least ``window + trailing``
energies before it, it prints the ratio of the first ``window`` scored episodes after the
change. Against that, the ratio of every window of stationary evidence (the episodes of
runs without a change and before each change; a pretraining whose evidence several runs
carry is counted once): its quantiles, and how many stationary windows reach each
shift's smallest and largest ratio. A shift whose ratios stationary windows reach as
often as once in a hundred cannot be flagged by this statistic without false alarms.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from fastslow.switching import BiasDetector

DIMS = 18  # 17 state dimensions and the reward


def energies(rows: list[dict[str, str]]) -> list[tuple[int, float]]:
    """``(step, E)`` per scored episode once the detector's reference exists, in step order."""
    return [(step, float(sum(v * v for v in u))) for step, u in standardised(rows)]


def standardised(
    rows: list[dict[str, str]], calibration_episodes: int = 10, lag: int = 5
) -> list[tuple[int, list[float]]]:
    """``(step, u)`` per scored episode once the detector's reference exists, in step order.

    ``u`` is the episode's gated mean residual standardised per dimension exactly as
    :class:`~fastslow.switching.BiasDetector` (with this reference and lag, its defaults,
    and its minimum share) standardises it, without alarms or recalibration.
    """
    det = BiasDetector(calibration_episodes=calibration_episodes, lag=lag)
    calibration, keep = det.calibration_episodes, det.calibration_episodes + det.lag
    history: list[list[float]] = []
    out: list[tuple[int, list[float]]] = []
    for r in sorted(rows, key=lambda r: int(r["step"])):
        share = float(r["gated"]) if r["gated"] else math.nan
        m = [float(r[f"rg{d}"]) if r[f"rg{d}"] else math.nan for d in range(DIMS)]
        if not share >= det.min_share or not all(math.isfinite(v) for v in m):
            continue  # the detector scores no evidence from this episode
        ready = len(history) >= keep
        reference = history[:calibration]
        history = [*history, m][-keep:]
        if ready:
            out.append((int(r["step"]), det._standardised(reference, m)))
    return out


def ratios(values: list[float], window: int, trailing: int) -> list[float]:
    """Each window's mean over the largest of the ``trailing`` window means before it."""
    means = np.convolve(values, np.ones(window) / window, "valid")
    return [float(means[k] / means[k - trailing : k].max()) for k in range(trailing, len(means))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evidence", type=Path, default=Path("docs/results/data/evidence_cpu.csv"))
    ap.add_argument("--window", type=int, default=4)
    ap.add_argument("--trailing", type=int, default=40)
    args = ap.parse_args()
    w, t = args.window, args.trailing
    runs: dict[str, list[dict[str, str]]] = defaultdict(list)
    with args.evidence.open() as f:
        for r in csv.DictReader(f):
            runs[r["run"]].append(r)
    stationary: dict[tuple[str, int], list[float]] = {}  # (seed, first step) -> energies
    shifted: dict[str, list[tuple[str, float, float, float]]] = defaultdict(list)
    for name, rows in sorted(runs.items()):
        change = int(float(rows[0]["change_step"])) if rows[0]["change_step"] else None
        series = energies(rows)
        before = [e for s, e in series if change is None or s <= change]
        if len(before) >= w + t:
            key = (rows[0]["seed"], series[0][0])
            if len(before) > len(stationary.get(key, [])):  # the longest copy of it
                stationary[key] = before
        if change is None or len(before) < w + t:
            continue
        after = [e for s, e in series if s > change][:w]
        if len(after) < w:
            continue
        recent = np.convolve(before, np.ones(w) / w, "valid")[-t:].max()
        ratio = float(np.mean(after) / recent)
        shifted[rows[0]["shift"]].append((name, float(np.mean(after)), float(recent), ratio))
    null = np.array([r for values in stationary.values() for r in ratios(values, w, t)])
    print(
        f"# {args.evidence}; energy E = sum over {DIMS} dimensions of u_d^2 (BiasDetector's "
        f"u); window {w} scored episodes; recent range: the {t} windows before"
    )
    print(
        f"\nstationary: {len(null)} windows of {len(stationary)} runs' evidence "
        "(without a change, or before it), ratio to the recent range's largest mean:"
    )
    qs = (0.5, 0.9, 0.99, 1.0)
    print("  " + ", ".join(f"q{q:g} {np.quantile(null, q):.2f}" for q in qs))
    print(
        f"\nthe first {w} scored episodes after each change: their mean E, the recent range's "
        f"largest mean, the ratio, and the stationary windows whose ratio is at least it"
    )
    for _shift, entries in sorted(shifted.items()):
        for name, after_mean, recent_max, ratio in entries:
            print(
                f"  {name:44s} {after_mean:7.1f} {recent_max:7.1f} {ratio:6.2f} "
                f"{int((null >= ratio).sum()):4d} of {len(null)}"
            )
    print("\nper shift: its ratios, lowest to highest")
    for shift, entries in sorted(shifted.items()):
        rs = sorted(r for *_, r in entries)
        print(f"  {shift}: {len(rs)} runs: " + ", ".join(f"{r:.2f}" for r in rs))


if __name__ == "__main__":
    main()
