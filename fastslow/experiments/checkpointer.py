"""When an agent loop saves and restores its state: the :class:`Checkpointer`.

An agent loop names its stateful parts once (a dict of objects with ``state_dict`` /
``load_state_dict``, generators and dataclasses) and calls two methods:

* :meth:`Checkpointer.start` to build its collector: on resume, every part gets its
  saved state back, in the order that makes the resumed run bit-identical (see there);
* :meth:`Checkpointer.after_batch` at the end of every iteration: saves when
  ``checkpoint.every`` steps have passed (at the end of that episode), at the end of
  the run, and when Ctrl-C asked the run to stop.

A checkpoint taken where a collector batch ends an episode (always, for the paper's
envs, whose episodes are exactly one batch) resumes to the bit-identical run on CPU; one
taken mid-episode (possible only with envs that terminate early) resumes at a fresh
episode and says so in a warning.
"""

from __future__ import annotations

import random
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from fastslow import keys
from fastslow.config import CheckpointConfig
from fastslow.experiments.checkpoint import (
    CheckpointStore,
    load_into,
    rng_state,
    set_rng_state,
    state_of,
)
from fastslow.experiments.pretrained import Pretrained, init_parts
from fastslow.experiments.progress import Progress
from fastslow.experiments.rundir import MetricsLogger, RunDir

__all__ = ["Checkpointer"]

FORMAT = 1

#: What a loop's collector factory builds: a collector, or ``None`` (a probe has none).
C = TypeVar("C", bound="Collector | None")


