"""Detection delay and false alarms of watching detectors, from run directories.

    python benchmarks/detector_table.py RUN_OR_SWEEP_DIR... [--out docs/results/data/detector.csv] \
        [--evidence docs/results/data/evidence_cpu.csv]

Each run must have watched with ``switching.watch`` (e.g. ``switching.watch=[mbcd,
learned]`` on model-based SAC runs, some with a shift and some without). Per run and
watching detector, one row:

* ``shift``: the run's first scheduled change, as ``gravity=4.81``, ``body_mass=1.5``
  or ``friction=0.5`` (``none`` for a stationary run);
* ``delay_steps``: real steps from the change to the detector's first alarm after it
  (empty where it never flagged the change within the run);
* ``false_alarms``: alarms before the change (the whole run if there is none);
* ``stationary_steps``: the real steps the detector watched before the change (from the
  run's own first step: a run from ``run.init_from`` counts from its start step);
* ``warm_transitions``: the held-out transitions of the restored ``D_real`` the detector
  calibrated on before the run's first step (``switching.warm_start``; empty where it
  did not: a run from scratch, a detector continued from the pretraining's watcher
  (``calibration`` below), or a run from ``run.init_from`` made before the warm
  start existed, whose detectors calibrated on the run's own first episodes — after a
  change at the start step, on the changed world, so they could not flag it);
* ``calibration``: how the detector came to its first decision — ``scratch`` (a run
  from scratch: its own first episodes), ``warm_start`` (replayed held-out past;
  ``warm_start_uncalibrated`` where the replay left it uncalibrated),
  ``continued`` (the pretraining's watcher of the same kind, continued where it stood:
  ``switching.continue_detectors``) or ``own_episodes`` (a run from ``run.init_from``
  whose detector calibrated on the run's own first episodes; ``fixed_threshold`` for
  MBCD there, which has no calibration: it continues the earlier run's step count).

Only finished runs are read (a run still going, or stopped, is skipped with a note).
``--out`` merges into an existing CSV: rows of the runs read here replace that file's
rows of the same ``run``; its other rows are kept, so data of runs no longer on disk
stays.

``--evidence CSV`` also writes the per-episode evidence of runs that watched with
``evidence`` (one row per scored episode: ``run, seed, shift, change_step, start_step,
step``, the gated mean residual of every dimension ``rg<d>``, ``gated``, ``novelty``,
``surprise``; a run from ``run.init_from`` carries its pretraining's episodes, before
``start_step``), merged into an existing file the same way.

The ``detector`` column is the watch name (``mbcd`` is MBCD's detector, the baseline);
the ``evidence`` recorder, which never alarms, has no row. Each episode logs its first
alarm's step only: an episode that holds the change and a false alarm before it would
hide the detection, so runs should shift at an episode boundary (every recipe here does).
Prints the table grouped by detector and shift.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from pathlib import Path

from fastslow.config import load_config
from fastslow.experiments import read_metrics

COLUMNS = [
    "detector",
    "shift",
    "seed",
    "delay_steps",
    "false_alarms",
    "stationary_steps",
    "change_step",
    "start_step",
    "total_steps",
    "run",
    "commit",
    "warm_transitions",
    "calibration",
]
_SHIFT_NAMES = {"gravity": "gravity", "body_mass_scale": "body_mass", "friction_scale": "friction"}


def _runs(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if (p / "metrics.jsonl").is_file():
            out.append(p)
        elif p.is_dir():
            out += sorted(q for q in p.iterdir() if (q / "metrics.jsonl").is_file())
    done = []
    for run in out:
        path = run / "run.json"
        status = None
        if path.is_file():
            status = json.loads(path.read_text(encoding="utf-8")).get("status")
        if status == "finished":
            done.append(run)
        else:
            print(f"skipped {run}: {status}, not finished")
    return done


def run_rows(run: Path) -> list[dict]:
    """The rows of one run (one per watching detector)."""
    cfg = load_config(run / "config.yaml")
    status = json.loads((run / "run.json").read_text(encoding="utf-8"))
    start = int((status.get("init_from") or {}).get("step", 0))
    rows = [r for r in read_metrics(run) if r.get("step", 0) > start and "agent/mode" in r]
    last = rows[-1]["step"] if rows else start
    shifts = [s for s in cfg.env.shifts if s.at_step >= start]
    change = shifts[0].at_step if shifts else None
    if change is None:
        shift = "none"
    else:
        values = {k: v for k, v in shifts[0].changes().items()}
        shift = ",".join(f"{_SHIFT_NAMES.get(k, k)}={v:g}" for k, v in values.items())
    out = []
    for name in cfg.switching.watch:
        if name == "evidence":  # records, never alarms
            continue
        key = f"watch/{name}/alarm_at"
        # an episode's alarms all lie inside it; one that holds the change counts as
        # before it only if its first alarm does
        before = sum(
            r[f"watch/{name}/alarms"]
            for r in rows
            if change is None or (r["step"] <= change) or (r.get(key, change + 1) <= change)
        )
        after = [r[key] for r in rows if change is not None and r.get(key, 0) > change]
        out.append(
            {
                "detector": name,
                "shift": shift,
                "seed": cfg.run.seed,
                "delay_steps": after[0] - change if after and change is not None else "",
                "false_alarms": before,
                "stationary_steps": (change if change is not None else last) - start,
                "change_step": "" if change is None else change,
                "start_step": start,
                "total_steps": last,
                "run": f"{run.parent.name}/{run.name}",
                "commit": (status.get("source") or {}).get("commit", ""),
                "warm_transitions": (status.get("warm_start") or {}).get(name, ""),
                "calibration": _calibration(status, name),
            }
        )
    return out


def _calibration(status: dict, name: str) -> str:
    """How detector ``name`` of a run calibrated (the ``calibration`` column)."""
    if "init_from" not in status:
        return "scratch"
    if name in (status.get("detectors_continued") or {}):
        return "continued"
    if name in (status.get("warm_start") or {}):
        note = (status.get("warm_start_notes") or {}).get(name, {})
        return "warm_start" if note.get("calibrated", True) else "warm_start_uncalibrated"
    return "fixed_threshold" if name == "mbcd" else "own_episodes"


def evidence_rows(run: Path) -> list[dict]:
    """One row per episode the ``evidence`` watcher scored."""
    cfg = load_config(run / "config.yaml")
    if "evidence" not in cfg.switching.watch:
        return []
    first = run_rows(run)[0] if len(cfg.switching.watch) > 1 else {}
    where = {k: first.get(k, "") for k in ("shift", "change_step", "start_step")}
    out = []
    for r in read_metrics(run):
        if "watch/evidence/gated" not in r:
            continue
        row = {"run": f"{run.parent.name}/{run.name}", "seed": cfg.run.seed, **where}
        row["step"] = r["step"]
        row.update({k.removeprefix("watch/evidence/"): v for k, v in r.items()
                    if k.startswith("watch/evidence/")})  # fmt: skip
        out.append(row)
    return out


def _write(path: Path, columns: list[str], rows: list[dict]) -> None:
    """Write the CSV beside ``path`` and move it in: an interrupted write loses no row."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, columns, restval="")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run or sweep directories")
    parser.add_argument("--out", type=Path, help="CSV to write")
    parser.add_argument("--evidence", type=Path, help="CSV of the per-episode evidence")
    args = parser.parse_args()
    rows = [row for run in _runs(args.runs) for row in run_rows(run)]
    if args.evidence:
        ev = [row for run in _runs(args.runs) for row in evidence_rows(run)]
        read = {r["run"] for r in ev}
        kept_ev = []
        if args.evidence.is_file():  # rows of runs no longer on disk stay
            with args.evidence.open(newline="", encoding="utf-8") as f:
                kept_ev = [r for r in csv.DictReader(f) if r["run"] not in read]
        names = list(dict.fromkeys(k for r in kept_ev + ev for k in r))
        _write(args.evidence, names, kept_ev + ev)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        ours = {r["run"] for r in rows}
        kept = []
        if args.out.is_file():
            with args.out.open(newline="", encoding="utf-8") as f:
                kept = [r for r in csv.DictReader(f) if r["run"] not in ours]
        _write(args.out, COLUMNS, kept + rows)
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["detector"], r["shift"]), []).append(r)
    print("detector  shift            seeds  delays (steps)        false alarms / 10k stationary")
    for (det, shift), rs in sorted(groups.items()):
        delays = ", ".join(
            "-" if shift == "none" else str(r["delay_steps"]) or "missed" for r in rs
        )
        fa = sum(r["false_alarms"] for r in rs)
        stat = sum(r["stationary_steps"] for r in rs)
        rate = 1e4 * fa / stat if stat else float("nan")
        print(f"{det:9} {shift:16} {len(rs):5}  {delays:21} {fa} in {stat} ({rate:.2f})")


if __name__ == "__main__":
    main()
