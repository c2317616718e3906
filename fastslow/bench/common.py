"""Timing helpers and the result format of ``fastslow bench``.

Every entry compares ours against a baseline measured in the same process, right
after ours, and reports the ratio (> 1 means ours is better), so a noisy, shared
machine moves both numbers together.
"""

from __future__ import annotations

import datetime
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import torch

from fastslow.experiments.rundir import host_info, source_commit

__all__ = ["Result", "machine_info", "matmul_gflops", "per_second", "seconds"]


@dataclass
class Result:
    """One benchmark entry.

    Attributes:
        name: ``group/name``, e.g. ``model/forward``.
        unit: Unit of ``ours`` and ``baseline`` (e.g. ``samples/s``).
        ours: Our figure.
        baseline: The baseline's figure, same unit.
        baseline_name: What the baseline is.
        ratio: Better-is-bigger ratio of ours to the baseline; ``None`` where a ratio
            means nothing (a return at or below zero).
        note: Anything a reader needs to read the figures.
        profile: For end-to-end entries, the share of wall clock per part of the loop.
        measured: The raw figures of this run that ``ours``, ``baseline`` and ``ratio``
            come from where they are more than two timings (returns, FLOP counts), so
            a reader or a test can recompute them.
        failed: The entry could not measure what it names (e.g. no configuration
            reached the target quality); then ``ratio`` is ``None`` and ``note`` says
            what was reached instead.
    """

    name: str
    unit: str
    ours: float
    baseline: float
    baseline_name: str
    ratio: float | None
    note: str = ""
    profile: dict[str, float] | None = None
    measured: dict[str, float] | None = None
    failed: bool = False

    def __post_init__(self) -> None:
        if self.failed and self.ratio is not None:
            raise ValueError(f"Result {self.name}: a failed entry has no ratio")

    def as_dict(self) -> dict[str, object]:
        """Plain data for JSON.

        ``profile`` and ``measured`` appear only where there is one, ``failed`` only
        where it is true.
        """
        data = asdict(self)
        for key in ("profile", "measured"):
            if data[key] is None:
                del data[key]
        if not data["failed"]:
            del data["failed"]
        return data


def machine_info() -> dict[str, object]:
    """Date, source (``{commit, dirty}``), cores, torch, threads, device and host of this run.

    The host is :func:`~fastslow.experiments.rundir.host_info`: the CPU, torch's kernel
    level and the ``ATEN_CPU_CAPABILITY`` override, if any.
    """
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "source": source_commit(),
        "cores": os.cpu_count(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "device": "cpu",
        **host_info(),
    }


def seconds(fn: Callable[[], object], *, repeat: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` over ``repeat`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    times.sort()
    return times[len(times) // 2]


def per_second(work: float, fn: Callable[[], object], **kw: int) -> float:
    """``work`` units divided by the median time of ``fn``."""
    return work / seconds(fn, **kw)


def matmul_gflops(n: int = 2048, dtype: torch.dtype = torch.float32, repeat: int = 7) -> float:
    """The machine's dense matmul rate in GFLOP/s: the ceiling for model-heavy loops.

    The best of ``repeat`` timings: a ceiling, so the least-disturbed run counts.
    """
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    a @ b
    best = min(_once(lambda: a @ b) for _ in range(repeat))
    return 2 * n**3 / best / 1e9


def _once(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start
