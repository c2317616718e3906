"""``D_real``: the replay buffer of real transitions every model-based agent keeps."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from fastslow import keys
from fastslow.models import EnsembleTrainer
from fastslow.switching.warm import held_out_transitions
from fastslow.validation import check_tensor

__all__ = ["TRANSITION_KEYS", "extend_real", "held_out_real", "make_real_buffer"]

#: The keys of a real transition that D_real keeps: a transition and when it was taken.
TRANSITION_KEYS = (*keys.TRANSITION, keys.COLLECTED_AT)


def make_real_buffer(capacity: int, device: torch.device | str = "cpu") -> TensorDictReplayBuffer:
    """``D_real``: a TorchRL replay buffer of real transitions, stored on ``device``.

    Examples:
        >>> len(make_real_buffer(1000))
        0
    """
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity, device=device))


def extend_real(buffer: TensorDictReplayBuffer, batch: TensorDictBase, first_step: int) -> None:
    """Add a collector batch to ``D_real``, stamping each transition's global step.

    Raises:
        ValueError: If an observation or reward is not finite (named by key; nothing
            is added).
    """
    flat = batch.reshape(-1)
    for key in (keys.OBSERVATION, (keys.NEXT, keys.OBSERVATION), (keys.NEXT, keys.REWARD)):
        check_tensor("D_real", key, flat.get(key, None))
    flat.set(
        keys.COLLECTED_AT, torch.arange(first_step, first_step + flat.shape[0], dtype=torch.int64)
    )
    buffer.extend(flat.select(*TRANSITION_KEYS))


def held_out_real(
    buffer: TensorDictReplayBuffer, trainer: EnsembleTrainer
) -> TensorDictBase | None:
    """``D_real``'s rows that no fit trained on (the trainer's fixed holdout), in order.

    What a restored run's detectors calibrate on (:mod:`fastslow.switching.warm`).

    Returns:
        :func:`~fastslow.switching.warm.held_out_transitions` of the buffer, or ``None``
        with an empty buffer or a redrawn split (no row is out of sample then).
    """
    if len(buffer) == 0 or trainer.split != "fixed":
        return None
    data = buffer[:]
    return held_out_transitions(data, trainer.holdout_mask(len(data)))
