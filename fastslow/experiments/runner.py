"""Run one recipe: make the run directory, seed, log, call the agent loop, record the end."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import torch

from fastslow.config import Config
from fastslow.experiments.context import RunContext
from fastslow.experiments.progress import Progress
from fastslow.experiments.rundir import MetricsLogger, RunDir
from fastslow.seeding import seed_everything

__all__ = ["RunResult", "default_run_name", "run_experiment"]


@dataclass
class RunResult:
    """What a finished run leaves: its directory and summary metrics."""

    run_dir: RunDir
    summary: dict[str, Any]


def default_run_name(cfg: Config, recipe: str | None) -> str:
    """``<recipe stem>-s<seed>-<YYYYmmdd-HHMMSS>``, or ``logging.run_name`` if set."""
    if cfg.logging.run_name:
        return cfg.logging.run_name
    stem = Path(recipe).stem if recipe else "run"
    return f"{stem}-s{cfg.run.seed}-{datetime.now().strftime('%Y%m%d-%H%M%S-%f')[:-3]}"


def run_experiment(
    cfg: Config,
    *,
    recipe: str | None = None,
    overrides: list[str] | None = None,
    progress: bool | None = None,
) -> RunResult:
    """Run the agent a config names, recording everything in a new run directory.

    A ``KeyboardInterrupt`` (Ctrl-C) marks the run ``interrupted``, closes the metrics
    file (every line already written stays readable) and is re-raised; any other error
    marks it ``failed``.

    Args:
        cfg: The resolved config.
        recipe: The recipe path, recorded in ``run.json`` and used for the run name.
        overrides: The overrides applied, recorded in ``run.json``.
        progress: Show the progress bar; ``None`` follows ``logging.progress``.

    Returns:
        The run directory and the agent's summary metrics.
    """
    from fastslow.agents import AGENTS

    late = [s.at_step for s in cfg.env.shifts if s.at_step >= cfg.agent.total_steps]
    if late:
        warnings.warn(
            f"env.shifts at steps {late} lie beyond agent.total_steps "
            f"({cfg.agent.total_steps}) and will not happen",
            stacklevel=2,
        )

    run_dir = RunDir.create(
        cfg, name=default_run_name(cfg, recipe), recipe=recipe, overrides=overrides
    )
    if cfg.run.threads is not None:
        torch.set_num_threads(cfg.run.threads)
    seed_everything(cfg.run.seed)
    group = Path(recipe).stem if recipe else None
    logger = MetricsLogger(
        run_dir, cfg.logging.wandb, config=cfg, name=run_dir.path.name, group=group
    )
    bar = Progress(
        cfg.agent.total_steps, enabled=cfg.logging.progress if progress is None else progress
    )
    ctx = RunContext(cfg=cfg, run_dir=run_dir, logger=logger, progress=bar)
    status = "failed"
    summary: dict[str, Any] = {}
    try:
        summary = AGENTS[cfg.agent.kind](ctx)
        status = "finished"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        bar.close()
        logger.close()
        run_dir.finish(status, steps=bar.n, summary=summary)
    try:
        from fastslow.experiments.plots import plot_run

        plot_run(run_dir.path)
    except Exception as exc:  # a plot must never cost the run
        warnings.warn(f"could not plot {run_dir.path}: {exc}", stacklevel=2)
    return RunResult(run_dir=run_dir, summary=summary)
