"""How far apart are a change's first two episodes and a learning agent's stationary ones?

    python benchmarks/bias_separation.py [--evidence CSV] [--calibration 10] [--lag 5] \
        [--statistic sum|clipped|persistent]

The learned-detector issue asks for every gravity shift of ±3 m/s² or more flagged
within 500 real steps (two 250-step episodes) and no false alarm over 30,000 stationary
steps of a learning agent. A detector that must alarm by then decides from at most the
first two episodes after the change. This script measures, on the committed evidence
table (``docs/results/data/evidence_cpu.csv``), how far that evidence stands out from
the evidence of stationary learning, for two statistics of the two episodes'
standardised gated mean residuals ``u1``, ``u2`` (``u`` exactly the bias detector's,
:func:`evidence_energy.standardised`: the default reference of 10 scored episodes before
the newest 5, or ``--calibration`` before the newest ``--lag``; no alarms, no
recalibration):

- ``sum`` (default): ``T = max_d |u1_d + u2_d|``, the per-dimension sum. The bias
  detector's CUSUM (``drift`` 2, ``clip`` 9, threshold 10) is a rule on it: after two
  episodes it alarms in dimension ``d`` when ``u1_d + u2_d > 14`` with both at most 9
  (less where one exceeds ``clip``); one episode alone never alarms;
- ``clipped``: the same sum with each episode's ``u_d`` clipped at ±9 first, as the
  CUSUM clips it;
- ``persistent``: ``T = max_d`` of the smaller of ``|u1_d|`` and ``|u2_d|`` where the two
  have the same sign (0 where not): evidence that persists over both episodes, blind to
  a one-episode spike, which a change's bias is not.

- **Changes**: every run of the table with a gravity, body-mass or friction change and a
  reference before it (``calibration + lag`` scored episodes, 15 by default); ``T`` of
  its first two scored episodes after the change, when both end within 500 steps of it
  ("late" otherwise: an episode not scored for want of known states).
- **Stationary**: every window of two consecutive scored episodes without a change
  (runs without one and the episodes before each change; a pretraining that several runs
  carry counted once, as in ``evidence_energy.py``). Per run, its largest ``T``.

A rule "alarm when ``T`` reaches ``h``" flags a change within 500 steps only if the
change's ``T`` is at least ``h``, and alarms in every stationary run whose largest ``T``
reaches ``h`` (at its first such window, before any recalibration). So the lowest
gravity ``T`` against the stationary runs' largest ones says whether any threshold on
this statistic can meet both goals on these runs. It is a bound for this family only
(per-dimension sums of the two episodes' evidence; other statistics, or evidence other
than the episode's gated mean, are not bounded by it).
"""

from __future__ import annotations

import argparse
import csv
import itertools
from collections import defaultdict
from pathlib import Path

from evidence_energy import standardised

#: Two 250-step episodes: the issue's delay goal.
WITHIN = 500
#: What the default CUSUM (drift 2, clip 9, threshold 10) needs of two episodes' sum in
#: one dimension to alarm at the second (while neither exceeds the clip).
CUSUM = 14.0
#: The bias detector's default ``clip``: the most of one episode's ``u`` its CUSUM takes.
CLIP = 9.0


def _sum(a: float, b: float) -> float:
    return abs(a + b)


def _clipped(a: float, b: float) -> float:
    return abs(max(-CLIP, min(CLIP, a)) + max(-CLIP, min(CLIP, b)))


def _persistent(a: float, b: float) -> float:
    return min(abs(a), abs(b)) if a * b > 0 else 0.0


#: The per-dimension statistics of two episodes' ``u`` (the module docstring).
STATISTICS = {"sum": _sum, "clipped": _clipped, "persistent": _persistent}


def two_episode(
    series: list[tuple[int, list[float]]], statistic: str = "sum"
) -> list[tuple[int, float]]:
    """``(step of the second episode, T)`` for each pair of consecutive scored episodes."""
    per_dim = STATISTICS[statistic]
    return [
        (s2, max(per_dim(a, b) for a, b in zip(u1, u2, strict=True)))
        for (_, u1), (s2, u2) in itertools.pairwise(series)
    ]


Series = list[tuple[int, list[float]]]


