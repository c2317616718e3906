"""Fig. 7 paired: the combined agent (oracle) minus SAC on the same gravity and seed.

    python benchmarks/fig7_paired.py [--data docs/results/data/fig7.csv]

Reads Fig. 7's committed evaluation rows (``fastslow plot --save-data`` format). Per
gravity it prints, for each agent over the seeds it has, the IQM and 95 % bootstrap
interval (``fastslow.experiments.stats.aggregate``) of the first evaluation after the
change and of the window's mean (every evaluation after the change), then the paired gap
combined minus SAC over the seeds both have; then the paired gaps over the lower
gravities (4.81, 6.81: the paper's C3b) and the higher ones (12.81, 14.81: C3a), one gap
per seed (the mean of its gaps at the group's gravities, so that a seed counts once),
over seed subsets: all seeds, the paper's batches 0-2 and 3-5 and the later 6-7 and 8-9, and the
seeds whose pretrained SAC runs against those whose does not (its pretraining's last
evaluation above ``RUNS_ABOVE`` = 700 or not, read from ``--pretrain``,
``docs/results/data/pretrain_kept.csv``). Each line names the seeds it pairs (a seed counts
only where both agents have every gravity of the group). Runs are those of Fig. 7's
recipes (``run`` starting ``fig7_combined_cpu/`` and ``fig7_sac_cpu/``).
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from fig7_detector_gap import print_agent, windows  # benchmarks/, beside this script

from fastslow.experiments.stats import aggregate

GRAVITIES = ("4.81", "6.81", "12.81", "14.81")
GROUPS = {"lower (4.81, 6.81)": ("4.81", "6.81"), "higher (12.81, 14.81)": ("12.81", "14.81")}
BATCHES = {
    "seeds 0-2": (0, 1, 2),
    "seeds 3-5": (3, 4, 5),
    "seeds 6-7": (6, 7),
    "seeds 8-9": (8, 9),
}
#: A pretrained SAC "runs" where its pretraining's last evaluation is above this.
RUNS_ABOVE = 700.0


def pretrained_last(path: Path) -> dict[int, float]:
    """Seed -> the pretraining's last evaluation return (``pretrain_kept.csv`` rows)."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    last: dict[int, tuple[int, float]] = {}
    for r in rows:
        seed, step = int(r["seed"]), int(r["step"])
        if seed not in last or step > last[seed][0]:
            last[seed] = (step, float(r["eval_return"]))
    return {seed: ret for seed, (_, ret) in last.items()}


def subsets(seeds: list[int], last: dict[int, float]) -> dict[str, tuple[int, ...]]:
    """The seed subsets the groups are paired over (empty ones left out)."""
    runs = tuple(s for s in seeds if last.get(s, float("-inf")) > RUNS_ABOVE)
    not_runs = tuple(s for s in seeds if s in last and s not in runs)
    out = {"all seeds": tuple(seeds)}
    out.update({name: tuple(s for s in b if s in seeds) for name, b in BATCHES.items()})
    out["seeds " + ",".join(map(str, runs))] = runs
    out["seeds " + ",".join(map(str, not_runs))] = not_runs
    return {name: s for name, s in out.items() if s}


def fmt(values: list[float]) -> str:
    """IQM [low, high] of values, with their count, mean and how many are above zero."""
    a = aggregate(values)
    above = sum(v > 0 for v in values)
    return (
        f"{a.iqm:.1f} [{a.low:.1f}, {a.high:.1f}] (n={len(values)}, "
        f"mean {statistics.mean(values):.1f}, {above} of {len(values)} > 0)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("docs/results/data/fig7.csv"))
    parser.add_argument(
        "--pretrain", type=Path, default=Path("docs/results/data/pretrain_kept.csv")
    )
    args = parser.parse_args()
    last = pretrained_last(args.pretrain)
    with args.data.open() as f:
        rows = list(csv.DictReader(f))
    combined = windows(rows, "combined", "fig7_combined_cpu/")
    sac = windows(rows, "sac", "fig7_sac_cpu/")
    for g in GRAVITIES:
        print(f"== gravity {g}")
        for name, d in (("combined", combined), ("sac", sac)):
            print_agent(name, d, g, fmt, width=8)
        pairs = sorted(k for k in combined if k in sac and k[0] == g)
        if not pairs:
            continue
        gaps = ", ".join(f"s{k[1]} {combined[k][1] - sac[k][1]:+.1f}" for k in pairs)
        print(f"  paired window gap combined - sac per seed: {gaps}")
        print(f"  paired window gap {fmt([combined[k][1] - sac[k][1] for k in pairs])}")
        print(f"  paired first gap  {fmt([combined[k][0] - sac[k][0] for k in pairs])}")
    print("== paired combined - sac: one gap per seed, its mean over the group's gravities")
    paired_seeds = sorted({s for _, s in combined} & {s for _, s in sac})
    print(
        f"  (pretrained SAC runs, last evaluation > {RUNS_ABOVE:.0f}: "
        + ", ".join(f"s{s} {last[s]:.1f}" for s in paired_seeds if s in last)
        + ")"
    )
    for gname, gs in GROUPS.items():
        for sname, subset in subsets(paired_seeds, last).items():
            seeds = [s for s in subset if all((g, s) in combined and (g, s) in sac for g in gs)]
            if not seeds:
                continue
            window = [statistics.mean(combined[g, s][1] - sac[g, s][1] for g in gs) for s in seeds]
            first = [statistics.mean(combined[g, s][0] - sac[g, s][0] for g in gs) for s in seeds]
            used = ",".join(map(str, seeds))
            print(f"  {gname:22} {sname:14} (seeds {used}) window {fmt(window)}")
            print(f"  {'':22} {'':14} {'':{len(used) + 9}} first  {fmt(first)}")


if __name__ == "__main__":
    main()
