"""Fig. 8 paired: the model's error on random actions minus its error on SAC's, per seed.

    python benchmarks/fig8_paired.py [--data docs/results/data/fig8_kept.csv] [--seeds 0 1 2]

Reads Fig. 8's committed probe rows (``fastslow plot --figure 8 --save-data`` format: one
row per seed and action source, ``rmse_<dim>`` and ``bias_<dim>`` columns). Per seed it
prints each source's RMSE (the mean, over the 17 state dimensions and the reward, of
each one's one-step RMSE, as ``fastslow plot``'s table) and mean absolute bias (the same
18 columns); then, over the seeds, each source's
IQM with its 95 % bootstrap interval (``fastslow.experiments.stats.aggregate``) and the
paired gap random − SAC (one gap per seed). The paper's C4 says the gap is positive:
random actions give the larger error and the larger bias.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from fastslow.experiments.stats import aggregate

SOURCES = ("sac_actions", "random_actions")


def per_seed(path: Path) -> dict[int, dict[str, dict[str, float]]]:
    """Seed -> source -> ``{"rmse": ..., "abs_bias": ...}`` from a Fig. 8 CSV."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    out: dict[int, dict[str, dict[str, float]]] = {}
    for r in rows:
        if r["agent"] not in SOURCES:
            raise ValueError(f"{path}: agent {r['agent']!r}, expected one of {SOURCES}")
        rmse = [float(v) for k, v in r.items() if k.startswith("rmse_")]
        bias = [abs(float(v)) for k, v in r.items() if k.startswith("bias_")]
        out.setdefault(int(r["seed"]), {})[r["agent"]] = {
            "rmse": statistics.fmean(rmse),
            "abs_bias": statistics.fmean(bias),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("docs/results/data/fig8_kept.csv"))
    parser.add_argument("--seeds", type=int, nargs="*", help="only these seeds (default: all)")
    args = parser.parse_args()
    data = per_seed(args.data)
    unknown = sorted(set(args.seeds or ()) - set(data))
    if unknown:
        raise SystemExit(f"{args.data}: no rows for seeds {unknown}; it has {sorted(data)}")
    seeds = sorted(s for s in data if args.seeds is None or s in args.seeds)
    missing = [s for s in seeds if set(data[s]) != set(SOURCES)]
    if missing:
        raise SystemExit(f"{args.data}: seeds {missing} lack one of {SOURCES}")
    print(f"# {args.data}, seeds {seeds}")
    for stat in ("rmse", "abs_bias"):
        print(f"\n{stat}: per seed, SAC's actions / random actions (random - SAC)")
        for s in seeds:
            sac, rnd = data[s]["sac_actions"][stat], data[s]["random_actions"][stat]
            print(f"  seed {s:>2}: {sac:.3f} / {rnd:.3f} ({rnd - sac:+.3f})")
        for source in SOURCES:
            a = aggregate([data[s][source][stat] for s in seeds])
            print(f"  {source}: IQM {a.cell(3)}")
        gaps = [data[s]["random_actions"][stat] - data[s]["sac_actions"][stat] for s in seeds]
        a = aggregate(gaps)
        above = sum(g > 0 for g in gaps)
        print(f"  paired gap random - SAC: IQM {a.cell(3)}; {above} of {len(gaps)} above zero")


if __name__ == "__main__":
    main()
