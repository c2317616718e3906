"""The persistence detector beside the bias detector, replayed on the logged evidence.

    python benchmarks/persistence_replay.py [--evidence CSV] [--seeds N ...] \
        [--threshold H ...] [--references N ...] [--rows DETECTOR_CSV] [--warm]

Both detectors decide from each episode's gated mean residual and gated share, which the
``evidence`` watcher logs (``docs/results/data/evidence_cpu.csv``), so both replay
exactly on runs already made (``tests/test_persistence.py`` checks the replay against a
live run). For every run of the table that the detector could have watched from its
first episode (``benchmarks/bias_grid.py``'s groups ``scratch``, ``continued`` and
``continued stationary``: a pretraining from scratch, a run continued from one with its
rows, and the pretraining's stationary continuation; the warm-started groups need each
seed's model and are left out), each detector, at its defaults
(:class:`~fastslow.switching.PersistenceDetector` with ``threshold`` each ``--threshold``,
default 4.1; :class:`~fastslow.switching.BiasDetector`):

``--references N ...`` adds, for each ``N``, both detectors with a reference of ``N``
scored episodes (``bias/N``, ``persistent H/N`` with the first ``--threshold``): which of
the two changes — the rule or the reference length — does what.

- the delay after the change (real steps from the change to the first alarm after it;
  "miss" without one), or "-" for a run without a change;
- its false alarms (alarms before the change, or in the whole run without one) and the
  stationary steps they were raised in (250 per logged episode).

A pretraining that several runs carry is one pretraining: its false alarms are counted
once, from its own run (:func:`carried_steps` finds it among the runs from scratch), and a
continued run's line counts only the alarms and steps it adds before its change.
``--seeds`` keeps the runs of those seeds (e.g. the held-out seeds 12-14 of
``benchmarks/results/persistence-prediction.txt``).

``--warm`` also replays both warm-started (``bias_grid.py``'s groups ``warm`` and ``warm
stationary``: the runs from a kept pretraining in ``docs/results/pretrained``, the
detectors calibrated on its held-out past as :mod:`fastslow.switching.warm` does, the run's
rows after its start fed; this loads each seed's kept pretraining: minutes).

``--rows DETECTOR_CSV`` (e.g. ``docs/results/data/detector.csv``) also appends the first
``--threshold``'s persistence detector as rows of the detector table, one per run whose
live bias watcher has a row there: the bias row's steps and commit, the replayed delay
(empty: missed) and false alarms, ``stationary_steps`` as the bias row counts them, the
run's name with " (replay)", ``calibration`` ``scratch`` (a run from scratch),
``continued`` (it carries its pretraining's rows) or ``own_episodes`` (neither). A run
that already has such a row is left as it is.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path
from typing import Any

from bias_grid import _feed, _Warm, groups, read_runs

from fastslow.switching import BiasDetector, PersistenceDetector
from fastslow.switching.bias import BiasDetector as _Base

EPISODE = 250
WITHIN = 500


def replay(det: _Base, rows: list[dict], change: int | None, carried: int) -> tuple[str, int, int]:
    """(delay, false alarms, stationary steps) of ``det`` fed ``rows``.

    ``carried``: the step up to which the rows are a pretraining counted elsewhere (its
    alarms and steps are left out of this run's false alarms).
    """
    alarms = _feed(det, rows)
    end = change if change is not None else max(int(r["step"]) for r in rows)
    false = [a for a in alarms if carried < a <= end]
    steps = EPISODE * sum(1 for r in rows if carried < int(r["step"]) <= end)
    if change is None:
        return "-", len(false), steps
    after = [a - change for a in alarms if a > change]
    return (str(after[0]) if after else "miss"), len(false), steps


def spec(name: str) -> tuple[type[_Base], dict[str, Any]]:
    """A detector column's class and settings: ``bias``, ``bias/N`` (a reference of ``N``
    episodes), ``persistent H`` (threshold ``H``), ``persistent H/N``.

    Examples:
        >>> spec("bias/30")
        (<class 'fastslow.switching.bias.BiasDetector'>, {'calibration_episodes': 30})
    """
    kind, _, rest = name.partition(" ")
    setting, _, reference = (rest if kind == "persistent" else name).partition("/")
    kwargs: dict[str, Any] = {} if not reference else {"calibration_episodes": int(reference)}
    if kind == "persistent":
        return PersistenceDetector, {"threshold": float(setting), **kwargs}
    return BiasDetector, kwargs


def carried_steps(rows: list[dict], pretrainings: list[list[dict]]) -> int:
    """The last step of the longest pretraining whose rows begin ``rows`` (0: none).

    A pretraining (a run from scratch) begins a continued run's rows when every one of its
    episodes is there, at the same step, with the same evidence.
    """
    own = {(r["seed"], r["step"], r["rg0"]) for r in rows}
    best = 0
    for pre in pretrainings:
        if all((r["seed"], r["step"], r["rg0"]) in own for r in pre):
            best = max(best, int(pre[-1]["step"]))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evidence", type=Path, default=Path("docs/results/data/evidence_cpu.csv"))
    ap.add_argument("--seeds", type=int, nargs="*", default=None)
    ap.add_argument("--threshold", type=float, nargs="*", default=[4.1])
    ap.add_argument("--references", type=int, nargs="*", default=[])
    ap.add_argument("--rows", type=Path, default=None)
    ap.add_argument("--warm", action="store_true")
    args = ap.parse_args()
    table = _Table(args.rows) if args.rows is not None else None
    runs = read_runs(args.evidence)
    if args.seeds is not None:
        runs = {k: v for k, v in runs.items() if int(v[0]["seed"]) in args.seeds}
    by_group = groups(runs)
    names = ["bias", *(f"persistent {h:g}" for h in args.threshold)]
    for n in args.references:  # each reference length for both rules
        names += [f"bias/{n}", f"persistent {args.threshold[0]:g}/{n}"]

    def make(name: str) -> _Base:
        cls, kwargs = spec(name)
        return cls(**kwargs)

    pretrainings = [rows for _, rows in by_group["scratch"].values()]
    print(f"# {args.evidence}; seeds {args.seeds or 'all'}; detectors: {', '.join(names)}")
    print("# run | per detector: delay after the change (or -), false alarms / stationary steps")
    totals = {n: dict.fromkeys(("false", "steps", "runs_alarmed"), 0) for n in names}
    # (detector, the change's step) -> [gravity changes, flagged within 500 steps]
    flagged: dict[tuple[str, int], list[int]] = defaultdict(lambda: [0, 0])
    for group in ("scratch", "continued stationary", "continued"):
        for name, (change, rows) in sorted(by_group[group].items()):
            # a continued run carries its pretraining's rows: those are the pretraining's own
            carried = 0 if group == "scratch" else carried_steps(rows, pretrainings)
            if group == "scratch" and any(
                carried_steps(other, [rows]) for other in pretrainings if other is not rows
            ):  # another run from scratch holds all of this one (the same seed's first
                # steps, run again for longer): its episodes are counted there
                carried = int(rows[-1]["step"])
            cells = []
            for n in names:
                delay, false, steps = replay(make(n), rows, change, carried)
                t = totals[n]
                t["false"] += false
                t["steps"] += steps
                t["runs_alarmed"] += bool(false)
                if change is not None and rows[0]["shift"].startswith("gravity"):
                    f = flagged[(n, change)]
                    f[0] += 1
                    f[1] += delay != "miss" and int(delay) <= WITHIN
                cells.append(f"{delay:>5s} {false}/{steps}")
                if table is not None and n == names[1]:
                    kind = "scratch" if group == "scratch" else "continued"
                    table.add(
                        name,
                        rows[0],
                        delay,
                        false,
                        kind if carried or kind == "scratch" else "own_episodes",
                    )
            print(f"{name:44s} | " + " | ".join(cells))
    print("\nsummary: gravity changes flagged within 500 steps; false alarms in stationary steps")
    for n in names:
        t = totals[n]
        within = ", ".join(
            f"{k[1]:,}: {v[1]} of {v[0]}" for k, v in sorted(flagged.items()) if k[0] == n
        )
        print(
            f"  {n:16s} gravity within {WITHIN} (by the change's step) {within or '-'}; "
            f"false alarms {t['false']} in {t['steps']:,} steps ({t['runs_alarmed']} runs with one)"
        )
    if args.warm:
        _warm(by_group, names)
    if table is not None:
        print(f"\n{table.write()} rows appended to {args.rows}")


def _warm(by_group: dict, names: list[str]) -> None:
    """The warm-started replays (``--warm``): per run, each detector's delay or alarms."""
    warm = _Warm()
    print("\nwarm-started on the kept pretraining's held-out past (delay | false alarms):")
    tally = {n: [0, 0, 0] for n in names}  # gravity changes, within 500, false alarms
    steps = 0  # stationary steps fed: the warm stationary runs' and the runs' before a change
    for group in ("warm stationary", "warm"):
        for name, (change, rows) in sorted(by_group[group].items()):
            seed, cells = int(rows[0]["seed"]), []
            steps += EPISODE * sum(1 for r in rows if change is None or int(r["step"]) <= change)
            for n in names:
                det = warm.detector(seed, spec(n)[1], spec(n)[0])
                alarms = _feed(det, rows)
                before = [a for a in alarms if change is None or a <= change]
                after = [a - change for a in alarms if change is not None and a > change]
                delay = "-" if change is None else (str(after[0]) if after else "miss")
                tally[n][2] += len(before)
                if change is not None and rows[0]["shift"].startswith("gravity"):
                    tally[n][0] += 1
                    tally[n][1] += bool(after) and after[0] <= WITHIN
                cells.append(f"{delay:>5s} {len(before)}")
            print(f"{name:44s} | " + " | ".join(cells))
    for n, (g, w, f) in tally.items():
        print(f"  {n:16s} gravity within {WITHIN}: {w} of {g}; false alarms {f} in {steps:,} steps")


class _Table:
    """The detector table's rows, and the persistence rows to append (``--rows``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            self.fields = list(reader.fieldnames or [])
            self.rows = list(reader)
        self.new: list[dict[str, str]] = []

    def add(self, run: str, first: dict, delay: str, false: int, calibration: str) -> None:
        key = (first["shift"], first["seed"])
        bias = [r for r in self.rows if r["detector"] == "bias" and r["run"] == run]
        done = any(
            r["detector"] == "persistent" and r["run"] == f"{run} (replay)" for r in self.rows
        )
        if len(bias) != 1 or done or (bias[0]["shift"], bias[0]["seed"]) != key:
            return
        row = {**bias[0], "detector": "persistent", "run": f"{run} (replay)"}
        row.update(
            delay_steps="" if delay in ("miss", "-") else delay,
            false_alarms=str(false),
            calibration=calibration,
            warm_transitions="",
        )
        self.new.append(row)

    def write(self) -> int:
        with self.path.open("a", newline="", encoding="utf-8") as f:
            csv.DictWriter(f, self.fields).writerows(self.new)
        return len(self.new)


if __name__ == "__main__":
    main()
