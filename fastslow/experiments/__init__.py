"""Running experiments: run directories, metrics, progress, checkpoints, the runner."""

from fastslow.experiments.checkpoint import CheckpointError, CheckpointStore
from fastslow.experiments.checkpointer import Checkpointer
from fastslow.experiments.context import RunContext
from fastslow.experiments.progress import Progress
from fastslow.experiments.rundir import MetricsLogger, RunDir, cut_metrics, read_metrics
from fastslow.experiments.runner import (
    NonFiniteLossError,
    RunError,
    RunResult,
    resume_experiment,
    run_experiment,
)

__all__ = [
    "CheckpointError",
    "CheckpointStore",
    "Checkpointer",
    "MetricsLogger",
    "NonFiniteLossError",
    "Progress",
    "RunContext",
    "RunDir",
    "RunError",
    "RunResult",
    "cut_metrics",
    "read_metrics",
    "resume_experiment",
    "run_experiment",
]
