"""Per-episode detector statistics of held-out runs, and the re-scored detector's state.

    python benchmarks/rescored_rows.py RUN_DIR... --out docs/results/data/rescored_heldout.csv \
        [--report benchmarks/results/rescored-heldout-state.txt]

The run metrics are not committed (each run directory is hundreds of MB with its
checkpoints); this keeps what the docs quote from them. One row per training episode of
each run: ``run, seed, step`` (the real step at the episode's end), ``episode_return``,
``rescored_score`` / ``persistent_score`` / ``bias_score`` (``watch/<name>/score``),
``rescored_alarm`` / ``persistent_alarm`` / ``bias_alarm`` (the step of an alarm in the
episode, else empty) and, for a run whose last checkpoint holds ``D_real`` from step 0
(a pretraining), ``pitch_over_1_5``: the share of the episode's steps whose torso pitch
(HalfCheetah observation 1, radians) exceeds 1.5 in size (the cheetah on its back), and,
for a run with the support gate on, ``rescored_support`` (``watch/rescored/support``: the
smaller in-support share of the last *scored* pair, logged every episode, so it repeats
until the next pair is scored; runs before the 2026-12-25 review fix repeat it after an
alarm too); where logged, ``rescored_threshold`` and ``rescored_calibrating``
(``watch/rescored/threshold``, ``/calibrating``: what the next decision must exceed, and
1 while it cannot alarm).
A run from ``run.init_from`` carries its pretraining's rows; only its own (after its
start step) are written. Rows (and report lines) of runs already in the files and not
given are kept, so runs whose directories are gone keep their rows. ``--report`` writes,
per run, the re-scored watcher's state in
its last checkpoint: decisions, the threshold its next decision must exceed
(``max(threshold, margin x`` the largest of its recent decisions``)``), its recent
decisions' largest statistic and its alarms.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
from pathlib import Path

from fastslow.experiments.checkpoint import CheckpointStore
from fastslow.switching import RescoredDetector

DETECTORS = ("rescored", "persistent", "bias")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--report", type=Path)
    args = ap.parse_args()
    rows, report = [], []
    default = RescoredDetector()
    for run in args.runs:
        cfg = json.loads((run / "run.json").read_text())
        start = int((cfg.get("init_from") or {}).get("step") or 0)
        name = f"{run.parent.name}/{run.name}"
        seed = int(run.name.rsplit("s", 1)[-1])
        last = sorted(glob.glob(str(run / "checkpoints" / "*.pt")))[-1]
        ck = CheckpointStore.load(last)
        pitch = None
        d_real = ck["parts"]["learner"]["d_real"]["rows"]
        if start == 0 and int(d_real["collected_at"][0]) == 0:
            pitch = d_real["observation"][:, 1].abs() > 1.5
        for line in (run / "metrics.jsonl").read_text().splitlines():
            r = json.loads(line)
            if "train/episode_return" not in r or r["step"] <= start:
                continue
            row = {"run": name, "seed": seed, "step": r["step"],
                   "episode_return": r["train/episode_return"]}  # fmt: skip
            for d in DETECTORS:
                row[f"{d}_score"] = r.get(f"watch/{d}/score", "")
                row[f"{d}_alarm"] = r.get(f"watch/{d}/alarm_at", "")
            row["rescored_support"] = r.get("watch/rescored/support", "")
            row["rescored_threshold"] = r.get("watch/rescored/threshold", "")
            row["rescored_calibrating"] = r.get("watch/rescored/calibrating", "")
            if pitch is not None:
                ep = pitch[r["step"] - 250 : r["step"]]  # rows are steps (collected_at)
                row["pitch_over_1_5"] = round(float(ep.float().mean()), 3) if len(ep) else ""
            rows.append(row)
        state = ck["parts"]["envs"]["watch"].get("rescored")
        if state is not None:
            c = state["state"]["_extra_state"]["envs"][0]
            top = max(c["recent"], default=0.0)
            report.append(
                f"{name}: at {ck['step']}: decisions {c['decisions']}, next threshold "
                f"{max(default.threshold, default.margin * top):.3f}, largest recent "
                f"{top:.3f} ({len(c['recent'])} recent), alarms at episode {c['alarms']}"
            )
    cols = ["run", "seed", "step", "episode_return"]
    cols += [f"{d}_{k}" for d in DETECTORS for k in ("score", "alarm")]
    cols += ["rescored_support", "rescored_threshold", "rescored_calibrating", "pitch_over_1_5"]
    ours = {r["run"] for r in rows}
    kept = []
    if args.out.is_file():  # rows of runs not given (gone from disk) stay
        with args.out.open(newline="") as f:
            kept = [r for r in csv.DictReader(f) if r["run"] not in ours]
    tmp = args.out.with_name(args.out.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, cols, restval="")
        w.writeheader()
        w.writerows(kept + rows)
    tmp.replace(args.out)
    print(f"wrote {args.out}: {len(rows)} rows of {len(args.runs)} runs, {len(kept)} kept")
    if args.report:
        old = args.report.read_text().splitlines() if args.report.is_file() else []
        old = [line for line in old if line.split(":", 1)[0] not in ours]
        args.report.write_text("\n".join(old + report) + "\n")
    print("\n".join(report))


if __name__ == "__main__":
    main()
