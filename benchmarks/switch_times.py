"""When a fast–slow run's own detector flagged the change, and when the agent went back to SAC.

    python benchmarks/switch_times.py RUN_DIR... [--out docs/results/data/fig7_bias_switches.csv]

For each finished run (a ``run.json`` beside ``metrics.jsonl``), one row: the run's name
(``<sweep root>/<run>``, as ``fastslow plot --save-data`` writes it), the gravity it shifts
to and when (its first scheduled change), the detector Algorithm 1 acted on
(``switching.detector``), the first ``switch/change_detected_at`` after the change
(empty where the run never flagged it), the delay in real steps, the first
``switch/back_to_fast_at`` and the commit the run ran at. ``--out`` merges into an
existing CSV: rows of the runs read here replace that file's rows of the same ``run``.
The detection delays `docs/results.md` quotes for the combined agent on its own
detector (Fig. 7) come from this file.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from fastslow.config import load_config
from fastslow.experiments import read_metrics

COLUMNS = [
    "run",
    "detector",
    "gravity",
    "seed",
    "change_step",
    "detected_at",
    "delay_steps",
    "back_to_fast_at",
    "total_steps",
    "commit",
]


def row(run_dir: Path) -> dict[str, object] | None:
    """One run's row, or None (with a note) where the run has not finished."""
    info_path = run_dir / "run.json"
    if not info_path.exists():
        print(f"skip {run_dir}: no run.json (not finished)")
        return None
    info = json.loads(info_path.read_text())
    if info.get("status") != "finished":
        print(f"skip {run_dir}: status {info.get('status')!r}, not finished")
        return None
    cfg = load_config(run_dir / "config.yaml")
    if not cfg.env.shifts:
        print(f"skip {run_dir}: no scheduled change")
        return None
    shift = cfg.env.shifts[0]
    metrics = read_metrics(run_dir)
    change = shift.at_step
    detected = [
        int(m["switch/change_detected_at"])
        for m in metrics
        if "switch/change_detected_at" in m and m["switch/change_detected_at"] >= change
    ]
    back = [int(m["switch/back_to_fast_at"]) for m in metrics if "switch/back_to_fast_at" in m]
    return {
        "run": f"{run_dir.parent.name}/{run_dir.name}",
        "detector": cfg.switching.detector,
        "gravity": shift.gravity if shift.gravity is not None else "",
        "seed": cfg.run.seed,
        "change_step": change,
        "detected_at": detected[0] if detected else "",
        "delay_steps": detected[0] - change if detected else "",
        "back_to_fast_at": back[0] if back else "",
        "total_steps": cfg.agent.total_steps,
        "commit": str(info.get("source", {}).get("commit", ""))[:7],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    rows = [r for r in (row(d) for d in args.runs) if r is not None]
    for r in rows:
        print(
            f"{r['run']}: detected {r['detected_at'] or 'never'}"
            f" (delay {r['delay_steps'] or '-'}), back to SAC {r['back_to_fast_at'] or '-'}"
        )
    if args.out is None:
        return
    kept: list[dict[str, str]] = []
    if args.out.exists():
        with args.out.open() as f:
            names = {str(r["run"]) for r in rows}
            kept = [r for r in csv.DictReader(f) if r["run"] not in names]
    merged = sorted(kept + rows, key=lambda r: str(r["run"]))
    with args.out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(merged)
    print(f"{len(rows)} runs written; {len(merged)} rows in {args.out}")


if __name__ == "__main__":
    main()
