"""Would the persistence rule gain from combining its evidence over the state's dimensions?

    python benchmarks/persistence_combine.py [--chosen docs/results/data/evidence_cpu.csv] \
        [--heldout docs/results/data/evidence_heldout.csv]

The persistence detector (:class:`fastslow.switching.PersistenceDetector`) alarms on the
largest over the dimensions of ``p_d = min(|u1_d|, |u2_d|)`` where two consecutive scored
episodes' standardised residual biases ``u1_d``, ``u2_d`` share a sign (0 where not; its
reference, 30 episodes before the newest 5). Its held-out misses are gravity changes to
6.81 whose ``p`` stays below 4.1 in every dimension. A change moves several dimensions at
once, so a statistic that adds them up might separate it from stationary learning better.
For each way of combining ``p`` over the dimensions — the largest (the detector's), the
Euclidean norm, the sum of the two or three largest, the sum of all — this script takes the
threshold that alarms in no stationary run of the seeds it was chosen on (``--chosen``,
seeds 0–11: just above their largest value), and counts, on those seeds and on the held-out
ones (``--heldout``, seeds 12–17, looked at before this was written, and 18–19, run
after it), the gravity changes at 30,000 above it (flagged within
500 steps) and the stationary runs reaching it (false alarms). The stationary runs and the
changes are those of ``benchmarks/bias_separation.py``. Report:
``benchmarks/results/persistence-combine.txt``.
"""

from __future__ import annotations

import argparse
import itertools
import math
from collections.abc import Callable
from pathlib import Path

from bias_separation import _persistent, split_evidence

#: Ways of combining the per-dimension persistent evidence ``p`` (the module docstring).
COMBINE: dict[str, Callable[[list[float]], float]] = {
    "largest": max,
    "norm": lambda p: math.sqrt(sum(x * x for x in p)),
    "top 2": lambda p: sum(sorted(p)[-2:]),
    "top 3": lambda p: sum(sorted(p)[-3:]),
    "sum": sum,
}


def per_dim(u1: list[float], u2: list[float]) -> list[float]:
    """``p_d`` of two consecutive episodes' ``u``."""
    return [_persistent(a, b) for a, b in zip(u1, u2, strict=True)]


def measure(evidence: Path) -> tuple[list[list[list[float]]], list[list[float] | None]]:
    """Per stationary run its windows' ``p``; per gravity change at 30,000 its first ``p``."""
    stationary, changes = split_evidence(evidence, 30, 5)
    windows = [
        [per_dim(u1, u2) for (_, u1), (_, u2) in itertools.pairwise(series)]
        for series in stationary.values()
    ]
    firsts = [
        None if after is None else per_dim(after[0][1], after[1][1])
        for shift, entries in changes.items()
        if shift.startswith("gravity")
        for _name, at, after in entries
        if at == 30000
    ]
    return [w for w in windows if w], firsts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chosen", type=Path, default=Path("docs/results/data/evidence_cpu.csv"))
    ap.add_argument("--heldout", type=Path, default=Path("docs/results/data/evidence_heldout.csv"))
    args = ap.parse_args()
    chosen, held = measure(args.chosen), measure(args.heldout)
    print(f"# python benchmarks/persistence_combine.py --chosen {args.chosen} \\")
    print(f"#     --heldout {args.heldout}")
    print(
        f"# stationary runs: {len(chosen[0])} chosen on, {len(held[0])} held out; gravity "
        f"changes at 30,000: {len(chosen[1])} and {len(held[1])}"
    )
    print(
        "combine  | threshold (chosen-on stationary max) | chosen on: changes above | "
        "held out: changes above, stationary runs reaching it (largest)"
    )
    for name, f in COMBINE.items():
        top = max(f(p) for run in chosen[0] for p in run)

        def above(firsts: list[list[float] | None], top: float = top, f: Callable = f) -> int:
            return sum(p is not None and f(p) > top for p in firsts)

        held_max = [max(f(p) for p in run) for run in held[0]]
        reach = sum(m > top for m in held_max)
        print(
            f"{name:8} | {top:6.2f} | {above(chosen[1]):2d} of {len(chosen[1])} | "
            f"{above(held[1]):2d} of {len(held[1])}, {reach} of {len(held_max)} "
            f"({max(held_max):.2f})"
        )


if __name__ == "__main__":
    main()
