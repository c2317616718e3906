"""One SAC update as a composable object: loss, optimizers, target update, checks.

TorchRL's ``SACLoss`` computes the losses; this object owns the three Adam optimizers
(actor, critics, entropy coefficient) and the ``SoftUpdate``, as TorchRL's
``sota-implementations/sac`` loop does, with two speed options: fused Adam kernels and
``torch.compile`` of the loss. A non-finite loss stops the update with a message that
names the loss and the update count, before any optimizer step.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase

from fastslow.sac.networks import SACModules

__all__ = ["SACUpdate"]

LOSSES = ("loss_actor", "loss_qvalue", "loss_alpha")


class SACUpdate:
    """``update(batch) -> metrics``: one gradient step of actor, critics and alpha.

    Args:
        sac: The SAC modules.
        learning_rate: Adam learning rate for all three.
        fused: Use fused Adam kernels (one kernel per parameter group).
        compile: ``torch.compile`` the loss computation (first calls pay the compile).

    Examples:
        >>> from tensordict import TensorDict
        >>> from fastslow.sac.networks import make_sac
        >>> sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=16)
        >>> update = SACUpdate(sac)
        >>> batch = TensorDict({"observation": torch.randn(8, 3), "action": torch.rand(8, 1),
        ...     "next": {"observation": torch.randn(8, 3), "reward": torch.randn(8, 1),
        ...              "done": torch.zeros(8, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(8, 1, dtype=torch.bool)}}, [8])
        >>> sorted(update(batch))[:3]
        ['sac/alpha', 'sac/entropy', 'sac/loss_actor']
    """

    def __init__(
        self,
        sac: SACModules,
        *,
        learning_rate: float = 3e-4,
        fused: bool = False,
        compile: bool = False,
    ) -> None:
        self.sac = sac
        loss = sac.loss
        kw: dict[str, Any] = {"lr": learning_rate}
        if fused:
            kw["fused"] = True
        self.actor_opt = torch.optim.Adam(list(loss.actor_network_params.values(True, True)), **kw)
        self.critic_opt = torch.optim.Adam(
            list(loss.qvalue_network_params.values(True, True)), **kw
        )
        self.alpha_opt = torch.optim.Adam([loss.log_alpha], **kw)
        self._loss = torch.compile(loss) if compile else loss
        self.count = 0

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The optimizers by name (for checkpoints)."""
        return {"actor": self.actor_opt, "critic": self.critic_opt, "alpha": self.alpha_opt}

    def __call__(self, batch: TensorDictBase) -> dict[str, float]:
        """Take one update on a batch of transitions; return ``sac/…`` metrics."""
        out = self._loss(batch)
        total = out[LOSSES[0]] + out[LOSSES[1]] + out[LOSSES[2]]
        if not torch.isfinite(total):
            bad = [k for k in LOSSES if not torch.isfinite(out[k])]
            raise FloatingPointError(
                f"SACUpdate: non-finite {', '.join(bad)} at update {self.count}; no step taken"
            )
        for opt in (self.actor_opt, self.critic_opt, self.alpha_opt):
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt in (self.actor_opt, self.critic_opt, self.alpha_opt):
            opt.step()
        self.sac.target_update.step()
        self.count += 1
        return {
            f"sac/{k.removeprefix('loss_') if k in ('alpha', 'entropy') else k}": float(
                out[k].detach()
            )
            for k in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")
        }
