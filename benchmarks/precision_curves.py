"""bfloat16 against float32 training, learning curve by learning curve, from run dirs.

    python benchmarks/precision_curves.py RUN_DIR_OR_SWEEP ... \
        --data docs/results/data/precision_cpu.csv \
        --runs docs/results/data/precision_cpu_runs.csv \
        --reference docs/results/data/sample_efficiency_cpu.csv

Each run is named by its agent id (``sac`` in float32, ``sac_bf16_sac`` with the SAC
update in bfloat16, ``sac_bf16_model`` with the model fit in bfloat16, ``sac_bf16`` with
both, ``sac_model_free_bf16_sac`` for model-free SAC;
:func:`fastslow.experiments.data.agent_id`). With run directories it writes their
evaluations (``--data``, the figure data CSV that ``fastslow plot --from-data`` replots)
and one summary row per run (``--runs``, ``--append`` to add to it, ``--note`` for
what the run dirs do not record, such as ``ATEN_CPU_CAPABILITY``: wall clock, the
SAC-update and model-fit seconds the run logged, the critic loss's largest value and
last-ten-episode mean, the model's mean episode error, commit); with ``--data`` alone
it reads them back. It prints,
per agent and evaluated step, the mean over seeds, the seeds' range and the IQM with
its 95 % bootstrap interval, and where a bfloat16 agent's mean lies against the
float32 seeds' range, both on the seeds they share (the criterion of the SAC-speed
issue, item 5: "mean within the seeds' spread"), with the IQM of the seed-by-seed gaps
(bfloat16 minus float32) and its 95 % bootstrap interval where three or more pair.
``--reference LABEL=CSV[:AGENT]`` adds another file's curves (its ``sac`` rows by
default, e.g. the kept 10-seed pretraining curves) under LABEL: a float32 spread, or,
with a LABEL starting ``bf16``, one more candidate.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict
from pathlib import Path

from fastslow.experiments.stats import aggregate

RUN_COLUMNS = [
    "run",
    "agent",
    "seed",
    "steps",
    "wall_clock_s",
    "sac_update_s",
    "model_fit_s",
    "loss_qvalue_max",
    "loss_qvalue_last10",
    "episode_error_mean",
    "started",
    "ended",
    "commit",
    "overrides",
    "note",
]


def _summaries(paths: list[str], note: str = "") -> list[dict[str, object]]:
    from fastslow.experiments.data import agent_id
    from fastslow.experiments.figures import collect_runs

    rows = []
    for run in collect_runs(paths, 5, echo=lambda _: None):
        info = json.loads((run.path / "run.json").read_text())
        last: dict[str, float] = {}
        qloss: list[float] = []
        errors: list[float] = []
        with (run.path / "metrics.jsonl").open() as fh:
            for line in fh:
                rec = json.loads(line)
                for k in ("time", "time/sac_update_s", "time/model_fit_s"):
                    if k in rec:
                        last[k] = rec[k]
                if "sac/loss_qvalue" in rec:
                    qloss.append(rec["sac/loss_qvalue"])
                if "model/episode_error" in rec:
                    errors.append(rec["model/episode_error"])
        rows.append(
            {
                "run": f"{run.path.parent.name}/{run.path.name}",
                "agent": agent_id(run, 5),
                "seed": run.cfg.run.seed,
                "steps": info.get("steps"),
                "wall_clock_s": round(last.get("time", float("nan")), 1),
                "sac_update_s": round(last.get("time/sac_update_s", float("nan")), 1),
                "model_fit_s": round(last.get("time/model_fit_s", float("nan")), 1),
                # the critic's loss, logged once per episode: its largest value and the
                # mean of the last ten episodes (a diverging critic shows here first)
                "loss_qvalue_max": round(max(qloss), 2) if qloss else None,
                "loss_qvalue_last10": round(sum(qloss[-10:]) / len(qloss[-10:]), 2)
                if qloss
                else None,
                # the model's one-step error on each new episode before its refit
                "episode_error_mean": round(sum(errors) / len(errors), 5) if errors else None,
                "started": info.get("started"),
                "ended": info.get("ended"),
                "commit": (info.get("source") or {}).get("commit"),
                "overrides": " ".join(info.get("overrides", [])),
                "note": note,
            }
        )
    return sorted(rows, key=lambda r: (str(r["agent"]), int(r["seed"])))  # type: ignore[call-overload]


def _curves(path: str, only: str | None = None) -> dict[str, dict[int, dict[int, float]]]:
    """``agent -> seed -> step -> return``; one code version per agent of ``path``.

    Two variants of an option can share an agent id (``sac_bf16_sac`` before and after
    the first layer went float32): their commits tell them apart, so an agent whose
    runs name different commits is refused (``--reference`` data is exempt: it spans
    commits whose float32 path is the same, per the identity guard).
    """
    curves: dict[str, dict[int, dict[int, float]]] = defaultdict(lambda: defaultdict(dict))
    commits: dict[str, set[str]] = defaultdict(set)
    with open(path) as fh:
        for r in csv.DictReader(fh):
            if only is None or r["agent"] == only:
                curves[r["agent"]][int(r["seed"])][int(r["step"])] = float(r["eval_return"])
                commits[r["agent"]].add(r["commit"])
    mixed = {a: sorted(c) for a, c in commits.items() if len(c) > 1}
    if mixed and only is None:
        raise SystemExit(f"{path}: agents with runs at more than one commit: {mixed}")
    return curves


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs_or_sweeps", nargs="*")
    ap.add_argument("--data", required=True)
    ap.add_argument("--runs")
    ap.add_argument("--append", action="store_true", help="add to --runs, keep its rows")
    ap.add_argument("--note", default="", help="the runs' note column (e.g. the kernels)")
    ap.add_argument(
        "--reference",
        action="append",
        default=[],
        metavar="LABEL=CSV[:AGENT]",
        help="more curves: AGENT's rows (default sac) of CSV, shown as LABEL (repeat)",
    )
    ap.add_argument("--steps", type=int, nargs="+", default=[10_000, 15_000, 17_500, 20_000])
    args = ap.parse_args()
    if args.runs_or_sweeps:
        from fastslow.experiments.data import write_data
        from fastslow.experiments.figures import collect_runs

        runs = collect_runs(args.runs_or_sweeps, 5, echo=lambda _: None)
        write_data(runs, 5, args.data, name=Path(args.data).stem)
        if args.runs:
            rows = _summaries(args.runs_or_sweeps, args.note)
            keep = []
            if args.append and Path(args.runs).is_file():
                with open(args.runs, newline="") as fh:
                    keep = list(csv.DictReader(fh))
            with open(args.runs, "w", newline="") as fh:
                w = csv.DictWriter(fh, RUN_COLUMNS)
                w.writeheader()
                w.writerows(keep + rows)
    curves = _curves(args.data)
    references = []
    for spec in args.reference:
        label, _, rest = spec.partition("=")
        path, _, agent = rest.partition(":")
        curves[label] = _curves(path, only=agent or "sac")[agent or "sac"]
        references.append(label)
    fp32 = curves.get("sac", {})
    spreads = [("float32, this file", fp32)] + [
        (r, curves[r]) for r in references if not r.startswith("bf16")
    ]
    # sac_bf16_sac, sac_model_free_bf16_sac, ...: any agent id with a bfloat16 suffix
    candidates = [a for a in curves if "_bf16" in a or a.startswith("bf16")]
    print("| agent | seeds | step | mean | seeds' range | IQM [95 % CI] | per seed |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for agent, seeds in sorted(curves.items()):
        for step in args.steps:
            vals = [c[step] for _, c in sorted(seeds.items()) if step in c]
            if not vals:
                continue
            agg = aggregate(vals)
            mean = sum(vals) / len(vals)
            print(
                f"| {agent} | {len(vals)} | {step:,} | {mean:.1f} | {min(vals):.1f} to "
                f"{max(vals):.1f} | {agg.iqm:.1f} [{agg.low:.1f}, {agg.high:.1f}] "
                f"| {', '.join(f'{v:.1f}' for v in vals)} |"
            )
    print()
    for agent in sorted(candidates):
        for name, ref in spreads:
            if not ref:
                continue
            cells = []
            common = sorted(set(curves[agent]) & set(ref))  # compare on the same seeds
            if not common:
                continue
            for step in args.steps:
                vals = [curves[agent][k][step] for k in common if step in curves[agent][k]]
                base = [ref[k][step] for k in common if step in ref[k]]
                if not vals or not base:
                    continue
                mean = sum(vals) / len(vals)
                inside = min(base) <= mean <= max(base)
                where = "in" if inside else "OUTSIDE"
                paired = ""
                if len(vals) == len(base) >= 3:  # bfloat16 minus float32, seed by seed
                    d = aggregate([v - b for v, b in zip(vals, base, strict=True)])
                    below = sum(v < b for v, b in zip(vals, base, strict=True))
                    paired = f", paired gap {d.iqm:.1f} [{d.low:.1f}, {d.high:.1f}], {below} below"
                cells.append(
                    f"{step:,}: {mean:.1f} {where} [{min(base):.1f}, {max(base):.1f}] "
                    f"(n={len(base)}{paired})"
                )
            print(f"{agent} mean vs {name}, seeds {common}: " + "; ".join(cells))
    if args.runs and Path(args.runs).is_file():
        print()
        print(
            "| agent | note | seeds | wall clock s | SAC update s | model fit s | critic "
            "loss, last 10 episodes | model episode error |"
        )
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
        by: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
        with open(args.runs) as fh:
            for r in csv.DictReader(fh):
                by[(r["agent"], r["note"])].append(r)
        for (agent, note), rs in sorted(by.items()):
            # model-free runs fit no model: their model columns are empty ("—")
            cols = [
                _mean([r[k] for r in rs])
                for k in ("wall_clock_s", "sac_update_s", "model_fit_s", "episode_error_mean")
            ]
            q = ", ".join(f"{float(r['loss_qvalue_last10']):.1f}" for r in rs)
            print(
                f"| {agent} | {note} | {len(rs)} | {_fmt(cols[0], '.0f')} | "
                f"{_fmt(cols[1], '.0f')} | {_fmt(cols[2], '.0f')} | {q} | "
                f"{_fmt(cols[3], '.4f')} |"
            )


def _mean(cells: list[str]) -> float | None:
    """The mean of a column's numbers, ``None`` where a cell is empty or not a number."""
    values = [float(c) for c in cells if c not in ("", "nan")]
    return sum(values) / len(values) if values and len(values) == len(cells) else None


def _fmt(value: float | None, spec: str) -> str:
    return "—" if value is None else format(value, spec)


if __name__ == "__main__":
    main()
