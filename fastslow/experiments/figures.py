"""The paper's figures from run directories: ``fastslow plot RUN_DIRS --figure 5|6|7|8``.

Runs are grouped by *agent* (the recipe they came from, e.g. ``fig6_sac_reduced`` ->
``SAC``; ``, model-free`` is added where ``sac.model_based`` is off) and *gravity* (the
value after the run's last scheduled change; 9.81 without one), and aggregated over
seeds: curves show the mean eval return with a ± 2σ band over seeds (the paper's
"two-sigma" intervals), the table the interquartile mean with a 95 %
bootstrap interval (:mod:`fastslow.experiments.stats`) of a per-seed score:

* Fig. 5 (standard gravity): ``early`` (mean eval return over the first 30 % of the
  steps) and ``final`` (mean of the last three evaluations);
* Fig. 6 and 7 (after a change): ``first`` (the first evaluation after the change) and
  ``window`` (mean over every evaluation after it); x is steps since the change;
* Fig. 8: RMSE and absolute bias of the model per action source (``model_error.json``).

Spans where a fast-slow agent's planner acted are shaded.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fastslow.config import Config, load_config
from fastslow.experiments.plots import mode_spans
from fastslow.experiments.reference import ReferenceError, read_reference
from fastslow.experiments.rundir import read_metrics
from fastslow.experiments.stats import aggregate

__all__ = ["PlotError", "RunInfo", "collect_runs", "plot_figure"]

#: Recipe stems (``figN_`` and ``_reduced`` removed) -> agent labels.
LABELS = {
    "sac": "SAC",
    "sac_halfcheetah_50k": "SAC",
    "sac_model_free": "SAC",  # recipes/paper/sac_model_free_cpu.yaml; ", model-free" is added
    "sac50k": "SAC",  # recipes/paper/sac50k_cpu.yaml: MBPO SAC continued to 50,000 steps
    "planner": "CEM planner",
    "planner_pretrained": "CEM, SAC-trained model",
    "planner_fresh": "CEM, fresh model",
    "sac_planner": "SAC-adjusted CEM",
    "combined": "combined (fast-slow)",
    "model_error": "model error",
}
#: What each figure plots: the agent kinds it takes.
FIGURE_KINDS = {
    5: {"sac", "planner", "random"},
    6: {"sac", "planner", "fast_slow"},
    7: {"sac", "fast_slow"},
    8: {"model_error"},
}


class PlotError(ValueError):
    """The run directories cannot make the figure; the message says which and why."""


@dataclass
class RunInfo:
    """One finished run, as the figures see it."""

    path: Path
    cfg: Config
    agent: str
    gravity: float
    change: int | None
    rows: list[dict[str, Any]] = field(repr=False)
    model_error: dict[str, Any] | None = field(default=None, repr=False)

    @property
    def seed(self) -> int:
        """``run.seed``."""
        return self.cfg.run.seed

    def model_error_data(self) -> dict[str, Any]:
        """The Fig. 8 probe's numbers (``model_error.json``, or the data file's)."""
        if self.model_error is None:
            self.model_error = json.loads((self.path / "model_error.json").read_text())
        return self.model_error


def _agent_label(path: Path, cfg: Config) -> str:
    try:
        recipe = json.loads((path / "run.json").read_text(encoding="utf-8")).get("recipe")
    except (OSError, ValueError):
        recipe = None
    stem = Path(recipe).stem if recipe else cfg.agent.kind
    core = stem.removesuffix("_reduced").removesuffix("_cpu")
    if core.startswith("fig") and "_" in core:
        core = core.split("_", 1)[1]
    label = LABELS.get(core, core)
    if cfg.agent.kind == "sac" and not cfg.sac.model_based:
        label += ", model-free"
    bf16 = precision_suffix(cfg)
    if bf16:
        label += ", bf16 " + {"sac": "SAC update", "model": "model fit"}.get(
            bf16, "SAC update and model fit"
        )
    return label


def precision_suffix(cfg: Config) -> str:
    """Which of the run's trainings ran in bfloat16: ``""``, ``"sac"``, ``"model"``, ``"both"``.

    ``"sac"``: the SAC update (``sac.precision``); ``"model"``: the model fit
    (``model.precision``). Only what the agent kind runs counts: model-free SAC fits no
    model, the planner trains no SAC.
    """
    kind = cfg.agent.kind
    sac = cfg.sac.precision == "bfloat16" and kind in ("sac", "fast_slow")
    model_based = kind in ("planner", "fast_slow") or (kind == "sac" and cfg.sac.model_based)
    model = cfg.model.precision == "bfloat16" and model_based
    return "both" if sac and model else "sac" if sac else "model" if model else ""


def _run_dirs(paths: Iterable[str | Path]) -> list[Path]:
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise PlotError(f"{p}: no such directory")
        if (p / "config.yaml").is_file():
            found.append(p)
            continue
        subs = sorted(
            d for d in p.iterdir() if (d / "config.yaml").is_file() and ".failed-" not in d.name
        )
        if not subs:
            raise PlotError(f"{p}: no run directories in it (a run has config.yaml)")
        found.extend(subs)
    return found


def collect_runs(
    paths: Sequence[str | Path], figure: int, *, echo: Callable[[str], object] = print
) -> list[RunInfo]:
    """Read the finished runs under ``paths`` that ``figure`` plots.

    Unfinished runs are left out with a note; runs of other agents, envs or budgets are
    an error, since averaging them would mean nothing.

    Raises:
        PlotError: If there is no run, or the runs do not belong together.
    """
    if figure not in FIGURE_KINDS:
        raise PlotError(f"--figure {figure}: expected one of {sorted(FIGURE_KINDS)}")
    runs, wrong = [], []
    for path in _run_dirs(paths):
        status = json.loads((path / "run.json").read_text(encoding="utf-8")).get("status")
        if status != "finished":
            echo(f"note: {path} is {status}; left out")
            continue
        cfg = load_config(path / "config.yaml")
        if cfg.agent.kind not in FIGURE_KINDS[figure]:
            wrong.append(f"{path} (agent.kind {cfg.agent.kind})")
            continue
        shifts = [  # the changes that happened within the run
            s for s in cfg.env.shifts if s.gravity is not None and s.at_step < cfg.agent.total_steps
        ]
        gravity, change = 9.81, None
        if shifts:
            last = shifts[-1]
            assert last.gravity is not None  # the filter above keeps gravity changes only
            gravity, change = last.gravity, last.at_step
        runs.append(
            RunInfo(
                path=path,
                cfg=cfg,
                agent=_agent_label(path, cfg),
                gravity=gravity,
                change=change,
                rows=read_metrics(path),
            )
        )
    if wrong:
        raise PlotError(
            f"Fig. {figure} plots agent kinds {sorted(FIGURE_KINDS[figure])}; these runs "
            "are of another experiment: " + ", ".join(wrong)
        )
    if not runs:
        raise PlotError(f"no finished runs for Fig. {figure} under {', '.join(map(str, paths))}")
    envs = {r.cfg.env.name for r in runs}
    if len(envs) > 1:
        raise PlotError(f"the runs are on different envs {sorted(envs)}; plot one env at a time")
    if figure in (6, 7) and any(r.change is None for r in runs):
        bad = [str(r.path) for r in runs if r.change is None]
        raise PlotError(f"Fig. {figure} needs runs with a gravity change; these have none: {bad}")
    if figure == 5 and any(r.change not in (None, 0) for r in runs):
        bad = [str(r.path) for r in runs if r.change not in (None, 0)]
        raise PlotError(f"Fig. 5 is standard gravity; these runs change it: {bad}")
    groups: dict[tuple[str, float], set[int]] = defaultdict(set)
    for r in runs:
        window = r.cfg.agent.total_steps - (r.change or 0)
        groups[(r.agent, r.gravity)].add(window)
    mixed = {k: sorted(v) for k, v in groups.items() if len(v) > 1}
    if mixed:
        raise PlotError(f"runs of one agent and gravity have different budgets: {mixed}")
    return runs


# ----------------------------------------------------------------------- curves
def _evals(run: RunInfo, *, since_change: bool) -> tuple[np.ndarray, np.ndarray]:
    pts = [(r["step"], r["eval/return_mean"]) for r in run.rows if "eval/return_mean" in r]
    x = np.array([p[0] for p in pts], dtype=float)
    y = np.array([p[1] for p in pts], dtype=float)
    if since_change and run.change is not None:
        keep = x >= run.change
        x, y = x[keep] - run.change, y[keep]
    return x, y


def _band(runs: list[RunInfo], *, since_change: bool) -> tuple[np.ndarray, ...]:
    """Eval steps common to all seeds, mean and std over seeds there."""
    series = [_evals(r, since_change=since_change) for r in runs]
    common = sorted(set.intersection(*[set(x.tolist()) for x, _ in series]))
    if not common:
        return np.array([]), np.array([]), np.array([])
    ys = np.stack([np.interp(common, x, y) for x, y in series])
    std = ys.std(0, ddof=1) if len(runs) > 1 else np.zeros(len(common))
    return np.array(common), ys.mean(0), std


def _slow_spans(run: RunInfo, offset: int) -> list[tuple[float, float]]:
    return [(a - offset, b - offset) for a, b in mode_spans(run.rows, "slow")]


def _by(runs: list[RunInfo], key: str) -> dict[Any, list[RunInfo]]:
    out: dict[Any, list[RunInfo]] = defaultdict(list)
    for r in runs:
        out[getattr(r, key)].append(r)
    return dict(sorted(out.items()))


def _color(name: Any, names: list[Any]) -> str:
    """One colour per gravity or agent, the same in every panel of a figure."""
    import matplotlib.pyplot as plt

    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return colors[sorted(names).index(name) % len(colors)]


def _curves(
    ax: Any,
    runs: list[RunInfo],
    *,
    by: str,
    since: bool,
    style: str = "-",
    names: list[Any] | None = None,
    shade: bool = True,
) -> None:
    names = names or sorted({getattr(r, by) for r in runs})
    for name, group in _by(runs, by).items():
        x, m, s = _band(group, since_change=since)
        if not len(x):
            continue
        label = f"g = {name:g}" if by == "gravity" else str(name)
        c = _color(name, names)
        ax.plot(x, m, style, color=c, label=f"{label} (n={len(group)})")
        ax.fill_between(x, m - 2 * s, m + 2 * s, color=c, alpha=0.15, linewidth=0)
    fast_slow = [r for r in runs if r.cfg.agent.kind == "fast_slow"]
    if fast_slow and shade:
        offset = (fast_slow[0].change or 0) if since else 0
        for j, (a, b) in enumerate(_slow_spans(fast_slow[0], offset)):
            ax.axvspan(
                a, b, color="tab:orange", alpha=0.08, label="planner acts" if j == 0 else None
            )


# ------------------------------------------------------------------------ scores
def _scores(run: RunInfo, figure: int) -> dict[str, float]:
    x, y = _evals(run, since_change=figure in (6, 7))
    if figure == 5:
        early = y[x <= 0.3 * run.cfg.agent.total_steps]
        return {
            "early": float(early.mean()) if len(early) else math.nan,
            "final": float(y[-3:].mean()),
        }
    after = y[x > 0]
    return {
        "first": float(after[0]) if len(after) else math.nan,
        "window": float(after.mean()) if len(after) else math.nan,
    }


def _table(runs: list[RunInfo], figure: int) -> list[dict[str, Any]]:
    rows = []
    groups: dict[tuple[str, float], list[RunInfo]] = defaultdict(list)
    for r in runs:
        groups[(r.agent, r.gravity)].append(r)
    for (agent, grav), group in sorted(groups.items()):
        per_seed = [_scores(r, figure) for r in group]
        row: dict[str, Any] = {"agent": agent, "gravity": grav, "seeds": len(group)}
        for k in per_seed[0]:
            vals = [s[k] for s in per_seed if not math.isnan(s[k])]
            if vals:
                a = aggregate(vals)
                row[k] = {"iqm": a.iqm, "low": a.low, "high": a.high, "cell": a.cell()}
        rows.append(row)
    return rows


def _model_error_table(runs: list[RunInfo]) -> list[dict[str, Any]]:
    rows = []
    data = [r.model_error_data() for r in runs]
    for source in ("sac", "random"):
        row: dict[str, Any] = {
            "agent": f"{source} actions",
            "gravity": runs[0].gravity,
            "seeds": len(data),
        }
        for stat, fn in (
            ("rmse", np.mean),
            ("abs_bias", lambda v: np.mean(np.abs(v))),
            ("reward_bias", lambda v: v[-1]),
        ):
            key = "bias" if stat != "rmse" else "rmse"
            vals = [float(fn(np.array(d["sources"][source][key]))) for d in data]
            a = aggregate(vals)
            row[stat] = {"iqm": a.iqm, "low": a.low, "high": a.high, "cell": a.cell(3)}
        rows.append(row)
    return rows


def _markdown(rows: list[dict[str, Any]]) -> str:
    cols = [k for k in rows[0] if k not in ("agent", "gravity", "seeds")]
    head = "| agent | gravity | seeds | " + " | ".join(f"{c} (IQM [95% CI])" for c in cols) + " |"
    lines = [head, "|" + "---|" * (3 + len(cols))]
    for r in rows:
        cells = [r[c]["cell"] if c in r else "—" for c in cols]
        lines.append(
            f"| {r['agent']} | {r['gravity']:g} | {r['seeds']} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------ figures
def plot_figure(
    paths: Sequence[str | Path],
    figure: int,
    out: str | Path = "plots",
    *,
    echo: Callable[[str], object] = print,
    save_data: str | Path | None = None,
    from_data: str | Path | None = None,
    name: str | None = None,
    reference: str | Path | None = None,
) -> dict[str, Any]:
    """Make one of the paper's figures and its table from run directories (or a CSV).

    Args:
        paths: Run directories, or directories of runs (a sweep's); ignored with
            ``from_data``.
        figure: 5, 6, 7 or 8.
        out: Directory for ``<name>.png``, ``.pdf``, ``.md`` and ``.json``.
        echo: Where notes go.
        save_data: Also write the runs' evaluations there as CSV
            (:func:`fastslow.experiments.data.write_data`).
        from_data: Plot from such a CSV instead of run directories.
        name: The files' and data set's name (default ``fig<figure>``; e.g. ``sac50k``).
        reference: A peer's evaluations to draw beside ours, Fig. 5 only
            (:mod:`fastslow.experiments.reference`): a dashed curve and a table row per
            label.

    Returns:
        ``{"files": [...], "table": rows, "markdown": str}``.

    Raises:
        PlotError: If the runs cannot make the figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fastslow.experiments.data import read_data, write_data

    name = name or f"fig{figure}"
    if reference is not None and figure != 5:
        raise PlotError(f"--reference draws learning curves: Fig. 5 only, not Fig. {figure}")
    try:
        peers = read_reference(reference) if reference is not None else []
    except ReferenceError as exc:
        raise PlotError(str(exc)) from None
    if from_data is not None:
        runs = read_data(from_data)
        kinds = {r.cfg.agent.kind for r in runs} - FIGURE_KINDS[figure]
        if kinds:
            raise PlotError(f"{from_data}: holds agent kinds {sorted(kinds)}, not Fig. {figure}'s")
    else:
        runs = collect_runs(paths, figure, echo=echo)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = runs[0].cfg.env.name
    steps = runs[0].cfg.env.max_episode_steps
    if figure == 5:
        fig, ax = plt.subplots(figsize=(7, 4))
        _curves(ax, runs, by="agent", since=False)
        for i, peer in enumerate(peers):
            x, m, sd = peer.band()
            c = ("black", "dimgray", "darkgray")[i % 3]
            ax.plot(x, m, "--", color=c, label=f"{peer.label} (n={len(peer.steps)})")
            ax.fill_between(x, m - 2 * sd, m + 2 * sd, color=c, alpha=0.1, linewidth=0)
        ax.set_xlabel("real steps")
        ax.set_ylabel(f"eval return ({steps}-step episode)")
        ax.set_title(f"Fig. 5: {env}, standard gravity (mean ± 2σ over seeds)")
        ax.legend(fontsize=8)
    elif figure in (6, 7):
        gravities = sorted({r.gravity for r in runs})
        if figure == 6:
            fig, axes = plt.subplots(
                1,
                len(gravities),
                figsize=(max(7.0, 4.5 * len(gravities)), 4),
                squeeze=False,
                sharey=True,
            )
            agents = sorted({r.agent for r in runs})
            for ax, g in zip(axes[0], gravities, strict=True):
                group = [r for r in runs if r.gravity == g]
                # every Fig. 6 planner acts for the whole window: nothing to shade
                _curves(ax, group, by="agent", since=True, names=agents, shade=False)
                ax.set_title(f"g = {g:g} m/s²")
                ax.set_xlabel("real steps since the change")
                ax.legend(fontsize=7)
        else:
            agents = sorted({r.agent for r in runs})
            fig, axes = plt.subplots(
                1, len(agents), figsize=(6 * len(agents), 4), squeeze=False, sharey=True
            )
            for ax, a in zip(axes[0], agents, strict=True):
                style = "-" if "combined" in a else ":"
                _curves(
                    ax,
                    [r for r in runs if r.agent == a],
                    by="gravity",
                    since=True,
                    style=style,
                    names=gravities,
                )
                ax.set_title(a)
                ax.set_xlabel("real steps since the change")
                ax.legend(fontsize=7)
        axes[0][0].set_ylabel(f"eval return ({steps}-step episode)")
        fig.suptitle(f"Fig. {figure}: {env} after a gravity change (mean ± 2σ over seeds)")
    else:
        data = [r.model_error_data() for r in runs]
        dims = data[0]["dims"]
        fig, axes = plt.subplots(2, 1, figsize=(max(7, 0.5 * len(dims)), 6), sharex=True)
        xs = np.arange(len(dims))
        for i, source in enumerate(("sac", "random")):
            for ax, stat in zip(axes, ("rmse", "bias"), strict=True):
                v = np.array([d["sources"][source][stat] for d in data])
                err = 2 * v.std(0, ddof=1) if len(v) > 1 else None
                ax.bar(xs + 0.4 * i, v.mean(0), 0.4, yerr=err, label=f"{source} actions")
        axes[0].set_ylabel("one-step RMSE")
        axes[1].set_ylabel("bias (model − real)")
        axes[1].axhline(0, color="black", linewidth=0.5)
        axes[1].set_xticks(xs + 0.2, dims, rotation=45)
        axes[0].legend()
        fig.suptitle(f"Fig. 8: {env} model error by action source (mean ± 2σ over seeds)")
    fig.tight_layout()
    files = []
    for ext in ("png", "pdf"):
        path = out / f"{name}.{ext}"
        fig.savefig(path, metadata={"CreationDate": None} if ext == "pdf" else None)
        files.append(path)
    plt.close(fig)
    table = _model_error_table(runs) if figure == 8 else _table(runs, figure)
    table += [peer.row(runs[0].gravity) for peer in peers]
    md = _markdown(table)
    (out / f"{name}.md").write_text(md, encoding="utf-8")
    (out / f"{name}.json").write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
    files += [out / f"{name}.md", out / f"{name}.json"]
    if save_data is not None:
        files.append(write_data(runs, figure, save_data, name=name))
    return {"files": files, "table": table, "markdown": md}
