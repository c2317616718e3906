"""IQM [95 % CI] over seeds at matched steps, per agent, from a figure's data CSV.

    python benchmarks/matched_steps.py docs/results/data/sample_efficiency_cpu.csv \
        --steps 7500 15000 20000 25000 30000 --reach 400 800

Reads the rows ``fastslow plot --save-data`` writes (``agent,seed,step,eval_return``),
prints a markdown table with one row per agent: the interquartile mean of the seeds'
evaluation returns at each step with its 95 % bootstrap interval
(:func:`fastslow.experiments.stats.aggregate`) and the per-seed values; with
``--reach``, the first evaluated step at which each seed reaches each return; with
``--paired A B``, the paired gap A − B at each step over the seeds both agents have
there (one gap per seed, its IQM and interval, and how many gaps are above zero).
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
    ap.add_argument("--paired", nargs=2, metavar=("A", "B"), help="the gap A - B per seed")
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
    if args.paired:
        a_name, b_name = args.paired
        missing = [n for n in args.paired if n not in curves]
        if missing:
            raise SystemExit(f"{args.csv}: no rows for agent(s) {missing}; has {sorted(curves)}")
        print(f"\npaired gap {a_name} - {b_name} per seed:")
        for step in args.steps:
            both = sorted(
                s
                for s in curves[a_name]
                if step in curves[a_name][s] and step in curves[b_name].get(s, {})
            )
            if not both:
                print(f"  {step:,}: no seed has both")
                continue
            gaps = [curves[a_name][s][step] - curves[b_name][s][step] for s in both]
            g = aggregate(gaps)
            per = ", ".join(f"{v:+.1f}" for v in gaps)
            above = sum(v > 0 for v in gaps)
            print(
                f"  {step:,}: {g.iqm:.1f} [{g.low:.1f}, {g.high:.1f}], {above} of {len(gaps)} "
                f"above zero (seeds {', '.join(map(str, both))}: {per})"
            )


if __name__ == "__main__":
    main()
