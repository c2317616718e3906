"""Fig. 7 with the combined agent on its own detector against the oracle and SAC, from the data.

    python benchmarks/fig7_detector_gap.py [--own docs/results/data/fig7_bias_detector.csv] \
        [--ref docs/results/data/fig7.csv] [--own-prefix fig7_combined_bias_d2c9/] \
        [--other CSV --other-prefix PREFIX --other-switches CSV]

Reads the committed evaluation rows (``fastslow plot --save-data`` format) of the combined
agent acting on a learned detector (``--own``, runs whose name starts with
``--own-prefix``) and of Fig. 7's oracle combined agent and SAC (``--ref``). Per gravity it
prints, over the seeds each has, the IQM and 95 % bootstrap interval
(``fastslow.experiments.stats.aggregate``) of the first evaluation after the change and
of the window's mean (every evaluation after the change), and the paired gap own minus
oracle (same gravity and seed); then the paired gaps over every gravity, over seed
subsets, summed by detection delay (``--switches``, from ``benchmarks/switch_times.py``)
and against SAC (on the seeds SAC has). With ``--other`` (another detector's runs of the
same protocol, e.g. the bias detector's), also the paired gap own minus other, split by
whether the two alarms came at the same step: runs that alarm at the same step on the same
kernels are the same run from the change to the end (the detector decides nothing else),
so their values should be equal: the report counts those that are and lists any that
are not. ``docs/results.md`` (Fig. 7, detectors)
quotes this output; the report is ``benchmarks/results/fig7-detector-gap.txt``.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

from fastslow.experiments.stats import aggregate

GRAVITIES = ("4.81", "6.81", "12.81", "14.81")
Key = tuple[str, int]


def windows(rows: list[dict[str, str]], agent: str, prefix: str) -> dict[Key, tuple[float, float]]:
    """(gravity, seed) -> (first evaluation after the change, mean over the window)."""
    runs: dict[Key, list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        if r["agent"] == agent and r["run"].startswith(prefix):
            runs[(f"{float(r['gravity']):.2f}", int(r["seed"]))].append(r)
    out = {}
    for key, rr in runs.items():
        if len(names := {r["run"] for r in rr}) > 1:
            raise SystemExit(f"{agent} at {key}: more than one run: {sorted(names)}")
        change = int(rr[0]["change_step"])
        after = [
            float(r["eval_return"])
            for r in sorted(rr, key=lambda r: int(r["step"]))
            if int(r["step"]) > change
        ]
        out[key] = (after[0], statistics.mean(after))
    return out


def fmt(values: list[float]) -> str:
    """IQM [low, high] of values, with their count and mean."""
    a = aggregate(values)
    mean = statistics.mean(values)
    return f"{a.iqm:.1f} [{a.low:.1f}, {a.high:.1f}] (n={len(values)}, mean {mean:.1f})"


def print_agent(
    name: str,
    d: dict[Key, tuple[float, float]],
    g: str,
    fmt: Callable[[list[float]], str] = fmt,
    width: int = 12,
) -> None:
    """One agent's first and window values at gravity ``g``: per seed, then their IQM."""
    seeds = sorted(s for gg, s in d if gg == g)
    if not seeds:
        return
    per_seed = ", ".join(f"s{s} {d[(g, s)][0]:.1f}/{d[(g, s)][1]:.1f}" for s in seeds)
    print(f"  {name:{width}} first/window per seed: {per_seed}")
    print(f"  {'':{width}} first  {fmt([d[(g, s)][0] for s in seeds])}")
    print(f"  {'':{width}} window {fmt([d[(g, s)][1] for s in seeds])}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--own", type=Path, default=Path("docs/results/data/fig7_bias_detector.csv")
    )
    parser.add_argument("--ref", type=Path, default=Path("docs/results/data/fig7.csv"))
    parser.add_argument("--own-prefix", default="fig7_combined_bias_d2c9/")
    parser.add_argument(
        "--switches", type=Path, default=Path("docs/results/data/fig7_bias_switches.csv")
    )
    parser.add_argument("--other", type=Path, help="another detector's rows, to pair with")
    parser.add_argument("--other-prefix", default="fig7_combined_bias_d2c9/")
    parser.add_argument(
        "--other-switches", type=Path, default=Path("docs/results/data/fig7_bias_switches.csv")
    )
    args = parser.parse_args()
    with args.own.open() as f:
        own_rows = list(csv.DictReader(f))
    with args.ref.open() as f:
        ref_rows = list(csv.DictReader(f))
    own = windows(own_rows, "combined", args.own_prefix)
    oracle = windows(ref_rows, "combined", "fig7_combined_cpu/")
    sac = windows(ref_rows, "sac", "fig7_sac_cpu/")
    delay = _delays(args.switches, args.own_prefix)
    for g in GRAVITIES:
        print(f"== gravity {g}")
        for name, d in (("own detector", own), ("oracle", oracle), ("sac", sac)):
            print_agent(name, d, g)
        paired = sorted(k for k in own if k in oracle and k[0] == g)
        gaps = [own[k][1] - oracle[k][1] for k in paired]
        print(f"  paired window gap own - oracle {fmt(gaps)}, summed {sum(gaps):.1f}")
    pairs = sorted(k for k in own if k in oracle)
    subsets = {
        "all": pairs,
        "seeds 0-2": [k for k in pairs if k[1] < 3],
        "seeds 3-5": [k for k in pairs if k[1] >= 3],
        "without seed 4": [k for k in pairs if k[1] != 4],
        # the seeds whose pretrained SAC runs (docs/results/pretrained/*.json) and the others
        "seeds 0,1,3,5": [k for k in pairs if k[1] in (0, 1, 3, 5)],
        "seeds 2,4": [k for k in pairs if k[1] in (2, 4)],
    }
    print("== paired over gravities, own detector minus oracle")
    for name, keys in subsets.items():
        if keys:
            print(f"  {name:15} window {fmt([own[k][1] - oracle[k][1] for k in keys])}")
            print(f"  {'':15} first  {fmt([own[k][0] - oracle[k][0] for k in keys])}")
    print("== summed window gap own detector minus oracle, by detection delay")
    print(f"  all {sum(own[k][1] - oracle[k][1] for k in pairs):.1f}")
    if delay:
        for name, test in (
            ("flagged at 500", lambda d: d == "500"),
            ("later or missed", lambda d: d != "500"),
        ):
            keys = [k for k in pairs if k in delay and test(delay[k])]
            total = sum(own[k][1] - oracle[k][1] for k in keys)
            print(f"  {name:15} {total:.1f} over {len(keys)} runs")
    with_sac = [k for k in pairs if k in sac]
    print("== paired, own detector minus SAC (the seeds SAC has)")
    print(f"  window {fmt([own[k][1] - sac[k][1] for k in with_sac])}")
    print(f"  first  {fmt([own[k][0] - sac[k][0] for k in with_sac])}")
    if args.other:
        with args.other.open() as f:
            other = windows(list(csv.DictReader(f)), "combined", args.other_prefix)
        versus(own, other, delay, _delays(args.other_switches, args.other_prefix))
        both = sorted(k for k in own if k in other and k in oracle)
        print("== the same pairs, each detector minus oracle")
        print(f"  own detector    window {fmt([own[k][1] - oracle[k][1] for k in both])}")
        print(f"  other detector  window {fmt([other[k][1] - oracle[k][1] for k in both])}")


