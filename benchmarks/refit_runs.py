"""Bounded refits vs today's, on real runs: episode error, fit cost and wall clock per run.

    python benchmarks/refit_runs.py NEW_SWEEP_DIR TODAY_SWEEP_DIR \
        [--out docs/results/data/refits_cpu.csv]

NEW_SWEEP_DIR holds runs of a recipe with the default refits (fixed holdout,
``model.refit_steps``); TODAY_SWEEP_DIR the same recipe and seeds with
``model.holdout_split=redrawn model.refit_steps=null`` (the refits before
2026-12-15), run at the same time, one thread each (``fastslow sweep ... --threads 1``
twice, side by side). Writes one CSV row per refit of every run (``setting, seed, step,
episode_error, grad_steps, epochs, stopped_early, sac_loss_qvalue`` — the critic loss of
the episode's last SAC update) plus one ``summary`` row per run
(``model_fit_s``, ``sac_update_s``, ``wall_clock_s`` at the run's last line, its last
step, and the mean episode error), and prints the per-setting table the docs quote:
mean episode error over each run (mean over seeds ± their standard deviation) and the
wall-clock ratio today / new of runs that reached the same step.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics as st
from pathlib import Path

COLUMNS = [
    "kind",
    "setting",
    "seed",
    "step",
    "episode_error",
    "grad_steps",
    "epochs",
    "stopped_early",
    "sac_loss_qvalue",
    "model_fit_s",
    "sac_update_s",
    "wall_clock_s",
    "finished",
    "commit",
]


def _runs(sweep: Path) -> list[Path]:
    return sorted(p for p in sweep.iterdir() if (p / "metrics.jsonl").is_file())


def _rows(setting: str, run: Path) -> tuple[list[dict], dict]:
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x]
    status = json.loads((run / "run.json").read_text())
    seed = status["seed"]
    fits = [r for r in lines if "model/grad_steps" in r]
    out = [
        {
            "kind": "refit",
            "setting": setting,
            "seed": seed,
            "step": r["step"],
            "episode_error": r.get("model/episode_error", ""),
            "grad_steps": r["model/grad_steps"],
            "epochs": r["model/epochs"],
            "stopped_early": r["model/stopped_early"],
            "sac_loss_qvalue": r.get("sac/loss_qvalue", ""),
        }
        for r in fits
    ]
    last = next((r for r in reversed(lines) if "time/model_fit_s" in r), None)
    if last is None:  # not past its first episode yet
        return [], {}
    errors = [r["model/episode_error"] for r in fits if "model/episode_error" in r]
    summary = {
        "kind": "summary",
        "setting": setting,
        "seed": seed,
        "step": last["step"],
        "episode_error": st.mean(errors) if errors else "",
        "model_fit_s": last["time/model_fit_s"],
        "sac_update_s": last["time/sac_update_s"],
        "wall_clock_s": last["time"],
        "finished": status["status"] == "finished",
        "commit": (status.get("source") or {}).get("commit", ""),
    }
    return out, summary


def main() -> None:
    """Write the CSV and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("new", type=Path)
    parser.add_argument("today", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/results/data/refits_cpu.csv"))
    args = parser.parse_args()
    rows, summaries = [], []
    for setting, sweep in (("new", args.new), ("today", args.today)):
        for run in _runs(sweep):
            r, s = _rows(setting, run)
            rows += r
            if s:
                summaries.append(s)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows + summaries)
    for setting in ("new", "today"):
        errs = [s["episode_error"] for s in summaries if s["setting"] == setting and s["finished"]]
        errs = [e for e in errs if e != ""]
        if errs:
            sd = st.stdev(errs) if len(errs) > 1 else 0.0
            print(
                f"{setting:6s} mean episode error {st.mean(errs):.4f} ± {sd:.4f} ({len(errs)} runs)"
            )
    by_seed = {(s["setting"], s["seed"]): s for s in summaries}
    for (setting, seed), s in sorted(by_seed.items()):
        other = by_seed.get(("today", seed))
        if setting == "new" and other and other["finished"] and s["finished"]:
            print(
                f"seed {seed}: wall clock today / new = "
                f"{other['wall_clock_s'] / s['wall_clock_s']:.2f} "
                f"({other['wall_clock_s']:.0f} s / {s['wall_clock_s']:.0f} s); model fits "
                f"{other['model_fit_s']:.0f} s / {s['model_fit_s']:.0f} s"
            )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
