"""Which state dimensions a change moves, in the bias detector's own units, run by run.

    python benchmarks/evidence_dims.py [--evidence CSV] [--episodes N] [RUN ...]

:class:`~fastslow.switching.BiasDetector` standardises each episode's gated mean residual
per dimension, ``u_d = (m_d - a_d) / b_d``, by the mean ``a`` and spread ``b`` of the
``calibration_episodes`` (10) scored episodes before the newest ``lag`` (5), and its CUSUM
gains ``min(u_d, clip) - drift`` per episode (``drift`` 2 by default). This prints, for
each run of the committed evidence table (``docs/results/data/evidence_cpu.csv``) with
episodes logged before its change (the *continued* runs of ``benchmarks/bias_grid.py``):

- the reference exactly as the detector holds it at the change (the 10 scored episodes
  that end 5 before it);
- ``u_d`` of the first ``--episodes`` (4) scored episodes after the change, for the five
  dimensions with the largest mean ``|u_d|`` over them, named as HalfCheetah-v5 names
  them (``x = (s' - s, r)``: 17 observation deltas, then the reward);
- for scale, the largest ``|u_d|`` of any dimension over the 5 stationary episodes just
  before the change (outside the reference, as the detector sees them).

A dimension whose ``u_d`` stays below ``drift`` adds nothing to its CUSUM: that is how a
change can move the residuals every episode and still never be flagged. No setting is
replayed here (``benchmarks/bias_grid.py`` does that); only the evidence is read.
"""

from __future__ import annotations

import csv
import statistics
import sys
from collections import defaultdict
from pathlib import Path

EVIDENCE = Path("docs/results/data/evidence_cpu.csv")
#: ``x = (s' - s, r)`` of HalfCheetah-v5: ``qpos[1:]``, ``qvel``, then the reward.
DIMS = [
    *("rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"),
    *("vx", "vz", "vrooty", "v_bthigh", "v_bshin", "v_bfoot", "v_fthigh", "v_fshin"),
    *("v_ffoot", "reward"),
]
CALIBRATION, LAG, MIN_SHARE = 10, 5, 0.5  # BiasDetector's defaults


def _episodes(rows: list[dict]) -> list[tuple[int, list[float]]]:
    """The scored episodes (gated share at least ``MIN_SHARE``): (step, gated means)."""
    dims = sorted(int(k[2:]) for k in rows[0] if k.startswith("rg") and k[2:].isdigit())
    return [
        (int(r["step"]), [float(r[f"rg{d}"]) for d in dims])
        for r in rows
        if float(r["gated"]) >= MIN_SHARE
    ]


def report(name: str, rows: list[dict], episodes: int) -> list[str]:
    """The lines for one run, or none where it has too few episodes before its change."""
    if not rows[0].get("change_step"):
        return []
    change = int(rows[0]["change_step"])
    eps = _episodes(rows)
    before = [m for s, m in eps if s <= change]
    after = [m for s, m in eps if s > change][:episodes]
    if len(before) < CALIBRATION + LAG or not after:
        return []
    ref = before[-(CALIBRATION + LAG) : -LAG]
    dim_count = len(ref[0])
    a = [statistics.fmean(m[d] for m in ref) for d in range(dim_count)]
    b = [statistics.pstdev([m[d] for m in ref]) or 1e-12 for d in range(dim_count)]

    def u(m: list[float]) -> list[float]:
        return [(m[d] - a[d]) / b[d] for d in range(dim_count)]

    post = [u(m) for m in after]
    stationary = max(abs(x) for m in before[-LAG:] for x in u(m))
    mean_abs = [statistics.fmean(abs(p[d]) for p in post) for d in range(dim_count)]
    top = sorted(range(dim_count), key=lambda d: -mean_abs[d])[:5]
    lines = [
        f"{name} (change at {change}; largest |u| in the 5 episodes before it: {stationary:.1f})"
    ]
    for d in top:
        label = DIMS[d] if dim_count == len(DIMS) else f"dim {d}"
        values = ", ".join(f"{p[d]:+.1f}" for p in post)
        lines.append(f"  {label:>9}: u = {values}  (mean |u| {mean_abs[d]:.1f})")
    return lines


def main(argv: list[str]) -> None:
    args = list(argv)
    evidence, episodes = EVIDENCE, 4
    if "--evidence" in args:
        i = args.index("--evidence")
        evidence = Path(args[i + 1])
        del args[i : i + 2]
    if "--episodes" in args:
        i = args.index("--episodes")
        try:
            episodes = int(args[i + 1])
        except (IndexError, ValueError):
            raise SystemExit("--episodes takes a whole number of episodes") from None
        del args[i : i + 2]
    if not evidence.is_file():
        raise SystemExit(f"{evidence}: none (benchmarks/detector_table.py --evidence writes it)")
    runs: dict[str, list[dict]] = defaultdict(list)
    with evidence.open(newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            runs[r["run"]].append(r)
    unknown = [a for a in args if a not in runs]
    if unknown:
        raise SystemExit(f"{evidence}: no run named {', '.join(unknown)}")
    print(f"# python benchmarks/evidence_dims.py {' '.join(argv)}".rstrip())
    print(f"# evidence: {evidence}; u_d of the first {episodes} scored episodes after each change")
    for name in args or sorted(runs):
        rows = sorted(runs[name], key=lambda r: int(r["step"]))
        for line in report(name, rows, episodes):
            print(line)


if __name__ == "__main__":
    main(sys.argv[1:])
