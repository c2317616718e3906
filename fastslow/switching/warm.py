"""Warm start: calibrate a restored run's detectors on the transitions it already holds.

A run that starts from another run's checkpoint (``run.init_from``) restores the model
and ``D_real``; unless the earlier run watched with a detector of the same kind, whose
state it then continues (:mod:`fastslow.experiments.restored_detectors`), it has no
detector state of its own, so a learned detector would spend its
first ``calibration_episodes`` episodes calibrating — and when the run starts at a
change (the paper's Figs. 6–7 protocol), it would calibrate on the changed dynamics and
never flag the change. :func:`warm_start` instead replays the **held-out transitions**
of the restored ``D_real``'s last episodes through the detector, scored by the restored
model, exactly as the detector would have scored them live (its own ``_reset`` and
``_step``, episode by episode). The detector learns nothing of when a change comes: it
calibrates on the agent's latest past, as a deployed agent would after a restart.

Why only held-out rows: every other row of ``D_real`` trained the restored model, and a
live detector scores each episode with a model that has not trained on it. The
trainer's fixed holdout split (``model.holdout_split: fixed``) keeps ``holdout_ratio``
(20 %) of the rows out of every fit; they are the rows on which the restored model's
error is out of sample by construction, whatever its in-sample advantage on the
trained rows happens to be. Episodes are thinner (about 50
of 250 transitions), so a per-episode statistic calibrates with a wider spread than
live; what that does to delays and false alarms is measured, not assumed
(docs/fast_slow.md). If the replay leaves the detector uncalibrated, it replays twice
as many episodes, and so on (:class:`WarmStart` says how it came out). With a redrawn
split no row is out of sample, and :func:`held_out_transitions` returns ``None``
(nothing is replayed).

No random number is drawn: a run with a warm start acts, learns and logs exactly as one
without it, except where a detector acts (the fast–slow agent's own).
"""

from __future__ import annotations

import dataclasses

import torch
from tensordict import TensorDict, TensorDictBase

from fastslow import keys
from fastslow.switching.detectors import DetectorTransform

__all__ = ["WarmStart", "held_out_transitions", "warm_episodes", "warm_start"]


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
    mask = mask.to(order.device)[order]  # D_real may live on a GPU (run.device)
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


@dataclasses.dataclass
class WarmStart:
    """What a warm start replayed, and how the detector came out of it.

    Attributes:
        transitions: Held-out transitions replayed (0: nothing to replay).
        episodes: The most recent episodes they came from.
        calibrated: Whether the detector was calibrated at the end (it replays older
            episodes, doubling, until it is or ``D_real`` is used up).
        alarms: Alarms the detector raised while replaying (it recalibrated after each
            on the later replayed episodes, as live).
    """

    transitions: int = 0
    episodes: int = 0
    calibrated: bool = False
    alarms: int = 0


def _replay(detector: DetectorTransform, recent: TensorDictBase) -> None:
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


@torch.no_grad()
def warm_start(detector: DetectorTransform, rows: TensorDictBase, episode_steps: int) -> WarmStart:
    """Replay the held-out rows of the last episodes through an armed, fresh ``detector``.

    It replays the detector's :func:`warm_episodes` most recent episodes; if that left
    it uncalibrated (a thin holdout, episodes a bias detector skips, an alarm that
    restarted its calibration), it starts afresh on twice as many, until it is
    calibrated or every held-out row has been replayed.

    Args:
        detector: A detector with its model set and no state yet (a restored run's).
        rows: :func:`held_out_transitions` of the restored ``D_real``.
        episode_steps: The env's episode length (sizes a per-step detector's replay).

    Returns:
        What was replayed (all zero where the detector needs no warm start, has no
        model, or ``rows`` is empty).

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
        WarmStart(transitions=15, episodes=3, calibrated=True, alarms=0)
    """
    want = warm_episodes(detector, episode_steps)
    if want == 0 or detector.model is None or len(rows) == 0:
        return WarmStart()
    if len(detector.envs) != 1:
        raise ValueError(
            f"{type(detector).__name__}: a warm start replays one env's past; this "
            f"detector holds {len(detector.envs)} envs"
        )
    episodes = rows.get(keys.EPISODE)
    last, first = int(episodes[-1]), int(episodes[0])
    while True:
        detector.envs.replace([detector.envs.new()])  # start afresh
        recent = rows[episodes >= last - want + 1]
        _replay(detector, recent)
        calibrated = bool(getattr(detector, "calibrated", True))
        if calibrated or last - want + 1 <= first:
            break
        want *= 2
    alarms = len(getattr(detector.envs[0], "alarms", []))
    return WarmStart(len(recent), min(want, last - first + 1), calibrated, alarms)
