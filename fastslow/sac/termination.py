"""Done functions for model rollouts: when would the real env have terminated?

The model predicts states, not terminations, so MBPO rollouts ask a per-env rule (as
MBPO's ``static_fns`` do). HalfCheetah never terminates.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

__all__ = ["DONE_FNS", "done_fn_for"]

DoneFn = Callable[[Tensor], Tensor]


def never(next_obs: Tensor) -> Tensor:
    """No termination (HalfCheetah, Pendulum, Swimmer, Reacher)."""
    return torch.zeros(next_obs.shape[:-1], dtype=torch.bool, device=next_obs.device)


def inverted_pendulum(next_obs: Tensor) -> Tensor:
    """Gymnasium's InvertedPendulum: the pole leaves |angle| <= 0.2."""
    return ~torch.isfinite(next_obs).all(-1) | (next_obs[..., 1].abs() > 0.2)


def hopper(next_obs: Tensor) -> Tensor:
    """Gymnasium's Hopper: unhealthy height, angle or state."""
    z, angle = next_obs[..., 0], next_obs[..., 1]
    healthy = (
        torch.isfinite(next_obs).all(-1)
        & (next_obs[..., 1:].abs() < 100).all(-1)
        & (z > 0.7)
        & (angle.abs() < 0.2)
    )
    return ~healthy


def walker2d(next_obs: Tensor) -> Tensor:
    """Gymnasium's Walker2d: height outside (0.8, 2.0) or |angle| >= 1."""
    z, angle = next_obs[..., 0], next_obs[..., 1]
    return ~((z > 0.8) & (z < 2.0) & (angle > -1.0) & (angle < 1.0))


#: Env id prefix -> done function.
DONE_FNS: dict[str, DoneFn] = {
    "HalfCheetah": never,
    "Pendulum": never,
    "Swimmer": never,
    "Reacher": never,
    "fastslow/PointMass": never,
    "InvertedPendulum": inverted_pendulum,
    "Hopper": hopper,
    "Walker2d": walker2d,
}


def done_fn_for(env_name: str) -> DoneFn:
    """The done function of a gymnasium env id.

    Raises:
        KeyError: For an env with no registered rule (add one to :data:`DONE_FNS`).

    Examples:
        >>> done_fn_for("HalfCheetah-v5")(torch.zeros(2, 17)).tolist()
        [False, False]
    """
    for prefix, fn in DONE_FNS.items():
        if env_name.startswith(prefix):
            return fn
    raise KeyError(
        f"no model-rollout done function for {env_name!r}; register one in "
        f"fastslow.sac.termination.DONE_FNS (known: {sorted(DONE_FNS)})"
    )
