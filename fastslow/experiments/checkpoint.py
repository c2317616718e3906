"""Checkpoints: a run's whole state on disk, written atomically, verified on load.

A checkpoint holds everything a run needs to go on as if it had never stopped: the
models, optimizers, SAC networks with their targets and entropy coefficient, both replay
buffers, every RNG (torch, numpy, python, the agent's own generators and the gymnasium
envs' reset RNGs), step counters, the agent's mode and detector state, the collector's
frame count, and the byte length of ``metrics.jsonl`` at that moment (a resumed run
cuts off what a killed run wrote after its last checkpoint, and keeps it aside).

File format: a magic line, the SHA-256 of the payload, then the payload (``torch.save``
of one dict). A file that is cut short or altered fails the hash check and is reported
by name; :meth:`CheckpointStore.load_latest` then falls back to the previous one. A
new file is written to a temporary name, synced, and renamed into place; older files
are deleted only after that, so a failed write (a full disk) leaves the last good one
as it was.

Why our own and not ``torch.save`` of ``state_dict``s alone: TorchRL's collectors and
trainers checkpoint their own pieces, but no TorchRL object holds a whole model-based
agent (two buffers, a model, a planner, switching state, env RNGs), and ``torch.save``
has no integrity check. The payload is unpickled (``weights_only=False``): load only
checkpoints you wrote yourself.
"""

from __future__ import annotations

import hashlib
import io
import os
import random
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fastslow.state import buffer_state, load_buffer_state, load_into, state_of

__all__ = [
    "CheckpointError",
    "CheckpointStore",
    "buffer_state",
    "load_buffer_state",
    "load_into",
    "rng_state",
    "set_rng_state",
    "state_of",
]

MAGIC = b"FASTSLOW-CHECKPOINT-1\n"
_NAME = re.compile(r"^ckpt-(\d+)\.pt$")


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read: missing, cut short, altered or incompatible."""


def rng_state() -> dict[str, Any]:
    """The global RNG states: torch (and CUDA when in use), numpy and python."""
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # not every platform opens directories
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class CheckpointStore:
    """Numbered checkpoint files in one directory: atomic writes, verified reads.

    Args:
        path: The directory (``<run>/checkpoints``); created on the first save.
        keep: How many of the newest checkpoints to keep.

    Examples:
        >>> import tempfile
        >>> store = CheckpointStore(tempfile.mkdtemp(), keep=2)
        >>> for step in (250, 500, 750):
        ...     _ = store.save(step, {"step": step})
        >>> [p.name for p in store.files()]
        ['ckpt-000000500.pt', 'ckpt-000000750.pt']
        >>> store.load_latest()["step"]
        750
    """

    def __init__(self, path: str | Path, *, keep: int = 2) -> None:
        if keep < 1:
            raise ValueError(f"CheckpointStore: keep must be >= 1, got {keep}")
        self.path = Path(path)
        self.keep = keep

    def files(self) -> list[Path]:
        """The checkpoint files, oldest first."""
        if not self.path.is_dir():
            return []
        found = [(int(m.group(1)), p) for p in self.path.iterdir() if (m := _NAME.match(p.name))]
        return [p for _, p in sorted(found)]

    def save(self, step: int, payload: dict[str, Any]) -> Path:
        """Write ``payload`` as the checkpoint of ``step``; then prune old ones.

        Raises:
            OSError: If the write fails; the temporary file is removed and every
                existing checkpoint is left as it was.
        """
        buf = io.BytesIO()
        torch.save(payload, buf)
        data = buf.getbuffer()
        digest = hashlib.sha256(data).hexdigest().encode()
        self.path.mkdir(parents=True, exist_ok=True)
        final = self.path / f"ckpt-{step:09d}.pt"
        tmp = self.path / f".{final.name}.tmp"
        try:
            with open(tmp, "wb") as fh:
                fh.write(MAGIC)
                fh.write(digest + b"\n")
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, final)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        _fsync_dir(self.path)
        for old in self.files()[: -self.keep]:
            old.unlink(missing_ok=True)
        return final

    @staticmethod
    def load(path: str | Path) -> dict[str, Any]:
        """Read and verify one checkpoint file.

        Raises:
            CheckpointError: If the file is missing, not a checkpoint, cut short or
                altered; the message names the file and what is wrong.
        """
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise CheckpointError(f"checkpoint {path}: cannot read ({exc})") from exc
        if not raw.startswith(MAGIC):
            raise CheckpointError(f"checkpoint {path}: not a fastslow checkpoint (bad header)")
        head = len(MAGIC) + 65
        digest, payload = raw[len(MAGIC) : head - 1], memoryview(raw)[head:]
        if hashlib.sha256(payload).hexdigest().encode() != digest:
            raise CheckpointError(
                f"checkpoint {path}: checksum mismatch ({len(payload)} payload bytes); "
                "the file is truncated or corrupted"
            )
        try:
            # on the CPU whatever device saved it; load_state_dict moves each part to
            # where the run keeps it (a checkpoint resumes on another run.device)
            return torch.load(io.BytesIO(payload), weights_only=False, map_location="cpu")
        except Exception as exc:  # a hash-clean payload that torch cannot read
            raise CheckpointError(f"checkpoint {path}: cannot unpickle ({exc})") from exc

    def load_latest(self) -> dict[str, Any]:
        """The newest checkpoint that reads back whole, falling back to older ones.

        A bad file is reported in a warning and skipped.

        Raises:
            CheckpointError: If there is no readable checkpoint.
        """
        files = self.files()
        errors = []
        for path in reversed(files):
            try:
                return self.load(path)
            except CheckpointError as exc:
                errors.append(str(exc))
                warnings.warn(f"{exc}; falling back to the previous checkpoint", stacklevel=2)
        if not files:
            raise CheckpointError(f"no checkpoint in {self.path}")
        raise CheckpointError(f"no readable checkpoint in {self.path}: " + "; ".join(errors))
