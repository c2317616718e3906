"""Evaluation episodes on a separate env that mirrors the training env's dynamics."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, SerialEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from fastslow import keys

__all__ = ["evaluate", "evaluate_batch"]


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
    return _stats(returns)


def _stats(returns: list[float]) -> dict[str, float]:
    """Mean, std, min and max of episode returns."""
    r = torch.tensor(returns, dtype=torch.float64)
    return {
        "return_mean": float(r.mean()),
        "return_std": float(r.std(unbiased=False)),
        "return_min": float(r.min()),
        "return_max": float(r.max()),
    }


def evaluate_batch(
    env: SerialEnv,
    policy: Callable[[TensorDictBase], TensorDictBase],
    *,
    episodes: int,
    max_steps: int,
) -> dict[str, float]:
    """:func:`evaluate` on a batch of envs: ``env.batch_size[0]`` episodes at a time.

    One rollout of the batched env runs an episode in each sub-env in lockstep, so a
    policy that plans a batch at once (:class:`~fastslow.planners.PlannerPolicy`) plans
    all of them in one optimization per step. An episode's return sums its rewards up
    to its first ``done``; an env that finishes early is reset by the rollout, and its
    later steps belong to no counted episode. Rounds repeat until ``episodes`` returns
    are in (the surplus of the last round is dropped).

    Args:
        env: A TorchRL ``SerialEnv`` (or ``ParallelEnv``) of evaluation envs.
        policy: A TensorDict policy that takes a batch.
        episodes: Number of episodes.
        max_steps: Step cap per episode.

    Returns:
        As :func:`evaluate`.

    Examples:
        >>> from torchrl.envs import GymEnv, SerialEnv
        >>> from torchrl.envs.utils import RandomPolicy
        >>> env = SerialEnv(2, lambda: GymEnv("Pendulum-v1")); _ = env.set_seed(0)
        >>> out = evaluate_batch(env, RandomPolicy(env.action_spec), episodes=3, max_steps=20)
        >>> sorted(out)
        ['return_max', 'return_mean', 'return_min', 'return_std']
    """
    returns: list[float] = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        while len(returns) < episodes:
            td = env.rollout(max_steps, policy, break_when_any_done=False)
            done = td[keys.NEXT, keys.DONE].reshape(*td.batch_size).int()
            first = (done.cumsum(-1) - done) == 0  # steps up to and with the first done
            reward = td[keys.NEXT, keys.REWARD].reshape(*td.batch_size)
            returns.extend((reward * first).sum(-1).tolist()[: episodes - len(returns)])
    return _stats(returns)
