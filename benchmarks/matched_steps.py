"""IQM [95 % CI] over seeds at matched steps, per agent, from a figure's data CSV.

    python benchmarks/matched_steps.py docs/results/data/sample_efficiency_cpu.csv \
        --steps 7500 15000 20000 25000 30000 --reach 400 800

Reads the rows ``fastslow plot --save-data`` writes (``agent,seed,step,eval_return``),
prints a markdown table with one row per agent: the interquartile mean of the seeds'
evaluation returns at each step with its 95 % bootstrap interval
(:func:`fastslow.experiments.stats.aggregate`) and the per-seed values; with
``--reach``, the first evaluated step at which each seed reaches each return.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict

from fastslow.experiments.stats import aggregate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv")
    ap.add_argument("--steps", type=int, nargs="+", required=True)
    ap.add_argument("--reach", type=float, nargs="*", default=[])
    args = ap.parse_args()
    curves: dict[str, dict[int, dict[int, float]]] = defaultdict(lambda: defaultdict(dict))
    with open(args.csv) as fh:
        for r in csv.DictReader(fh):
            curves[r["agent"]][int(r["seed"])][int(r["step"])] = float(r["eval_return"])
    print("| agent | seeds | " + " | ".join(f"{s:,}" for s in args.steps) + " |")
    print("| --- | --- |" + " --- |" * len(args.steps))
    for agent, seeds in sorted(curves.items()):
        cells = []
        for step in args.steps:
            vals = [c[step] for _, c in sorted(seeds.items()) if step in c]
            if not vals:
                cells.append("—")
                continue
            a = aggregate(vals)
            per = ", ".join(f"{v:.0f}" for v in vals)
            cells.append(f"{a.iqm:.1f} [{a.low:.1f}, {a.high:.1f}] ({per})")
        print(f"| {agent} | {len(seeds)} | " + " | ".join(cells) + " |")
    for target in args.reach:
        for agent, seeds in sorted(curves.items()):
            first = [next((s for s in sorted(c) if c[s] >= target), None) for c in seeds.values()]
            text = ", ".join("never" if s is None else f"{s:,}" for s in first)
            print(f"{agent}: first evaluation >= {target:g} per seed: {text}")


if __name__ == "__main__":
    main()
