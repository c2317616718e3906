"""MBPO branch rollouts: short model rollouts of the policy from real start states.

TorchRL has no MBPO; this is ours (Janner et al. 2019, the paper's ref. [5]). Start
states are sampled from ``D_real``; the policy's actions are rolled through the model
for ``k`` steps (paper: 10) with the model's tensor-level ``predict``; a rollout stops
where the env's done function says the real env would have terminated. The
transitions go to ``D_art``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor

from fastslow import keys
from fastslow.models import GaussianEnsemble, Propagation
from fastslow.sac.termination import DoneFn, never
from fastslow.types import ActionFn

__all__ = ["branch_rollouts"]


@torch.no_grad()
def branch_rollouts(
    model: GaussianEnsemble,
    policy: ActionFn,
    start_obs: Tensor,
    length: int,
    *,
    done_fn: DoneFn = never,
    mode: Propagation = "random_member",
    generator: torch.Generator | None = None,
) -> TensorDict:
    """Roll ``policy`` through ``model`` from each start state for up to ``length`` steps.

    Args:
        model: The ensemble.
        policy: Stochastic policy on tensors, ``[N, obs] -> [N, act]``.
        start_obs: ``[N, obs_dim]`` start states (from ``D_real``).
        length: Rollout length ``k``.
        done_fn: ``next_obs [N, obs] -> terminated [N]``.
        mode: Model propagation (``fixed_member`` keeps one member per rollout).
        generator: RNG for the model's samples.

    Returns:
        A flat TensorDict of the transitions (``observation``, ``action``,
        ``("next", "observation")``, ``("next", "reward")``, ``("next", "done")``,
        ``("next", "terminated")``), at most ``N * length`` of them, none after a
        termination.

    Examples:
        >>> model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=8)
        >>> td = branch_rollouts(model, lambda o: torch.zeros(o.shape[0], 1),
        ...                      torch.zeros(5, 3), length=4)
        >>> td.shape
        torch.Size([20])
    """
    obs = start_obs.float()
    n = obs.shape[0]
    members = model.assign_members(n, generator) if mode == "fixed_member" else None
    alive = torch.ones(n, dtype=torch.bool, device=obs.device)
    steps = []
    for _ in range(length):
        action = policy(obs)
        nxt, rew = model.predict(obs, action, mode=mode, members=members, generator=generator)
        term = done_fn(nxt)
        steps.append((alive.clone(), obs, action, nxt, rew, term))
        alive = alive & ~term
        if not alive.any():
            break
        obs = nxt
    keep = torch.stack([s[0] for s in steps])  # [T, N]
    cat = lambda i: torch.stack([s[i] for s in steps])[keep]  # noqa: E731
    term = cat(5).unsqueeze(-1)
    return TensorDict(
        {
            keys.OBSERVATION: cat(1),
            keys.ACTION: cat(2),
            keys.NEXT: {
                keys.OBSERVATION: cat(3),
                keys.REWARD: cat(4),
                keys.TERMINATED: term,
                keys.DONE: term.clone(),
            },
        },
        batch_size=[int(keep.sum())],
    )
