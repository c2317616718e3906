"""Which seeds meet the learned-detector issue's goal, per seed and per configuration.

    python benchmarks/goal_scoreboard.py [--data docs/results/data/detector.csv] \
        [--detector rescored:21-38,2,4 persistent:12-38]

The goal (item 2 of the learned-detector issue): every gravity change of ±3 m/s² or more
(``gravity=4.81, 6.81, 12.81, 14.81``) flagged within 500 real steps, and no false alarm
over at least 30,000 stationary steps of a learning agent, in every seed. This script
reads the rows of ``detector.csv`` for each detector named (live, or replayed where the
pretraining's row is a replay; below): per seed, the
false alarms of its stationary pretraining (the row with ``shift`` = ``none``), the delay
at each gravity change of the Fig. 7 SAC runs from that pretraining, body mass ×1.5 and
friction ×0.5 where they ran, and whether the seed meets the goal. A seed with a
pretraining of fewer than 30,000 stationary steps, or missing a gravity, is "incomplete",
not a pass; a pretraining with no change runs (a check re-run) is "pretraining only"
where it raised no false alarm ("FAIL" where it did), and counts as neither. A seed with
no pretraining row of the detector says so.

The rows are grouped by the batch they ran in, named by the pretraining's run root (the
``run`` column before ``/``), with the configuration each batch ran (``BATCHES``, from the
entries of ``benchmarks/results/rescored-prediction.txt`` written before each ran). Only
``rescored`` changed configuration between batches; the other detectors watched at their
defaults in every batch, so for them the groups are named by the run root alone. A
pretraining whose run root is not in ``BATCHES`` is reported under its root with "(not
listed)". A pretraining's row and its Fig. 7 rows are both live or both replayed on the
logged evidence (``detector_table.py``'s rows whose ``run`` ends in ``(replay)``): for
``persistent`` on seeds 12–17, whose pretrainings ran without it, the replay from scratch
and continued; their live warm-started Fig. 7 rows have no pretraining row and are not
shown.

Report: ``benchmarks/results/goal-scoreboard.txt`` (the defaults: the re-scored
detector on its held-out seeds, then the persistence detector on its own).
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

from figure_rows import seeds as seed_list

GRAVITIES = ("4.81", "6.81", "12.81", "14.81")
WITHIN = 500
STATIONARY = 30_000

#: pretraining run root (and, where one root held two versions, the commit's first 7
#: hex digits) -> the re-scored detector's configuration in that batch.
BATCHES: dict[tuple[str, str | None], str] = {
    ("fig5_sac_cpu", "378d6cb"): "first version: fixed threshold 4, 20-episode reference",
    ("fig5_sac_cpu", None): "adaptive threshold from 4, 30-episode reference (default)",
    ("fig5_sac_rerun", None): "adaptive threshold (default); chosen-on seeds re-run live",
    ("fig5_sac_gate", None): "default + support gate (support_quantile=0.99)",
    ("fig5_sac_gate2", None): "default + support gate (support_quantile=0.99)",
    ("fig5_sac_match", None): "default + support gate + matched residuals (k = 10)",
    ("fig5_sac_match31", None): "check: seed 31's pretraining re-run, gate + matched",
    ("fig5_sac_dense", None): "check: seed 27's pretraining re-run, gate + matched (its s31 repeats"
    " fig5_sac_match31/s31; not in the data)",
    ("fig5_sac_steady", None): "gate + matched + steady support (5 episodes, share 0.05)",
}


def batch_of(run: str, commit: str) -> tuple[str, str]:
    """A pretraining's ``(run root, configuration)`` from its ``run`` and ``commit``."""
    root = run.split("/")[0]
    label = BATCHES.get((root, commit[:7])) or BATCHES.get((root, None))
    return root, label or f"{root} (not listed)"


def delay(row: dict[str, str] | None) -> str:
    """A row's delay as shown: the steps, ``miss``, or ``-`` where it did not run."""
    if row is None:
        return "-"
    return row["delay_steps"] or "miss"


def family(run: str) -> tuple[str, str]:
    """A run's ``(batch suffix, kind)``: ``fig7_sac_mass_gate/s29`` -> ``("gate", "mass")``.

    A batch's pretrainings are ``fig5_sac_<suffix>/s<seed>``, its gravity runs
    ``fig7_sac_<suffix>/gravity=<g>-s<seed>``, its body mass and friction runs
    ``fig7_sac_mass_<suffix>/`` and ``fig7_sac_friction_<suffix>/`` (the first batch,
    suffix ``cpu``: ``fig7_sac_mass/``, ``fig7_sac_friction/``).
    """
    root = run.split("/")[0]
    for prefix, kind in (("fig5_sac_", "pretraining"), ("fig7_sac_mass", "mass"),
                         ("fig7_sac_friction", "friction"), ("fig7_sac_", "gravity")):  # fmt: skip
        if root.startswith(prefix):
            suffix = root.removeprefix(prefix).removeprefix("_")
            return suffix or "cpu", kind
    return "", "other"


