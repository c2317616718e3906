"""Run one recipe: make (or reopen) the run directory, seed, log, call the agent loop.

:func:`run_experiment` starts a new run; :func:`resume_experiment` continues one from
its last good checkpoint. Both record the end in ``run.json`` and plot the learning
curve. Ctrl-C asks the loop to finish its episode and save a checkpoint (a second Ctrl-C
stops at once); a non-finite loss stops the run with a message naming the component and
the step, or rolls back to the last checkpoint when ``checkpoint.on_nan: rollback``.
"""

from __future__ import annotations

import json
import signal
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch

from fastslow.config import Config, load_config
from fastslow.experiments.checkpoint import CheckpointError, CheckpointStore
from fastslow.experiments.checkpointer import FORMAT, Checkpointer
from fastslow.experiments.context import RunContext
from fastslow.experiments.pretrained import Pretrained, check_compatible, load_pretrained
from fastslow.experiments.progress import Progress
from fastslow.experiments.rundir import MetricsLogger, RunDir, cut_metrics, host_info, source_commit
from fastslow.seeding import seed_everything
from fastslow.timing import Stopwatch

__all__ = [
    "NonFiniteLossError",
    "RunError",
    "RunResult",
    "default_run_name",
    "resume_experiment",
    "run_experiment",
]

#: The only override a resume accepts: a longer (or shorter) budget.
RESUME_OVERRIDES = ("agent.total_steps",)


class RunError(RuntimeError):
    """A run that cannot start or go on; the message is one line for the CLI."""


