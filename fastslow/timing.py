"""Cumulative wall-clock timings by name: where a run's hours go."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

__all__ = ["Stopwatch"]


class Stopwatch:
    """Adds the seconds spent in named blocks to ``time/<name>_s``.

    An agent times its steps (model fit, rollouts, SAC updates) on the stopwatch it is
    given; the runner shares the same one, so one metrics line holds every timing.

    Args:
        names: Timings that start at zero (others appear when first timed).

    Examples:
        >>> watch = Stopwatch(["collect"])
        >>> with watch.timed("model_fit"):
        ...     pass
        >>> sorted(watch.timing)
        ['time/collect_s', 'time/model_fit_s']
    """

    def __init__(self, names: Iterable[str] = ()) -> None:
        self.timing: dict[str, float] = {f"time/{n}_s": 0.0 for n in names}

    def add(self, name: str, seconds: float) -> None:
        """Add ``seconds`` to ``time/<name>_s``."""
        key = f"time/{name}_s"
        self.timing[key] = self.timing.get(key, 0.0) + seconds

    @contextmanager
    def timed(self, name: str) -> Iterator[None]:
        """Add the time spent in the block to ``time/<name>_s``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - start)
