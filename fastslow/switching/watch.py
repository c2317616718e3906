"""Detectors that watch a run and act on nothing: how detectors are measured.

The fast–slow agent acts on one detector's flags. To measure detectors — their delay
after a change and their false alarms while the agent learns — they must see the same
transitions, scored by the same model, without changing what the agent does.
:class:`DetectorWatch` holds such detectors (``switching.watch`` in a recipe): each is a
detector transform on the training env that writes its flag and score under its own
keys (``("watch", <name>, "change")``, :meth:`DetectorTransform.watch_as`), is given
the agent's model once it is fitted (and after every refit it reads the refitted one,
the same object), and is checkpointed with the env. Nothing the agent does reads these
keys, so a run with watchers logs the same metrics as one without, plus, per episode,

* ``watch/<name>/alarms``: how many changes the detector raised in the episode;
* ``watch/<name>/alarm_at``: the real step after its first flagged transition (as
  ``switch/change_detected_at``), only in episodes with an alarm;
* ``watch/<name>/score``: its statistic at the episode's last step;
* for the evidence recorder (``evidence``, :mod:`fastslow.switching.evidence`), which
  never alarms, the episode's mean residuals, novelty and surprise;
* for the re-scored detector (``rescored``), its adaptive state:
  ``watch/rescored/threshold`` (what the next decision must exceed),
  ``watch/rescored/calibrating`` (1 while its next decision cannot alarm) and
  ``watch/rescored/decisions``.

After an alarm a detector recalibrates and goes on watching, so a run counts every
false alarm, not only the first. ``benchmarks/detector_table.py`` turns runs into the
delay and false-alarm table.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from tensordict import TensorDictBase

from fastslow import keys
from fastslow.models import GaussianEnsemble
from fastslow.switching.detectors import DetectorTransform

__all__ = ["DetectorWatch"]


class DetectorWatch:
    """Named detectors that watch the training env; per-episode metrics of their alarms.

    Args:
        detectors: ``name -> detector``; each is switched to its own output keys here.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from fastslow.switching import MBCDDetector
        >>> watch = DetectorWatch({"mbcd": MBCDDetector()})
        >>> batch = TensorDict({"next": {"watch": {"mbcd": {
        ...     "change": torch.tensor([[False], [True], [False]]),
        ...     "change_score": torch.zeros(3, 1)}}}}, [3])
        >>> watch.observe(batch, first_step=100)
        {'watch/mbcd/alarms': 1, 'watch/mbcd/alarm_at': 102, 'watch/mbcd/score': 0.0}
    """

    def __init__(self, detectors: dict[str, DetectorTransform]) -> None:
        self.detectors = {name: det.watch_as(name) for name, det in detectors.items()}

    def __iter__(self) -> Iterator[DetectorTransform]:
        return iter(self.detectors.values())

    def arm(self, model: GaussianEnsemble | None) -> None:
        """Give the detectors the fitted model (``None``: not fitted yet, nothing changes)."""
        if model is not None:
            for det in self.detectors.values():
                det.model = model

    def observe(self, batch: TensorDictBase, first_step: int) -> dict[str, Any]:
        """The batch's alarms per detector; ``first_step``: real steps before the batch."""
        out: dict[str, Any] = {}
        for name, det in self.detectors.items():
            flags = batch[keys.NEXT, keys.WATCH, name, keys.CHANGE].reshape(-1)
            score = batch[keys.NEXT, keys.WATCH, name, keys.CHANGE_SCORE].reshape(-1)
            out[f"watch/{name}/alarms"] = int(flags.sum())
            if flags.any():
                out[f"watch/{name}/alarm_at"] = first_step + int(flags.nonzero()[0]) + 1
            out[f"watch/{name}/score"] = float(score[-1])
            summary = getattr(det, "summary", None)  # the evidence, a detector's state
            if callable(summary):
                out.update(summary(batch, f"watch/{name}"))
        return out
