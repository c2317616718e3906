"""Warm start: calibrate a restored run's detectors on the transitions it already holds.

A run that starts from another run's checkpoint (``run.init_from``) restores the model
and ``D_real`` but no detector state of its own, so a learned detector would spend its
first ``calibration_episodes`` episodes calibrating — and when the run starts at a
change (the paper's Figs. 6–7 protocol), it would calibrate on the changed dynamics and
never flag the change. :func:`warm_start` instead replays the **held-out transitions**
of the restored ``D_real``'s last episodes through the detector, scored by the restored
model, exactly as the detector would have scored them live (its own ``_reset`` and
``_step``, episode by episode). The detector learns nothing of when a change comes: it
calibrates on the agent's latest past, as a deployed agent would after a restart.

Why only held-out rows: every other row of ``D_real`` trained the restored model, whose
error on them is smaller than on any new transition, so a calibration on them would
read every new episode as surprise. The trainer's fixed holdout split
(``model.holdout_split: fixed``) keeps ``holdout_ratio`` (20 %) of the rows out of every
fit; they are what a live detector would see — the model's error on data it has not
trained on. Episodes are therefore thinner (about 50 of 250 transitions), so a
per-episode statistic calibrates with a wider spread: the warm start errs towards a
later alarm, not a false one. With a redrawn split no row is out of sample, and
:func:`held_out_transitions` returns ``None`` (nothing is replayed).

No random number is drawn: a run with a warm start acts, learns and logs exactly as one
without it, except where a detector acts (the fast–slow agent's own).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from fastslow import keys
from fastslow.switching.detectors import DetectorTransform

__all__ = ["held_out_transitions", "warm_episodes", "warm_start"]


def held_out_transitions(data: TensorDictBase, mask: torch.Tensor) -> TensorDictBase:
    """``D_real``'s rows in collection order with each row's episode index, held out only.

    Args:
        data: All of ``D_real`` (``d_real[:]``), with ``collected_at`` stamps.
        mask: ``[len(data)]`` bool, the trainer's holdout rows
            (:meth:`~fastslow.models.EnsembleTrainer.holdout_mask`).

    Returns:
        The held-out rows, ordered by ``collected_at``, with an ``episode`` entry
        (``[N]`` int64, counted over *all* rows so that an episode's held-out rows share
        it) — what :func:`warm_start` replays.

    Examples:
        >>> data = TensorDict({"collected_at": torch.arange(6),
        ...     "next": {"done": torch.tensor([[0], [0], [1], [0], [0], [1]]).bool()}}, [6])
        >>> rows = held_out_transitions(data, torch.tensor([1, 0, 1, 1, 1, 0]).bool())
        >>> rows["episode"].tolist()
        [0, 0, 1, 1]
    """
    order = torch.argsort(data.get(keys.COLLECTED_AT).reshape(-1))
    data = data[order]
    mask = mask[order]
    done = data.get((keys.NEXT, keys.DONE)).reshape(len(data), -1).any(-1).long()
    # an episode starts after each done: its index is the count of dones before it
    episode = torch.cumsum(done, 0) - done
    rows = data[mask].clone()
    rows.set(keys.EPISODE, episode[mask])
    return rows


def warm_episodes(detector: DetectorTransform, episode_steps: int) -> int:
    """How many recent episodes ``detector`` replays (0: it needs no warm start).

    A detector says so with a ``warm_episodes(episode_steps)`` method; the oracle, MBCD
    (it continues the earlier run's context instead) and the evidence recorder have none.
    """
    fn = getattr(detector, "warm_episodes", None)
    return int(fn(episode_steps)) if fn is not None else 0


@torch.no_grad()
def warm_start(detector: DetectorTransform, rows: TensorDictBase, episode_steps: int) -> int:
    """Replay the held-out rows of the last episodes through an armed ``detector``.

    Args:
        detector: A detector with its model set (a restored run's, armed).
        rows: :func:`held_out_transitions` of the restored ``D_real``.
        episode_steps: The env's episode length (sizes a per-step detector's replay).

    Returns:
        The transitions replayed (0 where the detector needs none, has no model, or
        ``rows`` is empty). Alarms raised while replaying count as the detector's own
        (it recalibrates after each, as live).

    Raises:
        ValueError: If the detector already watches a batch of several envs.

    Examples:
        >>> from fastslow.models import GaussianEnsemble
        >>> from fastslow.switching import EpisodeErrorDetector
        >>> det = EpisodeErrorDetector(GaussianEnsemble(2, 1, members=2, elites=2,
        ...                                             hidden_size=8), calibration_episodes=3)
        >>> n, t = 40, torch.arange(40)
        >>> data = TensorDict({"observation": torch.randn(n, 2), "action": torch.randn(n, 1),
        ...     "collected_at": t, "next": {"observation": torch.randn(n, 2),
        ...     "reward": torch.randn(n, 1), "done": (t % 10 == 9).reshape(n, 1)}}, [n])
        >>> warm_start(det, held_out_transitions(data, t % 2 == 0), episode_steps=10)
        15
        >>> det.calibrated
        True
    """
    want = warm_episodes(detector, episode_steps)
    if want == 0 or detector.model is None or len(rows) == 0:
        return 0
    if len(detector.envs) != 1:
        raise ValueError(
            f"{type(detector).__name__}: a warm start replays one env's past; this "
            f"detector holds {len(detector.envs)} envs"
        )
    episodes = rows.get(keys.EPISODE)
    recent = rows[episodes >= int(episodes[-1]) - want + 1]
    ep = recent.get(keys.EPISODE).tolist()
    for i in range(len(recent)):
        row = recent[i]
        if i == 0 or ep[i] != ep[i - 1]:
            detector._reset(None, TensorDict({}, []))
        end = i == len(recent) - 1 or ep[i + 1] != ep[i]
        td = TensorDict(
            {keys.OBSERVATION: row.get(keys.OBSERVATION), keys.ACTION: row.get(keys.ACTION)}, []
        )
        nxt = TensorDict(
            {
                keys.OBSERVATION: row.get((keys.NEXT, keys.OBSERVATION)),
                keys.REWARD: row.get((keys.NEXT, keys.REWARD)),
                keys.DONE: torch.tensor([end]),
            },
            [],
        )
        detector._step(td, nxt)
    return len(recent)
