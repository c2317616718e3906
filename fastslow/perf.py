"""Process-level performance settings for CPU runs.

PyTorch allocates every intermediate tensor fresh on CPU. glibc hands allocations
above its mmap threshold straight to the kernel and back, so each large
intermediate costs page faults and zeroing: measured here, that doubled the time of an
ensemble forward pass at 400 rows per member (4.2 ms vs 2.2 ms). Raising the threshold
(and the trim threshold) keeps freed blocks in the heap for reuse. The ``fastslow``
command calls :func:`tune_malloc` at start; library users can call it themselves. Set
``FASTSLOW_NO_MALLOPT=1`` to opt out.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

__all__ = ["tune_malloc"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def tune_malloc(mmap_threshold: int = 32 << 20, trim_threshold: int = 1 << 30) -> bool:
    """Raise glibc's mmap and trim thresholds for this process.

    Args:
        mmap_threshold: Allocations below this many bytes come from the reusable heap
            (glibc caps it at 32 MiB on 64-bit).
        trim_threshold: Free heap memory kept before returning any to the kernel.

    Returns:
        True if the settings were applied (glibc present and not opted out).

    Examples:
        >>> isinstance(tune_malloc(), bool)
        True
    """
    if os.environ.get("FASTSLOW_NO_MALLOPT"):
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (macOS, musl without mallopt, Windows)
        return False
    ok = mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold))
    ok &= mallopt(_M_TRIM_THRESHOLD, int(trim_threshold))
    return bool(ok)
