"""What an agent loop gets from the runner: config, run dir, logger, progress, checkpoints."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from fastslow.config import Config
from fastslow.experiments.checkpointer import Checkpointer
from fastslow.experiments.progress import Progress
from fastslow.experiments.rundir import MetricsLogger, RunDir

__all__ = ["RunContext"]


@dataclass
class RunContext:
    """The plumbing an agent loop uses, kept out of the algorithm's way.

    Attributes:
        cfg: The resolved config.
        run_dir: The run's directory.
        logger: Metrics file (and W&B).
        progress: The progress bar.
        checkpoints: Saves the loop's state on schedule and restores it on resume.
    """

    cfg: Config
    run_dir: RunDir
    logger: MetricsLogger
    progress: Progress
    checkpoints: Checkpointer

    @property
    def device(self) -> torch.device:
        """The torch device of the run."""
        return torch.device(self.cfg.run.device)
