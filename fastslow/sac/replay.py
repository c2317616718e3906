"""SAC's hot-path plumbing around TorchRL: batch sampling and the target update.

Each SAC update samples a batch from a TorchRL replay buffer and ends with TorchRL's
``SoftUpdate``. Both do little arithmetic and much bookkeeping: one
``TensorDictReplayBuffer.sample(256).select(...)`` plus one ``SoftUpdate.step()`` took
617 µs against 165 µs for the two pieces below, beside an update of 11.5 ms
(``sac/plumbing`` and ``sac/update`` of ``benchmarks/results/cpu-sac-1thread-amd.json``:
one thread, AMD EPYC, HalfCheetah sizes, 2026-12-23; ``docs/performance.md``, "SAC").
So the fast path has its own two pieces, each equal
to TorchRL's, which stays the reference (``sac.loss: torchrl`` runs TorchRL's sampling,
loss and target update throughout):

- :func:`sample_transitions` draws the row indices with the storage's own
  ``_rand_given_ndim`` (the very call, generator and order TorchRL's ``RandomSampler``
  uses, so a run draws the same batches either way) and indexes the storage's tensors
  directly, for a plain buffer (:func:`samples_directly`: ``RandomSampler``, a
  one-dimensional ``TensorStorage``, no transform, collate function or prefetching);
  any other buffer goes through ``buffer.sample`` (and the agents keep TorchRL's
  TensorDict path for it, so that what ``buffer.sample`` adds, such as priority
  weights, reaches the loss).
- :class:`FastSoftUpdate` is a ``SoftUpdate`` whose ``step`` is one
  ``torch._foreach_lerp_`` over the target leaves, the arithmetic of
  ``SoftUpdate._step`` (``target.lerp_(source, 1 - eps)``) without the TensorDict
  traversal.

Both are tested equal to TorchRL's (bitwise) in ``tests/test_sac_replay.py``.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import ReplayBuffer, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.data.replay_buffers.storages import TensorStorage
from torchrl.data.replay_buffers.storages.utils import _collate_id
from torchrl.objectives import SoftUpdate

from fastslow import keys

__all__ = ["FastSoftUpdate", "Transitions", "sample_transitions", "samples_directly"]


class Transitions(NamedTuple):
    """A batch of transitions as plain tensors, in the order of :data:`keys.TRANSITION`.

    Examples:
        >>> t = Transitions(*(torch.zeros(4, 1) for _ in range(6)))
        >>> t.reward.shape, t.batch_size
        (torch.Size([4, 1]), 4)
    """

    observation: Tensor
    action: Tensor
    next_observation: Tensor
    reward: Tensor
    done: Tensor
    terminated: Tensor

    @property
    def batch_size(self) -> int:
        """The number of transitions."""
        return int(self.observation.shape[0])

    @classmethod
    def from_tensordict(cls, batch: TensorDictBase) -> Transitions:
        """The :data:`keys.TRANSITION` entries of a TensorDict of transitions."""
        return cls(*(batch.get(k) for k in keys.TRANSITION))

    def to_tensordict(self) -> TensorDictBase:
        """The same transitions as a TensorDict (for TorchRL's ``SACLoss``)."""
        from tensordict import TensorDict

        out = TensorDict({}, batch_size=[self.batch_size], device=self.observation.device)
        for key, value in zip(keys.TRANSITION, self, strict=True):
            out.set(key, value)
        return out

    @classmethod
    def cat(cls, parts: list[Transitions]) -> Transitions:
        """Concatenate batches along the batch dimension, field by field."""
        if len(parts) == 1:
            return parts[0]
        return cls(*(torch.cat(fields) for fields in zip(*parts, strict=True)))


def _plain_storage(buffer: ReplayBuffer) -> TensorStorage | None:
    """The buffer's storage where indexing it is what ``buffer.sample`` does, else None.

    Plain: a ``ReplayBuffer`` or ``TensorDictReplayBuffer`` itself (not a subclass such
    as ``HERReplayBuffer``, which overrides sampling), a ``RandomSampler``, an
    initialised one-dimensional ``TensorStorage`` of a TensorDict, the default (identity)
    collate function, no transform, no sample unit and no prefetching.
    """
    storage = buffer.storage
    plain = (
        type(buffer) in (ReplayBuffer, TensorDictReplayBuffer)
        and type(buffer.sampler) is RandomSampler
        and isinstance(storage, TensorStorage)
        and getattr(storage, "ndim", None) == 1
        and getattr(buffer, "_collate_fn", None) is _collate_id
        and not getattr(buffer, "_transform", None)
        and getattr(buffer, "_sample_unit", None) is None
        and not getattr(buffer, "_prefetch", True)
        and isinstance(getattr(storage, "_storage", None), TensorDictBase)
        and callable(getattr(storage, "_rand_given_ndim", None))
    )
    return storage if plain else None


def samples_directly(buffer: ReplayBuffer) -> bool:
    """Whether :func:`sample_transitions` indexes this buffer's storage itself.

    Examples:
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> samples_directly(TensorDictReplayBuffer(storage=LazyTensorStorage(10)))
        False
    """
    return _plain_storage(buffer) is not None


def sample_transitions(buffer: ReplayBuffer, batch_size: int) -> Transitions:
    """``batch_size`` transitions drawn uniformly with replacement, as plain tensors.

    The same rows as ``buffer.sample(batch_size)`` under the same random state (see the
    module docstring).

    Args:
        buffer: A replay buffer of transitions (the :data:`keys.TRANSITION` entries).
        batch_size: Transitions to draw.

    Returns:
        The batch.

    Raises:
        RuntimeError: If the buffer is empty.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100))
        >>> _ = rb.extend(TensorDict({"observation": torch.randn(10, 3),
        ...     "action": torch.rand(10, 1), "next": {"observation": torch.randn(10, 3),
        ...     "reward": torch.randn(10, 1), "done": torch.zeros(10, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(10, 1, dtype=torch.bool)}}, [10]))
        >>> sample_transitions(rb, 4).observation.shape
        torch.Size([4, 3])
    """
    if len(buffer) == 0:
        raise RuntimeError("sample_transitions: the replay buffer is empty")
    storage = _plain_storage(buffer)
    if storage is None:
        return Transitions.from_tensordict(buffer.sample(batch_size))
    index = storage._rand_given_ndim(batch_size)  # RandomSampler.sample's very draw
    rows = storage._storage
    return Transitions(*(rows.get(k)[index] for k in keys.TRANSITION))


class FastSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` whose ``step`` is one foreach lerp (see the module doc).

    Same constructor, ``init_``, ``state_dict`` and result as ``SoftUpdate``: the
    target leaves move by ``target.lerp_(source, 1 - eps)``. The leaves are collected
    on the first ``step`` from TorchRL's own (cached) source and target TensorDicts.

    Examples:
        >>> from fastslow.sac.networks import make_sac
        >>> sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=8)
        >>> type(sac.target_update).__name__
        'FastSoftUpdate'
        >>> sac.target_update.step()
    """

    def init_(self) -> None:
        """As ``SoftUpdate.init_``; the leaves are collected again on the next step."""
        self.__dict__.pop("_fast_leaves", None)
        super().init_()

    def _leaves(self) -> tuple[list[Tensor], list[Tensor]]:
        pairs = self.__dict__.get("_fast_leaves")
        if pairs is None:
            for name in self._target_names:  # as SoftUpdate.step: materialises lazy targets
                getattr(self.loss_module, name)
            sources: list[Tensor] = []
            targets: list[Tensor] = []
            for key, source in self._sources.items():
                target = self._targets.get(f"target_{key}")
                if isinstance(source, TensorDictBase):
                    names = list(source.keys(True, True))
                    sources += [source.get(n) for n in names]
                    targets += [target.get(n) for n in names]
                else:
                    sources.append(source)
                    targets.append(target)
            if any(t.requires_grad for t in targets):
                raise RuntimeError("the target parameter is part of a graph.")
            pairs = self.__dict__["_fast_leaves"] = (targets, sources)
        return pairs

    def step(self) -> None:
        """Move every target leaf towards its source: ``lerp_(source, 1 - eps)``."""
        if not self.initialized:
            super().step()  # raises TorchRL's own message
        targets, sources = self._leaves()
        with torch.no_grad():
            torch._foreach_lerp_(targets, sources, 1.0 - float(self.eps))
