"""Saving and restoring the state of the objects an agent is made of.

Agents, their learners and the runner checkpoint a handful of kinds of objects: torch
generators, TorchRL replay buffers, anything with ``state_dict``/``load_state_dict``, and
plain dataclasses. :func:`state_of` and :func:`load_into` handle all four, so an agent
names its parts once and gets ``state_dict``/``load_state_dict`` from them.

TorchRL's ``ReplayBuffer.state_dict`` saves the preallocated storage whole (a
1M-transition ``D_real`` costs 180 MB from the first step on): :func:`buffer_state`
keeps only the rows written so far.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import torch
from torchrl.data import ReplayBuffer

__all__ = ["buffer_state", "load_buffer_state", "load_into", "state_of"]


def buffer_state(buffer: ReplayBuffer) -> dict[str, Any]:
    """A replay buffer's filled rows and write position (not its whole capacity).

    A restored buffer holds the same rows at the same indices.

    Examples:
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> from tensordict import TensorDict
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100))
        >>> _ = rb.extend(TensorDict({"x": torch.arange(3)}, [3]))
        >>> copy_ = TensorDictReplayBuffer(storage=LazyTensorStorage(100))
        >>> load_buffer_state(copy_, buffer_state(rb))
        >>> copy_[:]["x"].tolist()
        [0, 1, 2]
    """
    n = len(buffer)
    return {
        # on the CPU (a GPU storage's rows too): checkpoints load on the CPU
        "rows": buffer.storage[:n].cpu().clone() if n else None,
        "writer": buffer.writer.state_dict(),
    }


def load_buffer_state(buffer: ReplayBuffer, state: dict[str, Any]) -> None:
    """Restore :func:`buffer_state` into an empty buffer of the same capacity."""
    if len(buffer):
        raise ValueError(f"load_buffer_state: the buffer already holds {len(buffer)} rows")
    rows = state["rows"]
    if rows is not None:
        if rows.shape[0] > buffer.storage.max_size:
            raise ValueError(
                f"load_buffer_state: {rows.shape[0]} saved rows exceed the buffer's "
                f"capacity {buffer.storage.max_size}"
            )
        if rows.device is not None and rows.device.type != "cpu":
            # saved from a GPU storage by an older version and loaded with
            # map_location="cpu": CPU tensors under a GPU label; drop the label so the
            # storage moves them to its own device
            rows = rows.clear_device_()
        buffer.extend(rows)
    buffer.writer.load_state_dict(state["writer"])


def state_of(obj: object) -> Any:
    """The saveable state of a generator, replay buffer, state_dict holder or dataclass.

    Examples:
        >>> g = torch.Generator().manual_seed(0)
        >>> saved = state_of(g)
        >>> first = torch.rand(1, generator=g)
        >>> load_into(g, saved)
        >>> bool(torch.rand(1, generator=g) == first)
        True
    """
    if isinstance(obj, torch.Generator):
        return obj.get_state()
    if isinstance(obj, ReplayBuffer):
        return buffer_state(obj)
    if hasattr(obj, "state_dict"):
        return obj.state_dict()
    if dataclasses.is_dataclass(obj):
        return copy.deepcopy(vars(obj))
    raise TypeError(f"cannot checkpoint a {type(obj).__name__}: it has no state_dict")


def load_into(obj: object, state: Any) -> None:
    """Load what :func:`state_of` returned back into the same kind of object."""
    if isinstance(obj, torch.Generator):
        obj.set_state(state)
    elif isinstance(obj, ReplayBuffer):
        load_buffer_state(obj, state)
    elif hasattr(obj, "load_state_dict"):
        obj.load_state_dict(state)
    elif dataclasses.is_dataclass(obj):
        vars(obj).update(copy.deepcopy(state))
    else:
        raise TypeError(f"cannot restore a {type(obj).__name__}: it has no load_state_dict")
