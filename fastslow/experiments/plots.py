"""Plots of one run: the learning curve with the acting system and the dynamics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fastslow.experiments.rundir import read_metrics

__all__ = ["plot_run"]


def mode_spans(rows: list[dict], mode: str) -> list[tuple[int, int]]:
    """``[start, end)`` step ranges in which ``agent/mode == mode``."""
    spans, start, prev = [], None, 0
    for r in rows:
        if "agent/mode" not in r:
            continue
        if r["agent/mode"] == mode and start is None:
            start = prev
        elif r["agent/mode"] != mode and start is not None:
            spans.append((start, prev))
            start = None
        prev = r["step"]
    if start is not None:
        spans.append((start, prev))
    return spans


def _draw(ax: Any, rows: list[dict], since: int | None = None) -> None:
    """One panel: eval return (± 2σ), slow spans shaded, gravity on a second axis."""
    if since is not None:
        rows = [r for r in rows if r.get("step", 0) >= since]
    evals = [r for r in rows if "eval/return_mean" in r]
    if evals:
        xs = [r["step"] for r in evals]
        mean = [r["eval/return_mean"] for r in evals]
        std = [r.get("eval/return_std", 0.0) for r in evals]
        ax.plot(xs, mean, marker="o", color="tab:blue", label="eval return")
        ax.fill_between(
            xs,
            [m - 2 * s for m, s in zip(mean, std, strict=True)],
            [m + 2 * s for m, s in zip(mean, std, strict=True)],
            color="tab:blue",
            alpha=0.15,
            label="± 2σ over episodes",
        )
    for i, (a, b) in enumerate(mode_spans(rows, "slow")):
        ax.axvspan(a, b, color="tab:orange", alpha=0.2, label="slow (planner)" if i == 0 else None)
    grav = [(r["step"], r["env/gravity"]) for r in rows if "env/gravity" in r]
    if grav and len({g for _, g in grav}) > 1:
        ax2 = ax.twinx()
        ax2.step(
            [s for s, _ in grav],
            [g for _, g in grav],
            where="post",
            color="gray",
            linestyle="--",
            label="gravity",
        )
        ax2.set_ylabel("gravity (m/s²)")
    ax.set_xlabel("real steps")
    ax.set_ylabel("return (250-step episode)" if evals else "")
    ax.legend(loc="lower right")


def plot_run(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Eval return over real steps, slow-mode spans shaded, gravity on a second axis.

    A run that started from another (``run.init_from``) gets a second panel: its own
    steps, from the step it started at (the pretraining's last evaluation) on.

    Args:
        run_dir: The run directory.
        out: Where to write; default ``<run_dir>/curve.png``.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    rows = read_metrics(run_dir)
    status = run_dir / "run.json"
    init = json.loads(status.read_text()).get("init_from") if status.is_file() else None
    if init:
        fig, (ax, zoom) = plt.subplots(1, 2, figsize=(12, 4), width_ratios=[1, 1.4])
        _draw(ax, rows)
        ax.axvline(init["step"], color="black", linewidth=0.8)
        ax.set_title(f"{run_dir.name}: from the pretraining on")
        _draw(zoom, rows, since=init["step"])
        zoom.set_title(f"this run (from step {init['step']:,})")
    else:
        fig, ax = plt.subplots(figsize=(8, 4))
        _draw(ax, rows)
        ax.set_title(run_dir.name)
    fig.tight_layout()
    path = Path(out) if out is not None else run_dir / "curve.png"
    fig.savefig(path)
    plt.close(fig)
    return path
