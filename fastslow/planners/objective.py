"""The planning objective: expected discounted return of action sequences on the model.

``J(a_0..a_{H-1}) = E[ sum_t gamma^t r(s_t, a_t) | s_0 ]`` (paper Eq. 4), estimated with
particles through the ensemble. Candidates are arranged per member, ``[M, P * k, ·]``:
every candidate is evaluated by each of the ``M`` members used (the elites, or all
members) ``k`` times (TS-inf propagation: a particle stays with its member), and the
returns are averaged. The loop over the horizon calls the model's tensor-level
:meth:`~fastslow.models.GaussianEnsemble.step_members` and nothing else, so
``torch.compile`` can fuse it. A ``bfloat16`` option runs the network passes on a
bfloat16 copy of the weights (refreshed whenever the model's weights change) while the
state and the returns stay float32. The rollouts run on a snapshot of just the members
used, so no step gathers member weights.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from fastslow.models import FoldedMeanModel, GaussianEnsemble, WeightsVersion

__all__ = ["ModelReturn"]


class ModelReturn:
    """Expected discounted return of candidate sequences from one start state.

    Args:
        model: The ensemble.
        particles: Particles per candidate per member ``k``.
        discount: ``gamma``.
        all_members: Use every member instead of the elites.
        deterministic: Step with Gaussian means (no sampling noise).
        terminal_value: Optional ``V(s_H)`` ``[N, obs_dim] -> [N]`` added with weight
            ``gamma**H`` (off by default; beyond the paper).
        dtype: ``torch.float32`` or ``torch.bfloat16`` for the network passes.
        compile: ``torch.compile`` the rollout loop (first call pays the compile).

    Examples:
        >>> model = GaussianEnsemble(3, 1, members=2, elites=2, hidden_size=16)
        >>> J = ModelReturn(model, particles=1)
        >>> J(torch.zeros(3), torch.zeros(10, 5, 1)).shape
        torch.Size([10])
    """

    def __init__(
        self,
        model: GaussianEnsemble,
        *,
        particles: int = 1,
        discount: float = 1.0,
        all_members: bool = False,
        deterministic: bool = False,
        terminal_value: Callable[[Tensor], Tensor] | None = None,
        dtype: torch.dtype = torch.float32,
        compile: bool = False,
    ) -> None:
        if dtype not in (torch.float32, torch.bfloat16):
            raise ValueError(f"ModelReturn: dtype must be float32 or bfloat16, got {dtype}")
        self.model, self.particles, self.discount = model, particles, discount
        self.all_members, self.deterministic = all_members, deterministic
        self.terminal_value, self.dtype = terminal_value, dtype
        self._shadow: GaussianEnsemble | FoldedMeanModel | None = None
        self._shadow_version: WeightsVersion | None = None
        self._rollout = (
            torch.compile(self._rollout_impl, dynamic=False) if compile else self._rollout_impl
        )

    def members(self) -> Tensor:
        """The members that evaluate every candidate."""
        m = self.model
        return (
            torch.arange(m.members, device=m.elite_idx.device) if self.all_members else m.elite_idx
        )

    def network(self) -> GaussianEnsemble | FoldedMeanModel:
        """What the rollouts run on.

        A snapshot of the members used (:meth:`members`, in order), so the rollout
        never gathers member weights per step: deterministic planning runs on a
        :class:`~fastslow.models.FoldedMeanModel` (normalisers folded into the
        weights), sampled planning on :meth:`GaussianEnsemble.subset
        <fastslow.models.GaussianEnsemble.subset>`, either in ``dtype``. Snapshots are
        rebuilt whenever the model's weights or buffers (the elites among them) change.
        """
        version = self._shadow_version
        if self._shadow is None or version is None or not version.matches(self.model):
            members = self.members()
            self._shadow = (
                FoldedMeanModel(self.model, self.dtype, members=members)
                if self.deterministic
                else self.model.subset(members, self.dtype, out=self._ensemble_shadow())
            )
            self._shadow_version = self.model.version()
        return self._shadow

    def _ensemble_shadow(self) -> GaussianEnsemble | None:
        return self._shadow if isinstance(self._shadow, GaussianEnsemble) else None

    def _rollout_impl(
        self,
        model: GaussianEnsemble | FoldedMeanModel,
        obs: Tensor,
        actions: Tensor,
        members: Tensor | None,
    ) -> Tensor:
        # obs [M, N, D]; actions [M, N, H, A] -> returns [M, N]
        ret = torch.zeros(obs.shape[:2], device=obs.device)
        scale = 1.0
        for t in range(actions.shape[2]):
            obs, rew = model.step_members(
                obs, actions[:, :, t], members, deterministic=self.deterministic
            )
            ret.add_(rew.squeeze(-1), alpha=scale)
            scale *= self.discount
        if self.terminal_value is not None:
            ret = ret + scale * self.terminal_value(obs.reshape(-1, obs.shape[-1])).reshape(
                ret.shape
            )
        return ret

    @torch.no_grad()
    def __call__(self, obs: Tensor, actions: Tensor) -> Tensor:
        """Returns of candidate sequences from start states.

        Args:
            obs: ``[obs_dim]`` one start state, or ``[E, obs_dim]`` one per env.
            actions: ``[P, H, A]`` candidates (one state), or ``[E, P, H, A]``.

        Returns:
            ``[P]``, or ``[E, P]``: each candidate's return from its env's state. A batch
            of envs runs as one rollout (``E * P * k`` particles per member).
        """
        batched = obs.dim() == 2
        if obs.shape[-1:] != (self.model.obs_dim,) or obs.dim() not in (1, 2):
            raise ValueError(
                f"ModelReturn: expected obs [{self.model.obs_dim}] or [E, "
                f"{self.model.obs_dim}], got {tuple(obs.shape)}"
            )
        obs_b = obs[None] if not batched else obs
        acts_b = actions[None] if not batched else actions
        e, p, h, a = acts_b.shape
        if obs_b.shape[0] != e:
            raise ValueError(f"ModelReturn: {obs_b.shape[0]} start states for {e} envs' candidates")
        members = self.members()
        m, k = members.numel(), self.particles
        acts = acts_b.reshape(e * p, h, a).unsqueeze(0).expand(m, e * p, h, a)
        if k > 1:
            acts = acts.repeat_interleave(k, dim=1)
        start = obs_b.float().repeat_interleave(p * k, dim=0).expand(m, e * p * k, obs.shape[-1])
        ret = self._rollout(self.network(), start, acts, None)  # the snapshot's members
        out = ret.reshape(m, e, p, k).mean((0, 3))
        return out if batched else out[0]
