"""One seed for torch, numpy, Python's ``random`` and the envs."""

from __future__ import annotations

import random

import numpy as np
import torch

__all__ = ["EVAL_SEED_OFFSET", "seed_everything"]

#: The evaluation env is seeded with ``seed + EVAL_SEED_OFFSET`` so that its episodes
#: differ from the training env's while staying fixed by the run's seed.
EVAL_SEED_OFFSET = 10_000


def seed_everything(seed: int) -> None:
    """Seed torch (CPU and CUDA), numpy and Python's ``random``.

    Envs are seeded where they are built (:func:`fastslow.envs.make_env` takes a seed).

    Args:
        seed: A non-negative integer.

    Examples:
        >>> seed_everything(0); a = torch.rand(2)
        >>> seed_everything(0); bool((a == torch.rand(2)).all())
        True
    """
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
