"""Build the real environment of a recipe as a TorchRL env."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import torch
from torchrl.envs import (
    Compose,
    DoubleToFloat,
    GymEnv,
    InitTracker,
    RewardSum,
    StepCounter,
    TransformedEnv,
)

from fastslow.envs.shifts import DynamicsShift, Shift

__all__ = ["EnvSettings", "ShiftSettings", "dynamics_shift", "make_env"]


class ShiftSettings(Protocol):
    """One scheduled shift: a recipe's ``env.shifts`` entry (``fastslow.config.ShiftConfig``)."""

    at_step: int

    def changes(self) -> dict[str, float]:
        """The parameters it sets, by name."""
        ...


class EnvSettings(Protocol):
    """What :func:`make_env` reads: a recipe's ``env`` section (``fastslow.config.EnvConfig``).

    A protocol, so that this component layer does not import the recipe layer; any object
    with these attributes will do.
    """

    name: str
    max_episode_steps: int

    @property
    def shifts(self) -> Sequence[ShiftSettings]:
        """The scheduled shifts."""
        ...


def make_env(
    cfg: EnvSettings,
    *,
    seed: int | None = None,
    device: str | torch.device | None = "cpu",
    schedule: bool = True,
) -> TransformedEnv:
    """The real environment: ``GymEnv`` plus the standard transforms and dynamics shifts.

    Transforms, in order: ``StepCounter(cfg.max_episode_steps)`` (truncation at the
    paper's 250 steps), ``DoubleToFloat`` (float32 observations), ``RewardSum``
    (``episode_reward``), ``InitTracker`` (``is_init``) and :class:`DynamicsShift`.

    Args:
        cfg: The ``env`` section of a recipe.
        seed: Seed for the env's reset RNG; ``None`` leaves it unseeded.
        device: Device of the TensorDicts the env returns. On the CPU (or ``None``) the
            env is built device-less (TorchRL's ``GymEnv(device=None)``): its
            TensorDicts hold CPU tensors with no device tag, which skips the two
            ``TensorDict.to`` calls per step with nothing to move (``GymLikeEnv``'s
            output, and a ``Collector``'s cast to the env's device) and changes no
            value: a ``Collector`` on ``make_env`` + ``FastActor`` gathers bitwise the
            same batches 1.24–1.30× faster on the CPU
            (``benchmarks/results/collect-deviceless-amd.txt``).
        schedule: Apply ``cfg.shifts``. An evaluation env passes ``False`` and mirrors
            the training env's values with :meth:`DynamicsShift.set_values` instead.

    Returns:
        The transformed env.

    Examples:
        >>> from fastslow.config import EnvConfig, ShiftConfig
        >>> env = make_env(EnvConfig(shifts=[ShiftConfig(at_step=100, gravity=15.0)]), seed=0)
        >>> td = env.rollout(3)
        >>> td["next", "observation"].shape, td["next", "observation"].dtype
        (torch.Size([3, 17]), torch.float32)
        >>> sorted(td["next"].keys())[:4]
        ['done', 'dynamics', 'episode_reward', 'is_init']
    """
    cpu = device is None or torch.device(device).type == "cpu"
    base = GymEnv(cfg.name, device=None if cpu else device)
    env = TransformedEnv(
        base,
        Compose(
            StepCounter(max_steps=cfg.max_episode_steps),
            DoubleToFloat(),
            RewardSum(),
            InitTracker(),
            dynamics_shift(cfg, schedule=schedule),
        ),
    )
    if seed is not None:
        env.set_seed(seed)
    return env


def dynamics_shift(cfg: EnvSettings, *, schedule: bool = True) -> DynamicsShift:
    """The :class:`DynamicsShift` transform for a recipe's ``env.shifts``.

    Args:
        cfg: The ``env`` section of a recipe.
        schedule: Include the schedule; without it the transform tracks the same
            parameters but changes them only by hand.

    Returns:
        The transform.
    """
    shifts = [Shift(s.at_step, s.changes()) for s in cfg.shifts]
    params = ["gravity"]
    for s in shifts:
        params += [n for n in s.values if n not in params]
    return DynamicsShift(shifts if schedule else (), params=params)
