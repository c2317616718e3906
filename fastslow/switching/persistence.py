"""A change detector on residual bias that persists over two episodes (experimental).

Beyond the paper. The residual-bias detector (:class:`~fastslow.switching.BiasDetector`)
runs a CUSUM per dimension on each episode's standardised, novelty-gated mean signed
residual ``u``. On the logged HalfCheetah runs it alarms after two episodes only where
they sum above about 14 (``drift`` 2, threshold 10), which the weaker gravity changes do
not reach, and its 10-episode reference makes ``u`` heavy-tailed
(``benchmarks/bias_separation.py``, ``docs/fast_slow.md``, "Within 500 steps").

This detector alarms at the end of an episode when, in some dimension, this episode's
``u`` and the previous scored episode's have the same sign and both exceed
``threshold`` in absolute value: a bias that *persists*. One episode alone never
alarms. After arming or an alarm the first decision has no previous episode, so a change
that starts there is flagged 500 steps after it at the earliest (two 250-step
episodes); a detector already deciding pairs the first episode after a change with the
one before it, and can flag it after one. Its reference is longer than the bias
detector's (30 scored episodes before the newest 5), which steadies the per-dimension
spread ``u`` is measured in. Replayed on the logged evidence, the two changes do
different things: the longer reference removes the false alarms, the rule flags more
changes within 500 steps (``benchmarks/results/persistence-replay-chosen.txt``, the
``bias/N`` and ``persistent 4.1/N`` columns).

It shares everything else with the bias detector: the evidence (gated mean residuals,
``gate``, ``min_share``), the sliding reference, the per-env state, the checkpoint, the
recalibration after an alarm, the warm start and the offline replay on the ``evidence``
watcher's logs (:meth:`update` reads only the episode's gated mean and share).

The defaults were chosen on the logged evidence of seeds 0-11 and written down before the
held-out seeds 12-14 ran (``benchmarks/results/persistence-prediction.txt``); what the
held-out runs gave is in ``docs/fast_slow.md``.
"""

from __future__ import annotations

from collections.abc import Sequence

from fastslow.models import GaussianEnsemble
from fastslow.switching.bias import BiasDetector, BiasState

__all__ = ["PersistenceDetector"]


class PersistenceDetector(BiasDetector):
    """Alarms where one dimension's standardised residual bias persists over two episodes.

    Writes ``change`` and ``change_score`` (this episode's largest persistent value: per
    dimension the smaller ``|u|`` of the two episodes where their signs agree, else 0)
    like the other detectors; per-env state; never alarms before ``model`` is set or
    while calibrating (the first ``calibration_episodes + lag`` scored episodes after
    arming or an alarm, and the first scored one after them).

    Args:
        model: The dynamics model (may be set later through :attr:`model`).
        calibration_episodes: Scored episodes that make the reference level.
        lag: The newest episodes kept out of the reference.
        gate: A transition counts where its novelty ratio is below this.
        min_share: Episodes with a smaller share of gated transitions are skipped.
        threshold: Both episodes' ``|u_d|`` must exceed this, with the same sign.

    Examples:
        >>> det = PersistenceDetector(calibration_episodes=4, lag=3, threshold=3.0)
        >>> quiet = [[0.1, 0.0], [-0.1, 0.1], [0.0, -0.1], [0.05, 0.0], [0.0, 0.05]]
        >>> any(det.update(m, share=1.0) for m in quiet + quiet[:3])  # the last decides
        False
        >>> [det.update(m, share=1.0) for m in ([5.0, 0.0], [0.0, 0.0])]  # a spike
        [False, False]
        >>> [det.update([-5.0, 0.0], share=1.0) for _ in range(2)]  # a persistent bias
        [False, True]
    """

    def __init__(
        self,
        model: GaussianEnsemble | None = None,
        *,
        calibration_episodes: int = 30,
        lag: int = 5,
        gate: float = 1.0,
        min_share: float = 0.5,
        threshold: float = 4.1,
    ) -> None:
        super().__init__(
            model,
            calibration_episodes=calibration_episodes,
            lag=lag,
            gate=gate,
            min_share=min_share,
            min_threshold=threshold,
        )

    def _decide(self, c: BiasState, reference: list[list[float]], m: Sequence[float]) -> bool:
        """The persistence rule (module docstring); ``c.up`` holds the per-dimension values."""
        u = self._standardised(reference, m)
        c.threshold = self.min_threshold
        if c.last:  # the first decision after calibrating has no previous episode
            c.up = [
                min(abs(a), abs(b)) if a * b > 0 else 0.0 for a, b in zip(c.last, u, strict=True)
            ]
        c.last = u
        return c.statistic > c.threshold
