"""Assemble a figure's data CSV from rows of others (``fastslow plot --save-data`` format).

    python benchmarks/figure_rows.py --figure fig5_kept --out docs/results/data/fig5_kept.csv \
        docs/results/data/pretrain_kept.csv:sac:0-9 docs/results/data/fig5.csv:planner:0-2 \
        /tmp/planner.csv:planner:3-9

Each source is ``PATH:AGENT:SEEDS`` (``SEEDS`` as ``0-9``, ``1,2`` or both, ``3-5,8``):
the rows of ``PATH`` whose ``agent`` is ``AGENT`` and whose seed is one of ``SEEDS``,
every column kept as it is (each row's ``run``, ``commit`` and ``wall_clock_s`` say
where it was measured) except ``figure``, set to ``--figure``. A source that lacks a
seed it names, a seed and agent given by two sources, or a source whose rows for one
seed and agent (and gravity, where the rows have a ``gravity`` column: Figs. 6 and 7 run
one run per gravity) come from several runs (its ``run`` column), is an error: each run
comes from exactly one place. The columns are the union of the sources', in the order
first seen; the rows are sorted by agent, gravity, seed and step.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def seeds(spec: str) -> list[int]:
    """``"0-2,5"`` -> ``[0, 1, 2, 5]``."""
    out: list[int] = []
    for part in spec.split(","):
        low, _, high = part.partition("-")
        out += range(int(low), int(high or low) + 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sources", nargs="+", metavar="PATH:AGENT:SEEDS")
    ap.add_argument("--figure", required=True)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    columns: list[str] = []
    rows: list[dict[str, str]] = []
    taken: dict[tuple[str, int], str] = {}
    for source in args.sources:
        path, agent, spec = source.rsplit(":", 2)
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            columns += [c for c in reader.fieldnames or [] if c not in columns]
            found = [r for r in reader if r["agent"] == agent]
        for seed in seeds(spec):
            if (agent, seed) in taken:
                raise SystemExit(f"{source}: {agent} seed {seed} already from {taken[agent, seed]}")
            mine = [r for r in found if int(r["seed"]) == seed]
            if not mine:
                raise SystemExit(f"{path}: no {agent!r} rows for seed {seed}")
            for gravity in sorted({r.get("gravity", "") for r in mine}):
                runs = sorted({r.get("run", "") for r in mine if r.get("gravity", "") == gravity})
                if len(runs) > 1:
                    at = f" at gravity {gravity}" if gravity else ""
                    raise SystemExit(
                        f"{path}: {agent!r} seed {seed}{at} has rows of several runs {runs}"
                    )
            taken[agent, seed] = path
            rows += [{**r, "figure": args.figure} for r in mine]
    rows.sort(
        key=lambda r: (
            r["agent"],
            float(r.get("gravity") or 0),
            int(r["seed"]),
            int(r["step"] or 0),
        )
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {args.out}: {len(rows)} rows, {len(taken)} runs")


if __name__ == "__main__":
    main()
