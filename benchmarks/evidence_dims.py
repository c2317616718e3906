"""Which state dimensions a change moves, in the bias detector's own units, run by run.

    python benchmarks/evidence_dims.py [--evidence CSV] [--episodes N] [RUN ...]

:class:`~fastslow.switching.BiasDetector` (default settings) standardises each scored
episode's gated mean residual per dimension, ``u_d = (m_d - a_d) / b_d``, by the mean
``a`` and the sample spread ``b`` of its reference — the ``calibration_episodes`` (10)
scored episodes before the newest ``lag`` (5) earlier ones, a window that slides with every
episode — and its two-sided CUSUM per dimension gains ``min(|u_d|, clip) - drift`` in
the direction of ``u_d``; it raises a change when a CUSUM exceeds its threshold. This
replays that detector, unchanged, from the first logged episode of each run of the
committed evidence table (``docs/results/data/evidence_cpu.csv``) that has episodes
before its change (the *continued* runs of ``benchmarks/bias_grid.py``; rows without a
``change_step`` column value and with a shift are the protocol of then, a change at
30,000), and prints:

- for the five dimensions with the largest mean ``|u_d|`` over the first ``--episodes``
  (6) scored episodes after the change, named as HalfCheetah-v5 names them
  (``x = (s' - s, r)``: 17 observation deltas, then the reward): ``u_d`` and, after each
  episode, that dimension's CUSUM (the larger of its two sides), as the detector holds
  them;
- the detector's threshold, the episode (if any) after the change at which it alarms,
  and for scale the largest ``|u_d|`` of any dimension over the 5 scored episodes just
  before the change.

A dimension whose ``|u_d|`` stays near ``drift`` adds little to its CUSUM: that is how a
change can move the residuals every episode and still not be flagged. Only the evidence
is read; ``benchmarks/bias_grid.py`` replays other settings.
"""

from __future__ import annotations

import math
import statistics
import sys
from pathlib import Path

from bias_grid import _where, read_runs

from fastslow.switching import BiasDetector

EVIDENCE = Path("docs/results/data/evidence_cpu.csv")
#: ``x = (s' - s, r)`` of HalfCheetah-v5: ``qpos[1:]``, ``qvel``, then the reward.
DIMS = [
    *("rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"),
    *("vx", "vz", "vrooty", "v_bthigh", "v_bshin", "v_bfoot", "v_fthigh", "v_fshin"),
    *("v_ffoot", "reward"),
]


def replay(rows: list[dict]) -> list[dict]:
    """The default detector fed every row in order; per scored episode its step, ``u``,
    per-dimension CUSUM (after the episode), threshold and whether it alarmed."""
    dims = sorted(int(k[2:]) for k in rows[0] if k.startswith("rg") and k[2:].isdigit())
    det = BiasDetector()
    state = det.envs[0]
    keep = det.calibration_episodes + det.lag
    out = []
    for r in rows:
        m = [float(r[f"rg{d}"]) for d in dims]
        share = float(r["gated"])
        if share < det.min_share or not all(math.isfinite(v) for v in m):
            continue  # not scored, as in BiasDetector.update
        u = cusum = None
        if len(state.history) >= keep:
            u = det._standardised(state.history[: det.calibration_episodes], m)
            # the CUSUMs after this episode, before an alarm's recalibration clears them
            up, down = list(state.up or [0.0] * len(m)), list(state.down or [0.0] * len(m))
            det._step_cusum(up, down, u)
            cusum = [max(a, b) for a, b in zip(up, down, strict=True)]
        alarm = det.update(m, share)
        out.append({"step": int(r["step"]), "u": u, "cusum": cusum, "alarm": alarm,
                    "threshold": state.threshold})  # fmt: skip
    return out


def report(name: str, rows: list[dict], episodes: int) -> list[str]:
    """The lines for one run, or none where it has no change or too few episodes."""
    change, _ = _where(rows)
    if change is None:
        return []
    eps = replay(rows)
    before = [e for e in eps if e["step"] <= change and e["u"] is not None][-5:]
    after = [e for e in eps if e["step"] > change][:episodes]
    alarm = next((i + 1 for i, e in enumerate(after) if e["alarm"]), None)
    after = after[:alarm]  # after an alarm the detector recalibrates: no u for a while
    if not before or not after or any(e["u"] is None for e in after):
        return []
    dim_count = len(after[0]["u"])
    mean_abs = [statistics.fmean(abs(e["u"][d]) for e in after) for d in range(dim_count)]
    top = sorted(range(dim_count), key=lambda d: -mean_abs[d])[:5]
    stationary = max(abs(x) for e in before for x in e["u"])
    threshold = after[0]["threshold"]
    lines = [
        f"{name} (change at {change}; threshold {threshold:.1f}; alarm "
        + (f"at episode {alarm}" if alarm else f"not in the first {len(after)} episodes")
        + f"; largest |u| in the 5 scored episodes before the change: {stationary:.1f})"
    ]
    for d in top:
        label = DIMS[d] if dim_count == len(DIMS) else f"dim {d}"
        us = ", ".join(f"{e['u'][d]:+.1f}" for e in after)
        ss = ", ".join(f"{e['cusum'][d]:.1f}" for e in after)
        lines.append(f"  {label:>9}: u = {us}; CUSUM {ss}")
    return lines


def main(argv: list[str]) -> None:
    args = list(argv)
    evidence, episodes = EVIDENCE, 6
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
    runs = read_runs(evidence)
    unknown = [a for a in args if a not in runs]
    if unknown:
        raise SystemExit(f"{evidence}: no run named {', '.join(unknown)}")
    print(f"# python benchmarks/evidence_dims.py {' '.join(argv)}".rstrip())
    print(f"# evidence: {evidence}; the first {episodes} scored episodes after each change")
    for name in args or sorted(runs):
        for line in report(name, runs[name], episodes):
            print(line)


if __name__ == "__main__":
    main(sys.argv[1:])