class NonFiniteLossError(RunError):
    """A non-finite model or SAC loss stopped the run (no rollback left or configured)."""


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

    A ``KeyboardInterrupt`` (Ctrl-C) marks the run ``interrupted`` after a final
    checkpoint, closes the metrics file (every line already written stays readable) and
    is re-raised; any other error marks it ``failed``.

    Args:
        cfg: The resolved config.
        recipe: The recipe path, recorded in ``run.json`` and used for the run name.
        overrides: The overrides applied, recorded in ``run.json``.
        progress: Show the progress bar; ``None`` follows ``logging.progress``.

    Returns:
        The run directory and the agent's summary metrics.

    Raises:
        RunError: If a non-finite loss stopped the run.
        fastslow.experiments.pretrained.InitError: If ``run.init_from`` names no usable
            checkpoint (nothing is written then).
    """
    late = [s.at_step for s in cfg.env.shifts if s.at_step >= cfg.agent.total_steps]
    if late:
        warnings.warn(
            f"env.shifts at steps {late} lie beyond agent.total_steps "
            f"({cfg.agent.total_steps}) and will not happen",
            stacklevel=2,
        )
    init = None
    if cfg.run.init_from is not None:  # read and check it before making the run dir
        init = load_pretrained(cfg.run.init_from, cfg.run.seed)
        check_compatible(cfg, init)
        early = [s.at_step for s in cfg.env.shifts if 0 < s.at_step < init.step]
        if early:
            warnings.warn(
                f"env.shifts at steps {early} lie before the step of run.init_from's "
                f"checkpoint ({init.step}); the run starts under the values in force there",
                stacklevel=2,
            )
    run_dir = RunDir.create(
        cfg, name=default_run_name(cfg, recipe), recipe=recipe, overrides=overrides
    )
    if init is not None:
        run_dir.update_status(init_from={"checkpoint": str(init.path), "step": init.step})
    return _execute(cfg, run_dir, recipe=recipe, progress=progress, init=init)


def resume_experiment(
    path: str | Path, *, overrides: list[str] | None = None, progress: bool | None = None
) -> RunResult:
    """Continue a run from its last good checkpoint.

    What the killed run logged after that checkpoint is set aside in
    ``metrics.discarded.jsonl`` and done again; on CPU the resumed run reaches the
    same metrics as an uninterrupted run with the same seed.

    Args:
        path: The run directory.
        overrides: Only ``agent.total_steps=N`` (to extend a run).
        progress: Show the progress bar; ``None`` follows ``logging.progress``.

    Returns:
        The run directory and the agent's summary metrics.

    Raises:
        RunError: If the directory is not a run, has no readable checkpoint, has
            nothing left to do, or an override other than ``agent.total_steps`` is given.
        fastslow.config.ConfigError: If the override is invalid.
    """
    run_dir = RunDir(path)
    config_path = run_dir.path / RunDir.CONFIG
    if not config_path.is_file():
        raise RunError(f"{run_dir.path}: not a run directory (no {RunDir.CONFIG})")
    overrides = list(overrides or [])
    bad = [o for o in overrides if o.split("=", 1)[0].strip() not in RESUME_OVERRIDES]
    if bad:
        raise RunError(
            f"--resume takes only {', '.join(RESUME_OVERRIDES)}=N as an override, got {bad}; "
            "a resumed run keeps the recipe it started with"
        )
    cfg = load_config(config_path, overrides)
    store = CheckpointStore(run_dir.path / "checkpoints", keep=cfg.checkpoint.keep)
    try:
        saved = store.load_latest()
    except CheckpointError as exc:
        raise RunError(f"cannot resume {run_dir.path}: {exc}") from exc
    if saved.get("format") != FORMAT:
        raise RunError(
            f"cannot resume {run_dir.path}: its checkpoint has format {saved.get('format')!r}; "
            f"this fastslow reads format {FORMAT}"
        )
    if saved["step"] >= cfg.agent.total_steps:
        raise RunError(
            f"{run_dir.path}: its last checkpoint is at step {saved['step']} and "
            f"agent.total_steps is {cfg.agent.total_steps}; nothing to resume "
            "(extend it with agent.total_steps=N)"
        )
    status = run_dir.read_status()
    if overrides:
        run_dir.write_config(cfg)
    moved = cut_metrics(run_dir, saved["metrics_bytes"])
    resumes = [
        *status.get("resumes", []),
        {
            "from_step": saved["step"],
            "at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "discarded_metrics_bytes": moved,
            "overrides": overrides,
            "source": source_commit(),
            "host": host_info(),
        },
    ]
    run_dir.update_status(status="running", resumes=resumes)
    return _execute(
        cfg,
        run_dir,
        recipe=status.get("recipe"),
        progress=progress,
        saved=saved,
        wandb_id=status.get("wandb_id"),
    )


@contextmanager
def _graceful_sigint(current: list[Checkpointer], bar: Progress) -> Iterator[None]:
    """First Ctrl-C: finish the episode, checkpoint, stop. Second: stop now."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        if not current or current[0].stop_requested:  # no loop yet, or the second Ctrl-C
            raise KeyboardInterrupt
        current[0].stop_requested = True
        bar.write(
            "Ctrl-C: finishing this episode, then saving a checkpoint "
            "(press Ctrl-C again to stop now)"
        )

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _execute(
    cfg: Config,
    run_dir: RunDir,
    *,
    recipe: str | None,
    progress: bool | None,
    saved: dict[str, Any] | None = None,
    wandb_id: str | None = None,
    init: Pretrained | None = None,
) -> RunResult:
    from fastslow.experiments.build import build_agent
    from fastslow.experiments.loop import RealEnvs, run_agent

    if cfg.run.threads is not None:
        torch.set_num_threads(cfg.run.threads)
    seed_everything(cfg.run.seed)
    group = Path(recipe).stem if recipe else None
    logger = MetricsLogger(
        run_dir,
        cfg.logging.wandb,
        config=cfg,
        name=run_dir.path.name,
        group=group,
        resume_id=wandb_id,
        elapsed=saved["elapsed"] if saved else (init.payload["elapsed"] if init else 0.0),
    )
    if init is not None:  # the pretraining run's curve, up to its checkpoint
        for line in init.metrics_prefix():
            logger.log_row(json.loads(line))
    start = saved["step"] if saved else (init.step if init else 0)
    bar = Progress(
        cfg.agent.total_steps,
        enabled=cfg.logging.progress if progress is None else progress,
        initial=start,
    )
    status, summary, rollbacks = "failed", {}, 0
    current: list[Checkpointer] = []
    try:
        with _graceful_sigint(current, bar):
            while True:
                ckpt = Checkpointer(
                    run_dir,
                    cfg.checkpoint,
                    total_steps=cfg.agent.total_steps,
                    logger=logger,
                    progress=bar,
                    saved=saved,
                    reseed=rollbacks,
                    init=init,
                )
                current[:] = [ckpt]
                ctx = RunContext(cfg, run_dir, logger, bar, ckpt)
                try:
                    envs = RealEnvs.make(cfg)
                    agent = build_agent(cfg, envs, Stopwatch())
                    summary = run_agent(ctx, envs, agent)
                    status = "finished"
                    break
                except FloatingPointError as exc:
                    where = f"{exc} (after real step {bar.n}, the last one logged)"
                    if (
                        cfg.checkpoint.on_nan != "rollback"
                        or rollbacks >= cfg.checkpoint.max_rollbacks
                        or not ckpt.store.files()
                    ):
                        raise NonFiniteLossError(f"run stopped: {where}") from exc
                    rollbacks += 1
                    saved = ckpt.store.load_latest()
                    warnings.warn(
                        f"{where}; rolling back to the checkpoint at step {saved['step']} "
                        f"with re-seeded randomness (rollback {rollbacks} of "
                        f"{cfg.checkpoint.max_rollbacks})",
                        stacklevel=2,
                    )
                    logger.rewind(saved["metrics_bytes"])
                    bar.rewind(saved["step"])
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        bar.close()
        logger.close()
        run_dir.finish(status, steps=bar.n, summary=summary, rollbacks=rollbacks)
    try:
        from fastslow.experiments.plots import plot_run

        plot_run(run_dir.path)
    except Exception as exc:  # a plot must never cost the run
        warnings.warn(f"could not plot {run_dir.path}: {exc}", stacklevel=2)
    return RunResult(run_dir=run_dir, summary=summary)
