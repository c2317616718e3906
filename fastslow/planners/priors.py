"""Where the planner's sampling distribution starts: zero, or the SAC policy.

The paper's *SAC-adjusted planner* (Sec. IV-C) centres CEM's sampling distribution on
what the SAC policy would do: roll the actor through the model from the current state
and use the resulting action sequence as the initial mean. Optionally, samples of the
policy's own distribution join the first iteration's candidates.
"""

from __future__ import annotations

import torch
from torch import Tensor

from fastslow.models import GaussianEnsemble, WeightsVersion
from fastslow.types import ActionFn

__all__ = ["ActionFn", "PolicyPrior", "ZeroPrior"]


class ZeroPrior:
    """No prior: the planner starts from its warm start, or the action range's centre.

    Examples:
        >>> ZeroPrior()(torch.zeros(3)) is None
        True
    """

    def __call__(self, obs: Tensor) -> Tensor | None:
        """No mean."""
        return None

    def samples(self, obs: Tensor) -> Tensor | None:
        """No extra candidates."""
        return None


class PolicyPrior:
    """The SAC-adjusted prior: the policy's action sequence through the model.

    Args:
        model: The ensemble.
        act: Deterministic policy (e.g. the SAC actor's mode), tensors in and out.
        horizon: Planning horizon ``H``.
        sample: Stochastic policy for extra candidates (``None``: none).
        num_samples: Extra candidates drawn with ``sample``.

    Examples:
        >>> model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=16)
        >>> prior = PolicyPrior(model, lambda o: torch.tanh(o[:, :1]), horizon=4)
        >>> prior(torch.zeros(3)).shape
        torch.Size([4, 1])
    """

    def __init__(
        self,
        model: GaussianEnsemble,
        act: ActionFn,
        horizon: int,
        *,
        sample: ActionFn | None = None,
        num_samples: int = 0,
    ) -> None:
        self.model, self.act, self.horizon = model, act, horizon
        self.sample_fn, self.num_samples = sample, num_samples
        self._snapshot: GaussianEnsemble | None = None
        self._snapshot_version: WeightsVersion | None = None

    def elite_snapshot(self) -> GaussianEnsemble:
        """The model's elites as a snapshot, rebuilt whenever the model changes.

        ``predict(mode="mean")`` on the ensemble gathers the elites' weight and bias of
        every layer at every call (15 calls per plan at horizon 15); the rollout runs on
        :meth:`GaussianEnsemble.subset` of the elites instead, refreshed in place when
        the model no longer matches its :meth:`GaussianEnsemble.version`. On the CPU
        its sequences were bitwise those of ``predict(mode="mean")`` in every case
        tried (``tests/test_planners.py``, and the recipes' 7-member ensemble in
        ``benchmarks/prior_snapshot.py``); on a GPU the head's different memory layout
        may change the last bits.
        """
        version = self._snapshot_version
        if self._snapshot is None or version is None or not version.matches(self.model):
            self._snapshot = self.model.subset(self.model.elite_idx, out=self._snapshot)
            self._snapshot_version = self.model.version()
        return self._snapshot

    @torch.no_grad()
    def _roll(self, obs: Tensor, policy: ActionFn) -> Tensor:
        net = self.elite_snapshot()
        k = net.members
        actions = []
        for _ in range(self.horizon):
            a = policy(obs)
            actions.append(a)
            # the mean over the elites of their means: the ensemble's predict(mode="mean")
            nxt, _ = net.step_members(
                obs.expand(k, *obs.shape), a.expand(k, *a.shape), None, deterministic=True
            )
            obs = nxt.mean(0)
        return torch.stack(actions, 1)  # [N, H, A]

    def __call__(self, obs: Tensor) -> Tensor:
        """The policy's sequence on the model's mean, ``[H, A]`` (or ``[E, H, A]``).

        From ``obs [obs_dim]``, or ``[E, obs_dim]`` for a batch of envs (one rollout).
        """
        if obs.dim() == 2:
            return self._roll(obs.float(), self.act)
        return self._roll(obs.float()[None], self.act)[0]

    def samples(self, obs: Tensor) -> Tensor | None:
        """``[num_samples, H, A]`` (``[E, num_samples, H, A]``) policy rollouts, or ``None``."""
        if self.sample_fn is None or self.num_samples <= 0:
            return None
        if obs.dim() == 2:
            k = self.num_samples
            seqs = self._roll(obs.float().repeat_interleave(k, dim=0), self.sample_fn)
            return seqs.reshape(obs.shape[0], k, *seqs.shape[1:])
        return self._roll(obs.float().expand(self.num_samples, -1), self.sample_fn)
