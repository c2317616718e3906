"""Running experiments: run directories, metrics, progress, the runner."""

from fastslow.experiments.context import RunContext
from fastslow.experiments.progress import Progress
from fastslow.experiments.rundir import MetricsLogger, RunDir, read_metrics
from fastslow.experiments.runner import RunResult, run_experiment

__all__ = [
    "MetricsLogger",
    "Progress",
    "RunContext",
    "RunDir",
    "RunResult",
    "read_metrics",
    "run_experiment",
]
