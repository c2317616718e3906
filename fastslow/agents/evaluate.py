"""Evaluation episodes on a separate env that mirrors the training env's dynamics."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from fastslow import keys

__all__ = ["evaluate"]


def evaluate(
    env: EnvBase,
    policy: Callable[[TensorDictBase], TensorDictBase],
    *,
    episodes: int,
    max_steps: int,
) -> dict[str, float]:
    """Run whole episodes with a policy and report their returns.

    The policy runs in TorchRL's deterministic exploration mode (a SAC actor acts with
    its mode); no gradients are taken.

    Args:
        env: The evaluation env (see :func:`fastslow.envs.make_env`, ``schedule=False``).
        policy: A TensorDict policy.
        episodes: Number of episodes.
        max_steps: Step cap per episode (the env's StepCounter normally ends it first).

    Returns:
        ``return_mean``, ``return_std``, ``return_min``, ``return_max`` over the episodes.

    Examples:
        >>> from torchrl.envs import GymEnv
        >>> from torchrl.envs.utils import RandomPolicy
        >>> env = GymEnv("Pendulum-v1"); _ = env.set_seed(0)
        >>> out = evaluate(env, RandomPolicy(env.action_spec), episodes=2, max_steps=20)
        >>> sorted(out)
        ['return_max', 'return_mean', 'return_min', 'return_std']
    """
    returns = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(episodes):
            td = env.rollout(max_steps, policy, break_when_any_done=True)
            returns.append(float(td[keys.NEXT, keys.REWARD].sum()))
    r = torch.tensor(returns, dtype=torch.float64)
    return {
        "return_mean": float(r.mean()),
        "return_std": float(r.std(unbiased=False)),
        "return_min": float(r.min()),
        "return_max": float(r.max()),
    }
