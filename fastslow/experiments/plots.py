"""Plots of one run: the learning curve with the acting system and the dynamics."""

from __future__ import annotations

from pathlib import Path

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


def plot_run(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Eval return over real steps, slow-mode spans shaded, gravity on a second axis.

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
    evals = [r for r in rows if "eval/return_mean" in r]
    fig, ax = plt.subplots(figsize=(8, 4))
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
    ax.set_title(run_dir.name)
    ax.legend(loc="lower right")
    fig.tight_layout()
    path = Path(out) if out is not None else run_dir / "curve.png"
    fig.savefig(path)
    plt.close(fig)
    return path
