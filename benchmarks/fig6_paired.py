"""Fig. 6 paired: the four agents after a gravity change, compared seed by seed (C2a-c).

    python benchmarks/fig6_paired.py [--data docs/results/data/fig6.csv] [--seeds 0 1 2]

Reads Fig. 6's committed evaluation rows (``fastslow plot --save-data`` format). Per
gravity it prints, for each agent over the seeds it has, the first evaluation after the
change and the window's mean (every evaluation after it) per seed and as the IQM with its
95 % bootstrap interval (``fastslow.experiments.stats.aggregate``). Then, for each of the
paper's Fig. 6 claims, the paired gap, one per seed (the mean of its gaps at the
gravities both agents have, so that a seed counts once), over all seeds and over the
seeds whose pretrained SAC runs and those whose does not (the pretraining's last
evaluation above ``fig7_paired.RUNS_ABOVE``, read from ``--pretrain``; a seed without a
pretraining row is in neither):

- C2a, plain CEM on the SAC-trained model minus SAC, first evaluation (the paper: CEM
  starts near zero, below SAC);
- C2b, CEM on a fresh model minus CEM on the SAC-trained model, window (slower still:
  below zero);
- C2c, the SAC-adjusted planner minus plain CEM on the SAC-trained model, first
  evaluation (much higher: above zero), and minus SAC, window (comparable to SAC).

Last, the same gaps at each gravity alone (one per seed, over all seeds and the seeds
whose SAC runs): a description beside the verdicts, as Fig. 7's gaps are split by the
direction of the change.

Runs are those of Fig. 6's recipes (``run`` starting ``fig6_sac_cpu/``,
``fig6_planner_pretrained_cpu/``, ``fig6_planner_fresh_cpu/`` and
``fig6_sac_planner_cpu/``); the fresh-model runs start at the change (step 0).
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from fig7_detector_gap import Key, print_agent, windows  # benchmarks/, beside this script
from fig7_paired import RUNS_ABOVE, fmt, pretrained_last

GRAVITIES = ("6.81", "12.81")
#: agent column -> the run-name prefix of its recipe.
AGENTS = {
    "sac": "fig6_sac_cpu/",
    "planner_sac_model": "fig6_planner_pretrained_cpu/",
    "planner_fresh_model": "fig6_planner_fresh_cpu/",
    "sac_adjusted_planner": "fig6_sac_planner_cpu/",
}
#: claim -> (agent, minus agent, 0 for the first evaluation or 1 for the window mean).
CLAIMS = {
    "C2a  plain CEM - SAC, first": ("planner_sac_model", "sac", 0),
    "C2b  fresh-model CEM - plain CEM, window": ("planner_fresh_model", "planner_sac_model", 1),
    "C2c  SAC-adjusted - plain CEM, first": ("sac_adjusted_planner", "planner_sac_model", 0),
    "C2c  SAC-adjusted - SAC, window": ("sac_adjusted_planner", "sac", 1),
}


def paired(
    a: dict[Key, tuple[float, float]],
    b: dict[Key, tuple[float, float]],
    which: int,
    seeds: list[int],
    gravities: tuple[str, ...] = GRAVITIES,
) -> tuple[list[int], list[float]]:
    """Seeds both agents have at some of ``gravities``, and per seed the mean gap over those."""
    used, gaps = [], []
    for s in seeds:
        gs = [g for g in gravities if (g, s) in a and (g, s) in b]
        if gs:
            used.append(s)
            gaps.append(statistics.mean(a[g, s][which] - b[g, s][which] for g in gs))
    return used, gaps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("docs/results/data/fig6.csv"))
    parser.add_argument(
        "--pretrain", type=Path, default=Path("docs/results/data/pretrain_kept.csv")
    )
    parser.add_argument("--seeds", type=int, nargs="*", help="only these seeds (default: all)")
    args = parser.parse_args()
    last = pretrained_last(args.pretrain)
    with args.data.open() as f:
        rows = [r for r in csv.DictReader(f) if args.seeds is None or int(r["seed"]) in args.seeds]
    agents = {name: windows(rows, name, prefix) for name, prefix in AGENTS.items()}
    seeds = sorted({s for d in agents.values() for _, s in d})
    if not seeds:
        raise SystemExit(f"{args.data}: no Fig. 6 rows for seeds {args.seeds}")
    print(f"# {args.data}, seeds {seeds}")
    for g in GRAVITIES:
        print(f"== gravity {g}")
        for name, d in agents.items():
            print_agent(name, d, g, fmt, width=21)
    runs = [s for s in seeds if last.get(s, float("-inf")) > RUNS_ABOVE]
    print(
        f"== paired, one gap per seed (pretrained SAC runs, last evaluation > {RUNS_ABOVE:.0f}: "
        + ", ".join(f"s{s} {last[s]:.1f}" for s in seeds if s in last)
        + ")"
    )
    subsets = {
        "all seeds": seeds,
        "SAC runs": runs,
        "SAC does not": [s for s in seeds if s in last and s not in runs],
    }
    for claim, (a, b, which) in CLAIMS.items():
        for sname, subset in subsets.items():
            print_gaps(claim, sname, *paired(agents[a], agents[b], which, subset))
    for g in GRAVITIES:
        print(f"== paired at gravity {g} alone")
        for claim, (a, b, which) in CLAIMS.items():
            for sname in ("all seeds", "SAC runs"):
                used, gaps = paired(agents[a], agents[b], which, subsets[sname], (g,))
                print_gaps(claim, sname, used, gaps)


def print_gaps(claim: str, subset: str, used: list[int], gaps: list[float]) -> None:
    """Two lines: the gaps' IQM and interval, then the gap of each seed (none if no seed)."""
    if not used:
        return
    per_seed = ", ".join(f"s{s} {v:+.1f}" for s, v in zip(used, gaps, strict=True))
    print(f"  {claim:42} {subset:12} {fmt(gaps)}")
    print(f"  {'':42} {'':12} per seed: {per_seed}")


if __name__ == "__main__":
    main()
