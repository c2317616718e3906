"""Aggregate statistics over seeds: interquartile mean and bootstrap confidence intervals.

The interquartile mean (IQM: the mean of the middle 50 % of the scores) and a 95 %
percentile-bootstrap interval are what Agarwal et al. (2021, "Deep RL at the edge of the
statistical precipice", the ``rliable`` library) recommend for few-seed RL results. We
compute them with :func:`scipy.stats.trim_mean` and :func:`scipy.stats.bootstrap`
rather than depend on ``rliable``, which pulls ``arch`` and ``statsmodels`` for these two
functions. With fewer than four scores the IQM trims nothing and equals the mean.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Aggregate", "aggregate", "iqm"]


def iqm(scores: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean after trimming 25 % at each end.

    Examples:
        >>> iqm([1.0, 2.0, 3.0, 100.0])
        2.5
    """
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(scores, dtype=float), 0.25))


@dataclass(frozen=True)
class Aggregate:
    """IQM, mean and 95 % bootstrap CI of the IQM over ``n`` scores."""

    n: int
    iqm: float
    mean: float
    low: float
    high: float

    def cell(self, digits: int = 1) -> str:
        """``IQM [low, high]`` for a table (the CI left out for a single score)."""
        if self.n < 2:
            return f"{self.iqm:.{digits}f}"
        return f"{self.iqm:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def aggregate(
    scores: Sequence[float] | np.ndarray, *, resamples: int = 2000, seed: int = 0
) -> Aggregate:
    """IQM of ``scores`` with a 95 % percentile-bootstrap interval (seeded, reproducible).

    Examples:
        >>> a = aggregate([10.0, 12.0, 11.0, 50.0])
        >>> a.iqm, a.n
        (11.5, 4)
        >>> a.low <= a.iqm <= a.high
        True
    """
    x = np.asarray(scores, dtype=float)
    if x.size == 0:
        raise ValueError("aggregate: no scores")
    centre = iqm(x)
    if x.size < 2 or np.all(x == x[0]):
        return Aggregate(int(x.size), centre, float(x.mean()), centre, centre)
    from scipy.stats import bootstrap

    res = bootstrap(
        (x,),
        lambda s, axis=-1: _iqm_axis(s, axis),
        n_resamples=resamples,
        confidence_level=0.95,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return Aggregate(int(x.size), centre, float(x.mean()), float(ci.low), float(ci.high))


def _iqm_axis(samples: np.ndarray, axis: int) -> np.ndarray:
    from scipy.stats import trim_mean

    return trim_mean(samples, 0.25, axis=axis)
