"""How fast can a refit bound make the 50,000-step MBPO run? Amdahl on the measured parts.

    # 1. a code pair: one recipe, one seed, run side by side (one thread each) at the
    #    commit of the speed pair and at today's; write their parts
    python benchmarks/refit_bound.py pair OLD_RUN_DIR NEW_RUN_DIR \
        --out benchmarks/results/refit-bound-pair.csv
    # 2. the bound, from that file and the speed pair's summary rows
    python benchmarks/refit_bound.py report [--pair benchmarks/results/refit-bound-pair.csv] \
        [--refits docs/results/data/refits_50k.csv] [--goal 2.5]

The science issue's item 2 asks the bounded refits to make ``sac_halfcheetah_50k.yaml``
``goal`` times faster than the refits of before, side by side. A refit bound shortens
the model fits only; the SAC updates and everything else (collection, rollouts,
evaluation) stay. So, per seed of the committed speed pair (the ``summary`` rows of
``refits_50k.csv``: wall clock, model-fit and SAC-update seconds of each setting), the
bounded run can be at most ``T_before / (S_new + O_new)`` times faster — its fits at zero
— where ``O = wall - fits - SAC``. The speed pair ran at older code; the ``pair`` step
measures how much faster each part runs at today's code (the first 10,000 steps of the
recipe at both commits, side by side, identical in every metric but time), and the
report applies those factors to both settings' parts before taking the bound.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

PARTS = ("wall", "model_fit", "sac_updates", "other")
PAIR_COLUMNS = ["code", "commit", "steps", *(f"{p}_s" for p in PARTS), "first_fit_s"]


def pair_rows(old: Path, new: Path) -> list[dict[str, object]]:
    """The parts (seconds) of two runs of one recipe at two commits."""
    from fastslow.bench.e2e import PARTS as METRIC_PARTS
    from fastslow.bench.e2e import profile
    from fastslow.experiments import read_metrics

    (fit_key,) = METRIC_PARTS["model_fit"]  # the cumulative model-fit seconds

    rows = []
    for code, run in (("old", old), ("new", new)):
        p = profile(run)
        status = json.loads((run / "run.json").read_text(encoding="utf-8"))
        fit, sac = p["seconds"]["model_fit"], p["seconds"]["sac_updates"]
        rows.append(
            {
                "code": code,
                "commit": status["source"]["commit"],
                "steps": p["steps"],
                "wall_s": p["wall_s"],
                "model_fit_s": fit,
                "sac_updates_s": sac,
                "other_s": p["wall_s"] - fit - sac,
                # the first fit (before any refit): what no refit bound shortens
                "first_fit_s": next(
                    float(m[fit_key]) for m in read_metrics(run) if float(m.get(fit_key, 0.0)) > 0
                ),
            }
        )
    return rows


def factors(pair: list[dict[str, str]]) -> dict[str, float]:
    """How many times faster each part runs at the new code than at the old."""
    by = {r["code"]: r for r in pair}
    if set(by) != {"old", "new"}:
        raise ValueError(f"the pair file needs one 'old' and one 'new' row, got {sorted(by)}")
    if by["old"]["steps"] != by["new"]["steps"]:
        raise ValueError("the pair's runs stopped at different steps")
    return {p: float(by["old"][f"{p}_s"]) / float(by["new"][f"{p}_s"]) for p in PARTS[1:]}


def bound(
    before: dict[str, float], new: dict[str, float], f: dict[str, float], goal: float
) -> tuple[float, float]:
    """``(fastest ratio, fit seconds a goal-times-faster run may spend)`` of one seed.

    ``before`` and ``new``: ``wall``, ``model_fit`` and ``sac_updates`` seconds of the
    two settings; each part is divided by its factor in ``f`` first (1 for none).
    """

    def parts(run: dict[str, float]) -> tuple[float, float, float]:
        other = run["wall"] - run["model_fit"] - run["sac_updates"]
        return (
            run["model_fit"] / f["model_fit"],
            run["sac_updates"] / f["sac_updates"],
            other / f["other"],
        )

    total_before = sum(parts(before))
    _, sac, other = parts(new)
    return total_before / (sac + other), total_before / goal - sac - other


def summaries(path: Path) -> dict[int, dict[str, dict[str, float]]]:
    """``{seed: {setting: parts}}`` from the ``summary`` rows of a refit-runs CSV."""
    out: dict[int, dict[str, dict[str, float]]] = {}
    with path.open(newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            if r["kind"] != "summary":
                continue
            out.setdefault(int(r["seed"]), {})[r["setting"]] = {
                "wall": float(r["wall_clock_s"]),
                "model_fit": float(r["model_fit_s"]),
                "sac_updates": float(r["sac_update_s"]),
            }
    if not out:
        raise ValueError(f"{path}: no summary rows")
    return out


def report(pair_path: Path, refits_path: Path, goal: float) -> str:
    """The per-seed bound, as measured and at today's code."""
    with pair_path.open(newline="", encoding="utf-8") as fh:
        pair = list(csv.DictReader(fh))
    f = factors(pair)
    by = {r["code"]: r for r in pair}
    first = float(by["new"]["first_fit_s"])
    lines = [
        f"code pair: {by['old']['commit'][:7]} -> {by['new']['commit'][:7]}, "
        f"{by['old']['steps']} steps; new code faster by: "
        + ", ".join(f"{p} {f[p]:.3f}x" for p in PARTS[1:]),
        f"goal: the bounded run {goal}x faster than the refits of before; the first fit "
        f"alone (no refit bound shortens it) takes {first:.1f} s at the new code",
        "seed | before: wall (fits, SAC, other) | bounded: wall (fits, SAC, other) | "
        "fastest possible (fits at 0) as measured / at today's code | fit seconds a "
        f"{goal}x run may spend, as measured / at today's code",
    ]
    one = dict.fromkeys(f, 1.0)
    allowed: list[tuple[int, float]] = []
    for seed, runs in sorted(summaries(refits_path).items()):
        if set(runs) != {"new", "today"}:
            raise ValueError(f"{refits_path}: seed {seed} lacks a 'new' or 'today' summary row")
        b, n = runs["today"], runs["new"]
        r0, fit0 = bound(b, n, one, goal)
        r1, fit1 = bound(b, n, f, goal)
        allowed.append((seed, fit1))

        def show(run: dict[str, float]) -> str:
            other = run["wall"] - run["model_fit"] - run["sac_updates"]
            return (
                f"{run['wall']:,.0f} s ({run['model_fit']:,.0f}, {run['sac_updates']:,.0f}, "
                f"{other:,.0f})"
            )

        lines.append(
            f"{seed} | {show(b)} | {show(n)} | {r0:.2f}x / {r1:.2f}x | "
            f"{fit0:,.0f} s / {fit1:,.0f} s"
        )
    reach = [seed for seed, fit in allowed if fit >= first]
    lines.append(
        "seeds where a refit bound could reach the goal at today's code (the fits a "
        f"{goal}x run may spend at least the first fit): "
        + (", ".join(map(str, reach)) if reach else "none")
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("pair", help="write the parts of a code pair's two runs")
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    p.add_argument("--out", type=Path, required=True)
    r = sub.add_parser("report", help="the bound per seed")
    r.add_argument("--pair", type=Path, default=Path("benchmarks/results/refit-bound-pair.csv"))
    r.add_argument("--refits", type=Path, default=Path("docs/results/data/refits_50k.csv"))
    r.add_argument("--goal", type=float, default=2.5)
    args = ap.parse_args(argv)
    try:
        if args.cmd == "pair":
            with args.out.open("w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, PAIR_COLUMNS)
                w.writeheader()
                w.writerows(pair_rows(args.old, args.new))
        else:
            print(report(args.pair, args.refits, args.goal))
    except (OSError, ValueError, KeyError) as e:
        print(f"refit_bound.py: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
