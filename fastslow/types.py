"""Types the components share without importing each other (``sac`` and ``planners``)."""

from __future__ import annotations

from collections.abc import Callable

from torch import Tensor

__all__ = ["ActionFn"]

#: A policy on plain tensors: observations ``[..., obs_dim]`` -> actions ``[..., act_dim]``.
ActionFn = Callable[[Tensor], Tensor]
