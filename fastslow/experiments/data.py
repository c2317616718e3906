"""A figure's data as one CSV file: what ``docs/results.md`` quotes, and what replots it.

Run directories hold checkpoints and are not committed; the evaluations behind a
figure are. ``fastslow plot RUN_DIRS --figure N --save-data docs/results/data/figN.csv``
writes one row per evaluation of every run it plots (Fig. 8: one row per seed and
action source, with the per-dimension error columns), and ``fastslow plot --from-data
docs/results/data/figN.csv --figure N`` draws the same figure and table from that file
alone.

Columns (every figure): ``figure, agent, gravity, seed, step, eval_return`` — ``agent``
a stable identifier (:func:`agent_id`: ``mbpo``/``model_free`` in ``sac50k``,
``sac``/``planner`` in ``fig5``, ``sac``/``planner_sac_model``/``planner_fresh_model``/
``sac_adjusted_planner`` in ``fig6``, ``sac``/``combined`` in ``fig7``,
``sac_actions``/``random_actions`` in ``fig8``; a ``_bf16_sac``, ``_bf16_model`` or
``_bf16`` suffix where the run's SAC update, model fit or both ran in bfloat16,
``sac.precision`` / ``model.precision``) — then what a replot needs and what
makes a number traceable: ``label`` (the plot's legend), ``mode`` (the acting system at
that evaluation), ``change_step``, ``total_steps``, ``env``, ``episode_steps``,
``run`` (the run directory's name), ``commit`` (the code it ran), ``wall_clock_s`` (the
run's wall clock) and ``eval_return_std`` (over the evaluation episodes). ``mode`` is
the system that acted in the episode that ended at that step, so a replot shades the
planner's spans on the evaluation grid (the run directory's plot shades them per
episode); a replot's table equals the run directories' (tested). What a data file
does not keep (per-episode metrics, ``run.init_from``) a replot cannot show.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fastslow.config import from_dict

if TYPE_CHECKING:
    from fastslow.experiments.figures import RunInfo

__all__ = ["COLUMNS", "agent_id", "read_data", "write_data"]

#: The CSV's columns, in order (Fig. 8 adds ``rmse_<dim>`` and ``bias_<dim>``).
COLUMNS = [
    "figure",
    "agent",
    "gravity",
    "seed",
    "step",
    "eval_return",
    "eval_return_std",
    "label",
    "mode",
    "change_step",
    "total_steps",
    "env",
    "episode_steps",
    "run",
    "commit",
    "wall_clock_s",
]


def agent_id(run: RunInfo, figure: int, name: str = "") -> str:
    """The stable agent identifier of a run in a figure's data (see the module doc).

    Args:
        run: The run.
        figure: The figure it is plotted in (5-8).
        name: The data set's name (``sac50k`` names MBPO vs model-free SAC).
    """
    from fastslow.experiments.figures import precision_suffix

    bf16 = precision_suffix(run.cfg)
    base = _base_agent_id(run, figure, name)
    return f"{base}_bf16" + ("" if bf16 == "both" else f"_{bf16}") if bf16 else base


def _base_agent_id(run: RunInfo, figure: int, name: str) -> str:
    cfg = run.cfg
    kind = cfg.agent.kind
    if name == "sac50k":
        return "mbpo" if cfg.sac.model_based else "model_free"
    if kind == "sac":
        return "sac" if cfg.sac.model_based else "sac_model_free"
    if kind == "planner":
        if figure == 6:
            return "planner_sac_model" if cfg.run.init_from else "planner_fresh_model"
        return "planner"
    if kind == "fast_slow":
        return "sac_adjusted_planner" if figure == 6 else "combined"
    return kind


def _status(path: Path) -> dict[str, Any]:
    try:
        return json.loads((path / "run.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def _wall_clock(run: Any, status: dict[str, Any]) -> float | None:
    """The run's own wall clock, in seconds.

    A run started from another run's checkpoint (``run.init_from``) carries that run's
    metrics lines and continues its clock: that part is left out.
    """
    timed = [r for r in run.rows if "time" in r]
    if not timed:
        return None
    since = (status.get("init_from") or {}).get("step")
    if since is None:
        return float(timed[-1]["time"])
    # the clock the checkpoint was taken at: that of the earlier run's lines at its step
    at = [float(r["time"]) for r in timed if r["step"] == since]
    before = [float(r["time"]) for r in timed if r["step"] < since]
    start = min(at) if at else max(before, default=0.0)
    return float(timed[-1]["time"]) - start


def write_data(runs: list[RunInfo], figure: int, path: str | Path, name: str | None = None) -> Path:
    """Write the runs' evaluations (Fig. 8: model errors) as ``path`` (CSV).

    Args:
        runs: :class:`~fastslow.experiments.figures.RunInfo` objects.
        figure: The figure they make (5-8): it decides the agent identifiers.
        path: The CSV file to write (its directory is made).
        name: The data set's name, the ``figure`` column (default ``fig<figure>``;
            ``sac50k`` for the MBPO vs model-free curve).

    Returns:
        The path written.
    """
    name = name or f"fig{figure}"
    rows: list[dict[str, Any]] = []
    extra: list[str] = []
    for run in runs:
        status = _status(run.path)
        base = {
            "figure": name,
            "gravity": run.gravity,
            "seed": run.seed,
            "label": run.agent,
            "change_step": "" if run.change is None else run.change,
            "total_steps": run.cfg.agent.total_steps,
            "env": run.cfg.env.name,
            "episode_steps": run.cfg.env.max_episode_steps,
            "run": f"{run.path.parent.name}/{run.path.name}",
            "commit": (status.get("source") or {}).get("commit", ""),
            "wall_clock_s": _wall_clock(run, status) or "",
        }
        if figure == 8:
            data = run.model_error_data()
            for source in ("sac", "random"):
                row = {**base, "agent": f"{source}_actions", "step": "", "eval_return": ""}
                for stat in ("rmse", "bias"):
                    for dim, v in zip(data["dims"], data["sources"][source][stat], strict=True):
                        key = f"{stat}_{dim}"
                        row[key] = v
                        if key not in extra:
                            extra.append(key)
                rows.append(row)
            continue
        mode = "fast" if run.cfg.agent.kind in ("sac", "fast_slow") else "slow"
        # the acting system of the episode that ended at each step (its metrics line
        # comes after the evaluation's)
        modes = {r["step"]: r["agent/mode"] for r in run.rows if "agent/mode" in r}
        for r in run.rows:
            mode = modes.get(r["step"], mode)
            if "eval/return_mean" not in r:
                continue
            rows.append(
                {
                    **base,
                    "agent": agent_id(run, figure, name),
                    "step": r["step"],
                    "eval_return": r["eval/return_mean"],
                    "eval_return_std": r.get("eval/return_std", ""),
                    "mode": mode,
                }
            )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=[*COLUMNS, *extra], extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return path


def read_data(path: str | Path) -> list[RunInfo]:
    """The runs of a CSV written by :func:`write_data`, as the figures read run dirs.

    Raises:
        PlotError: If the file is missing or lacks the columns a figure needs.
    """
    from fastslow.experiments.figures import PlotError, RunInfo

    path = Path(path)
    if not path.is_file():
        raise PlotError(f"{path}: no such file")
    with path.open(newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    missing = [c for c in COLUMNS[:6] if table and c not in table[0]]
    if not table or missing:
        raise PlotError(f"{path}: not a figure data file (missing columns {missing or COLUMNS})")
    by_run: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    for row in table:
        by_run[(row["run"], row["seed"])].append(row)
    runs = []
    for (name, _), rows in by_run.items():
        first = rows[0]
        change = int(first["change_step"]) if first["change_step"] else None
        gravity = float(first["gravity"])
        agent, _, bf16 = first["agent"].partition("_bf16")  # see agent_id's suffixes
        if agent in ("combined", "sac_adjusted_planner"):
            kind = "fast_slow"
        elif agent.startswith("planner") or agent == "random":
            kind = "planner" if agent != "random" else "random"
        elif agent.endswith("_actions"):
            kind = "model_error"
        else:
            kind = "sac"
        spec: dict[str, Any] = {
            "env": {
                "name": first["env"],
                "max_episode_steps": int(first["episode_steps"]),
                "shifts": [] if change is None else [{"at_step": change, "gravity": gravity}],
            },
            "agent": {"kind": kind, "total_steps": int(first["total_steps"]), "random_steps": 0},
            "sac": {"model_based": agent not in ("model_free", "sac_model_free")},
            "run": {"seed": int(first["seed"])},
        }
        if first["agent"] != agent:  # "_bf16" (both), "_bf16_sac", "_bf16_model"
            part = bf16.removeprefix("_")
            if part not in ("", "sac", "model"):
                raise PlotError(
                    f"{path}: agent {first['agent']!r}: unknown precision suffix "
                    f"'_bf16{bf16}' (expected _bf16, _bf16_sac or _bf16_model)"
                )
            if part in ("", "sac"):
                spec["sac"]["precision"] = "bfloat16"
            if part in ("", "model"):
                spec["model"] = {"precision": "bfloat16"}
        if kind == "model_error":  # a probe names the run it measured
            spec["run"]["init_from"] = first["run"]
        if kind == "planner":  # planner-only: no SAC policy to centre on (the recipes' own)
            spec["planner"] = {"prior": "zero"}
        cfg = from_dict(spec, source=str(path))
        metric_rows: list[dict[str, Any]] = []
        error = None
        if kind == "model_error":
            dims = [k.removeprefix("rmse_") for k in first if k.startswith("rmse_")]
            sources = {
                r["agent"].removesuffix("_actions"): {
                    stat: [float(r[f"{stat}_{d}"]) for d in dims] for stat in ("rmse", "bias")
                }
                for r in rows
            }
            error = {"dims": dims, "sources": sources}
        else:
            for r in rows:
                metric_rows.append(
                    {
                        "step": int(r["step"]),
                        "eval/return_mean": float(r["eval_return"]),
                        "agent/mode": r["mode"],
                    }
                )
        runs.append(
            RunInfo(
                path=path.parent / name,
                cfg=cfg,
                agent=first["label"],
                gravity=gravity,
                change=change,
                rows=metric_rows,
                model_error=error,
            )
        )
    return runs