def scoreboard(rows: list[dict[str, str]], detector: str, seeds: list[int]) -> list[str]:
    """The report's lines for one detector (the module docstring)."""
    runs: dict[tuple[int, str, bool], dict[str, dict[str, str]]] = defaultdict(dict)
    for r in rows:
        if r["detector"] != detector or not r["seed"].isdigit() or int(r["seed"]) not in seeds:
            continue
        suffix, kind = family(r["run"])
        # a pretraining is the stationary run of its batch; runs joined with " + " (a
        # pretraining and a change run replayed as one) belong to no batch here
        joined = " + " in r["run"]
        if kind == "other" or joined or (kind == "pretraining") != (r["shift"] == "none"):
            continue
        key = (int(r["seed"]), suffix, r["run"].endswith(" (replay)"))
        if r["shift"] in runs[key]:
            raise ValueError(f"{r['run']}: a second {detector} row for {key} and {r['shift']}")
        runs[key][r["shift"]] = r
    lines = [
        f"detector {detector}: rows of detector.csv ((replay): replayed on the logged "
        f"evidence, else live); delays in real steps after the change (miss: not flagged "
        f"in the run); goal: no false alarm in >= {STATIONARY:,} stationary steps and all "
        f"four gravity changes within {WITHIN}",
        "seed | pretraining run, commit | false alarms / stationary steps | "
        "g=4.81 6.81 12.81 14.81 | Fig. 7 calibration | body mass, friction | goal",
    ]
    groups: dict[str, list[tuple[int, str]]] = defaultdict(list)
    for seed in seeds:
        mine = [(k, v) for k, v in runs.items() if k[0] == seed and "none" in v]
        if not mine:
            lines.append(f"{seed:>4} | no pretraining row of {detector}")
        for _, shifts in sorted(mine, key=lambda kv: kv[0][1:]):
            pre = shifts["none"]
            root, label = batch_of(pre["run"], pre["commit"])
            if detector != "rescored":
                label = f"pretrainings under {root}/, {detector} at its defaults"
            grav = [shifts.get(f"gravity={g}") for g in GRAVITIES]
            fa, steps = int(pre["false_alarms"]), int(pre["stationary_steps"])
            if steps >= STATIONARY and all(g is None for g in grav):
                verdict = "pretraining only" if fa == 0 else "FAIL"
            elif steps < STATIONARY or any(g is None for g in grav):
                verdict = "incomplete"
            else:
                fast = all(g["delay_steps"] and int(g["delay_steps"]) <= WITHIN
                           for g in grav if g)  # fmt: skip
                verdict = "pass" if fa == 0 and fast else "FAIL"
            calib = sorted({g["calibration"] for g in grav if g}) or ["-"]
            mass, friction = shifts.get("body_mass=1.5"), shifts.get("friction=0.5")
            lines.append(
                f"{seed:>4} | {pre['run']}, {pre['commit'][:7]} | {fa} / {steps:,} | "
                f"{' '.join(f'{delay(g):>5}' for g in grav)} | {','.join(calib)} | "
                f"{delay(mass)}, {delay(friction)} | {verdict}"
            )
            groups[label].append((seed, verdict))
    lines.append("per configuration (seeds in the order above):")
    for label, entries in groups.items():
        kinds = ("FAIL", "incomplete", "pretraining only")
        named = {v: [str(s) for s, w in entries if w == v] for v in kinds}
        passed = sum(v == "pass" for _, v in entries)
        lines.append(
            f"  {label}: {passed} of {len(entries)} pass"
            + "".join(f"; {v.lower()}: {', '.join(s)}" for v, s in named.items() if s)
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("docs/results/data/detector.csv"))
    ap.add_argument(
        "--detector", nargs="+", default=["rescored:21-38,2,4", "persistent:12-38"],
        help="DETECTOR:SEEDS, e.g. rescored:21-38,2,4 (the re-scored detector's held-out "
        "seeds; 2 and 4 re-run with it live) or persistent:12-38",
    )  # fmt: skip
    args = ap.parse_args()
    with args.data.open(newline="") as f:
        rows = list(csv.DictReader(f))
    print(f"# python benchmarks/goal_scoreboard.py --data {args.data} --detector "
          f"{' '.join(args.detector)}")  # fmt: skip
    for i, spec in enumerate(args.detector):
        name, sep, seeds = spec.partition(":")
        if not sep:
            ap.error(f"--detector {spec!r}: expected DETECTOR:SEEDS, e.g. rescored:21-38")
        print(("\n" if i else "") + "\n".join(scoreboard(rows, name, seed_list(seeds))))


if __name__ == "__main__":
    main()