class Checkpointer:
    """Saves an agent loop's parts on schedule; restores them on resume.

    Parts named in :attr:`BEFORE_COLLECTOR` (``envs``) are restored before the collector
    is built, all others after it.

    Args:
        run_dir: The run's directory (checkpoints go to ``<run>/checkpoints``).
        cfg: The ``checkpoint`` section of the recipe.
        total_steps: ``agent.total_steps`` (the end of the run is always saved).
        logger: The metrics logger (its file length and clock are saved).
        progress: The progress bar (for messages).
        saved: A checkpoint payload to resume from; ``None`` for a fresh run.
        reseed: Non-zero after a rollback: the global RNGs are re-seeded with it after
            the restore, so that the retried stretch draws different randomness.
        init: A pretraining run's checkpoint to start a fresh run from
            (``run.init_from``; see :mod:`fastslow.experiments.pretrained`).

    Examples:
        >>> import tempfile, torch
        >>> from fastslow.config import CheckpointConfig, Config
        >>> rd = RunDir.create(Config(), root=tempfile.mkdtemp(), name="demo")
        >>> ck = Checkpointer(rd, CheckpointConfig(every=0), total_steps=10,
        ...                   logger=MetricsLogger(rd), progress=Progress(10, enabled=False))
        >>> gen = torch.Generator().manual_seed(0)
        >>> path = ck.save(10, {"gen": gen})
        >>> path.name, ck.store.load_latest()["step"]
        ('ckpt-000000010.pt', 10)
    """

    BEFORE_COLLECTOR = frozenset({"envs"})

    def __init__(
        self,
        run_dir: RunDir,
        cfg: CheckpointConfig,
        *,
        total_steps: int,
        logger: MetricsLogger,
        progress: Progress,
        saved: dict[str, Any] | None = None,
        reseed: int = 0,
        init: Pretrained | None = None,
    ) -> None:
        self.run_dir, self.cfg, self.total_steps = run_dir, cfg, total_steps
        self.logger, self.progress = logger, progress
        self.store = CheckpointStore(run_dir.path / "checkpoints", keep=cfg.keep)
        self.saved, self.reseed = saved, reseed
        self.init = None if saved else init
        self.stop_requested = False
        self.last_step: int | None = saved["step"] if saved else None
        start = saved["step"] if saved else (init.step if init else 0)
        self.next_due = self._after(start)

    def _after(self, step: int) -> int | None:
        every = self.cfg.every
        return None if every == 0 else (step // every + 1) * every

    # ---------------------------------------------------------------------- restoring
    @property
    def resuming(self) -> bool:
        """Whether this loop starts from a checkpoint."""
        return self.saved is not None

    def start(self, parts: Mapping[str, Any], make_collector: Callable[[], C]) -> C:
        """Build the loop's collector; on resume, restore every part around it.

        The order matters for a bit-identical resume: the ``envs`` part first (its
        reset RNG rewound, so the collector's first reset starts the episode the killed
        run was about to start), then the collector (whose construction may call the
        policy once, drawing from the planner's and the global RNGs), then every other
        part, the collector's frame count and, last, the global RNGs.

        Args:
            parts: The loop's stateful parts by name.
            make_collector: Builds the collector (a probe's returns ``None``).

        Returns:
            The collector.

        Raises:
            KeyError: If the checkpoint lacks a part (it was written by another agent).
        """
        saved = self.saved
        if saved is None and self.init is not None:
            return self._start_from(self.init, parts, make_collector)
        if saved is None:
            return make_collector()
        missing = [n for n in parts if n not in saved["parts"]]
        if missing:
            raise KeyError(
                f"checkpoint at step {saved['step']} has no {missing}; it was written "
                f"by another agent (it holds {sorted(saved['parts'])})"
            )
        first = [n for n in parts if n in self.BEFORE_COLLECTOR]
        for name in first:
            load_into(parts[name], saved["parts"][name])
        collector = make_collector()
        for name, obj in parts.items():
            if name not in first:
                load_into(obj, saved["parts"][name])
        if collector is not None:  # a probe has none
            collector.load_state_dict(saved["collector"], strict=False)
        set_rng_state(saved["rng"])
        if self.reseed:
            seed = int(torch.randint(2**31 - 1, ())) + 7919 * self.reseed
            torch.manual_seed(seed)
            np.random.seed(seed % 2**32)
            random.seed(seed)
        if not saved["boundary"]:
            warnings.warn(
                f"the checkpoint at step {saved['step']} was taken mid-episode; the "
                "resumed run starts a fresh episode there (not bit-identical to an "
                "uninterrupted run)",
                stacklevel=2,
            )
        self.saved = None  # the payload's tensors are no longer needed
        return collector

    def _start_from(
        self,
        pre: Pretrained,
        parts: Mapping[str, Any],
        make_collector: Callable[[], C],
    ) -> C:
        first = {n: parts[n] for n in parts if n in self.BEFORE_COLLECTOR}
        init_parts(first, pre)
        collector = make_collector()
        init_parts({n: p for n, p in parts.items() if n not in first}, pre)
        if collector is not None:
            collector.load_state_dict(pre.payload["collector"], strict=False)
        self.init = None
        return collector

    # ------------------------------------------------------------------------ saving
    def after_batch(
        self, step: int, batch: TensorDictBase, parts: Mapping[str, Any], collector: Collector
    ) -> None:
        """Save if due, at the end of the run, or on a stop request (then stop).

        Raises:
            KeyboardInterrupt: After saving, when Ctrl-C asked the run to stop.
        """
        due = self.next_due is not None and step >= self.next_due
        if due or step >= self.total_steps or self.stop_requested:
            boundary = bool(batch[keys.NEXT, keys.DONE].reshape(-1)[-1])
            try:
                self.save(step, parts, collector, boundary=boundary)
            except OSError as exc:
                warnings.warn(
                    f"checkpoint at step {step} could not be written ({exc}); the last good "
                    f"one (step {self.last_step}) is kept and the run goes on",
                    stacklevel=2,
                )
            self.next_due = self._after(step)
        if self.stop_requested:
            raise KeyboardInterrupt

    def save(
        self,
        step: int,
        parts: Mapping[str, Any],
        collector: Collector | None = None,
        *,
        boundary: bool = True,
    ) -> Path:
        """Write a checkpoint of ``parts`` at ``step`` now; returns its path."""
        frames: dict[str, Any] = {}
        if collector is not None:
            full = collector.state_dict()
            frames = {k: full[k] for k in ("frames", "iter")}
        payload = {
            "format": FORMAT,
            "step": int(step),
            "boundary": boundary,
            "parts": {name: state_of(obj) for name, obj in parts.items()},
            "collector": frames,
            "rng": rng_state(),
            "metrics_bytes": self.logger.tell(),
            "elapsed": self.logger.elapsed,
        }
        path = self.store.save(step, payload)
        self.last_step = step
        self.run_dir.update_status(checkpoint_step=step, checkpoint=path.name)
        return path