def _delays(path: Path, prefix: str) -> dict[Key, str]:
    """(gravity, seed) -> the run's detection delay ('' where missed), from a switches CSV."""
    if not path.exists():
        return {}
    with path.open() as f:
        return {
            (f"{float(r['gravity']):.2f}", int(r["seed"])): r["delay_steps"]
            for r in csv.DictReader(f)
            if r["run"].startswith(prefix)
        }


def versus(
    own: dict[Key, tuple[float, float]],
    other: dict[Key, tuple[float, float]],
    delay: dict[Key, str],
    other_delay: dict[Key, str],
) -> None:
    """Paired gaps own minus other, split by whether the two alarms came at the same step."""
    pairs = sorted(k for k in own if k in other)
    print("== paired, own detector minus the other detector")
    print(f"  all             window {fmt([own[k][1] - other[k][1] for k in pairs])}")
    print(f"  {'':15} first  {fmt([own[k][0] - other[k][0] for k in pairs])}")
    same = [k for k in pairs if k in delay and k in other_delay and delay[k] == other_delay[k]]
    differ = [k for k in pairs if k not in same]
    equal = sum(own[k] == other[k] for k in same)
    print(f"  same alarm step {len(same)} runs, {equal} with equal first and window values")
    for k in same:
        if own[k] != other[k]:
            print(f"  {k[0]:>5} s{k[1]}: same alarm step, values {own[k]} against {other[k]}")

    def shown(d: dict[Key, str], k: Key) -> str:
        return "unknown" if k not in d else d[k] or "missed"

    for k in differ:
        gap = own[k][1] - other[k][1]
        print(
            f"  {k[0]:>5} s{k[1]}: delay {shown(delay, k)} against {shown(other_delay, k)}, "
            f"window {own[k][1]:.1f} against {other[k][1]:.1f} ({gap:+.1f})"
        )
    if differ:
        gaps = [own[k][1] - other[k][1] for k in differ]
        print(f"  different alarm step: window {fmt(gaps)}, summed {sum(gaps):.1f}")


if __name__ == "__main__":
    main()