def split_evidence(
    evidence: Path, calibration: int = 10, lag: int = 5
) -> tuple[dict[str, Series], dict[str, list[tuple[str, int, Series | None]]]]:
    """The evidence table's stationary series and each change's first two episodes.

    Returns:
        ``(stationary, changes)``: per run, its standardised ``u`` series without a change
        (a pretraining that several runs carry counted once: per seed and first scored
        step, the longest copy); per shift, ``(run, change step, the first two scored
        episodes after it)`` for every run with a change and a reference before it, the
        episodes ``None`` where they do not both end within 500 steps of it.
    """
    runs: dict[str, list[dict[str, str]]] = defaultdict(list)
    with evidence.open() as f:
        for r in csv.DictReader(f):
            runs[r["run"]].append(r)
    # (seed, first scored step) -> (run, its stationary u series), the longest copy
    stationary: dict[tuple[str, int], tuple[str, Series]] = {}
    changes: dict[str, list[tuple[str, int, Series | None]]] = defaultdict(list)
    for name, rows in sorted(runs.items()):
        change = int(float(rows[0]["change_step"])) if rows[0]["change_step"] else None
        series = standardised(rows, calibration, lag)
        if not series:
            continue
        before = [(s, u) for s, u in series if change is None or s <= change]
        key = (rows[0]["seed"], series[0][0])
        if len(before) >= 2 and len(before) > len(stationary.get(key, ("", []))[1]):
            stationary[key] = (name, before)
        if change is None or not before:
            continue
        after = [(s, u) for s, u in series if s > change][:2]
        late = len(after) < 2 or after[1][0] > change + WITHIN
        changes[rows[0]["shift"]].append((name, change, None if late else after))
    return dict(stationary.values()), dict(changes)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evidence", type=Path, default=Path("docs/results/data/evidence_cpu.csv"))
    ap.add_argument("--calibration", type=int, default=10, help="reference episodes")
    ap.add_argument("--lag", type=int, default=5, help="newest episodes kept out of it")
    ap.add_argument("--statistic", choices=sorted(STATISTICS), default="sum")
    args = ap.parse_args()

    def pairs(series: list[tuple[int, list[float]]]) -> list[tuple[int, float]]:
        return two_episode(series, args.statistic)

    stationary_of, firsts = split_evidence(args.evidence, args.calibration, args.lag)
    changes: dict[str, list[tuple[str, int, float | None]]] = defaultdict(list)
    for shift, entries in firsts.items():
        for name, change, after in entries:
            changes[shift].append((name, change, None if after is None else pairs(after)[0][1]))
    windows = [t for series in stationary_of.values() for _, t in pairs(series)]
    per_run = sorted(
        ((max(t for _, t in pairs(s)), name, len(s)) for name, s in stationary_of.items()),
        reverse=True,
    )
    print(
        f"# {args.evidence}; T = {args.statistic} of two consecutive scored episodes, the "
        f"largest over the dimensions (BiasDetector's u; reference {args.calibration} episodes "
        f"before the newest {args.lag})"
    )
    print(
        f"\nstationary: {len(windows)} two-episode windows of {len(stationary_of)} runs' evidence "
        f"({sum(n for *_, n in per_run) * 250:,} steps scored); largest T per run, highest "
        "first (run, scored episodes):"
    )
    for t, name, n in per_run:
        print(f"  {t:6.2f}  {name} ({n})  {where(stationary_of[name], t, args.statistic)}")
    print("\nthe first two scored episodes after each change, T (late: not both within 500 steps):")
    for _shift, entries in sorted(changes.items()):
        for name, _at, t in entries:
            shown = "late" if t is None else f"{t:6.2f}"
            reach = "" if t is None else f"  stationary runs reaching it: {reaching(per_run, t)}"
            print(f"  {name:44s} {shown}{reach}")
    print("\nsummary, per protocol (the step of the change) and shift: the lowest T, and the")
    print(f"stationary runs (of {len(per_run)}) whose largest T reaches it")
    groups: dict[tuple[int, str], list[float | None]] = defaultdict(list)
    for shift, entries in changes.items():
        for _name, at, t in entries:
            groups[(at, shift.split("=")[0])].append(t)
    for (at, kind), ts in sorted(groups.items()):
        got = [t for t in ts if t is not None]
        low = min(got) if got else None
        shown = "-" if low is None else f"{low:.2f}, reached by {reaching(per_run, low)}"
        print(
            f"  change at {at:,}, {kind}: {len(ts)} runs ({len(ts) - len(got)} late), "
            + (
                f"{sum(t > CUSUM for t in got)} above {CUSUM:g}; "
                if args.statistic in ("sum", "clipped")
                else ""
            )
            + f"lowest T {shown}"
        )
    if args.statistic in ("sum", "clipped"):
        above = sum(m > CUSUM for m, *_ in per_run)
        print(f"  stationary runs whose largest T is above {CUSUM:g}: {above}")
    print("\nthresholds on T, per protocol's gravity changes: the lowest one that alarms in no")
    print("stationary run (above the largest stationary T), and the changes it flags")
    top = per_run[0][0]
    for (at, kind), ts in sorted(groups.items()):
        if kind == "gravity":
            got = [t for t in ts if t is not None]
            flagged = sum(t > top for t in got)
            print(f"  change at {at:,}: above {top:.2f}: {flagged} of {len(ts)}")


def where(series: list[tuple[int, list[float]]], t: float, statistic: str) -> str:
    """Where a run's largest ``T`` is: its step, dimension and the two episodes' ``u``."""
    per_dim = STATISTICS[statistic]
    for (_, u1), (s2, u2) in itertools.pairwise(series):
        for d, (a, b) in enumerate(zip(u1, u2, strict=True)):
            if per_dim(a, b) == t:
                return f"at {s2}, dimension {d}: u {a:+.1f} then {b:+.1f}"
    return ""


def reaching(per_run: list[tuple[float, str, int]], t: float) -> int:
    """How many stationary runs have a largest ``T`` of at least ``t``."""
    return sum(m >= t for m, *_ in per_run)


if __name__ == "__main__":
    main()
