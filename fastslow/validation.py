"""Input checks for the public TensorDict modules: errors that name the module and key.

A wrong shape deep inside a matmul reads ``mat1 and mat2 shapes cannot be multiplied``;
a NaN observation trains on silently. Public modules call :func:`check_tensor` on what
they read so that the error says which module, which key, and what was expected.

Examples:
    >>> import torch
    >>> check_tensor("PlannerPolicy", "observation", torch.zeros(4, 3), last_dim=3).shape
    torch.Size([4, 3])
    >>> check_tensor("PlannerPolicy", "observation", torch.zeros(4, 2), last_dim=3)
    Traceback (most recent call last):
    ...
    ValueError: PlannerPolicy: 'observation' must have shape [..., 3], got (4, 2)
"""

from __future__ import annotations

import torch
from tensordict.utils import NestedKey

__all__ = ["check_tensor"]


def check_tensor(
    owner: str,
    key: NestedKey,
    value: object,
    *,
    last_dim: int | None = None,
    floating: bool = True,
    finite: bool = True,
) -> torch.Tensor:
    """Check one input tensor of a module; return it unchanged.

    Args:
        owner: The module's name, first in the message.
        key: The TensorDict key the value was read from.
        value: What was read (``None`` when the key was missing).
        last_dim: Required size of the last dimension.
        floating: Require a floating-point dtype.
        finite: Require every entry to be finite (no NaN or Inf).

    Raises:
        KeyError: If the value is missing.
        TypeError: If it is not a tensor or has the wrong dtype.
        ValueError: If its shape is wrong or it holds NaN or Inf.
    """
    if value is None:
        raise KeyError(f"{owner}: the TensorDict has no {key!r}")
    if not isinstance(value, torch.Tensor):
        raise TypeError(f"{owner}: {key!r} must be a tensor, got {type(value).__name__}")
    if floating and not value.is_floating_point():
        raise TypeError(f"{owner}: {key!r} must be a floating-point tensor, got {value.dtype}")
    if last_dim is not None and (value.ndim == 0 or value.shape[-1] != last_dim):
        raise ValueError(
            f"{owner}: {key!r} must have shape [..., {last_dim}], got {tuple(value.shape)}"
        )
    if finite and value.is_floating_point():
        bad = ~torch.isfinite(value)
        if bad.any():
            raise ValueError(
                f"{owner}: {key!r} holds {int(bad.sum())} non-finite value(s) (NaN or Inf) "
                f"in a tensor of shape {tuple(value.shape)}"
            )
    return value
