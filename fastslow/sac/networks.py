"""SAC networks and loss, built from TorchRL's own components.

Actor: ``ProbabilisticActor`` over a ``TanhNormal`` whose location and scale come from an
MLP (``NormalParamExtractor``); critics: twin Q ``ValueOperator`` MLPs; loss: TorchRL's
``SACLoss`` with automatic entropy tuning (or :class:`~fastslow.sac.loss.FastSACLoss`,
the same loss on plain tensors, the default); targets: TorchRL's ``SoftUpdate`` (with
the fast loss :class:`~fastslow.sac.replay.FastSoftUpdate`, the same update in one
foreach call). The same construction as TorchRL's ``sota-implementations/sac``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from tensordict import TensorDictBase
from tensordict.nn import (
    InteractionType,
    NormalParamExtractor,
    TensorDictModule,
    TensorDictModuleBase,
)
from tensordict.nn.probabilistic import interaction_type
from torch import Tensor, nn
from torchrl.data import Bounded
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from fastslow import keys
from fastslow.sac.loss import FastSACLoss
from fastslow.sac.plain import PlainActor
from fastslow.sac.replay import FastSoftUpdate

__all__ = ["FastActor", "SACModules", "make_sac"]


class FastActor(TensorDictModuleBase):
    """The SAC actor for acting: the same network and distribution, a fraction of the cost.

    TorchRL's ``ProbabilisticActor`` builds a ``TanhNormal`` distribution object per call:
    about 1 ms per single-observation call on this CPU, ten times the MLP itself, and the
    largest cost of real-env collection in fast mode. This module runs the actor's own
    MLP (shared weights, not a copy) and draws the action as TorchRL's ``TanhNormal``
    does: ``torch.normal(loc, scale)`` (the same RNG draw), a tanh clamped to
    ``1 - resolution``, and the affine map to the bounds; the mean's tanh when the
    exploration type is deterministic. Training still goes through ``SACLoss`` and the
    ``ProbabilisticActor``.

    Args:
        actor: The ``ProbabilisticActor`` of :func:`make_sac`.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl.envs.utils import ExplorationType, set_exploration_type
        >>> sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=16)
        >>> td = TensorDict({"observation": torch.randn(5, 3)}, [5])
        >>> with set_exploration_type(ExplorationType.DETERMINISTIC):
        ...     same = torch.allclose(sac.fast_actor(td.clone())["action"],
        ...                           sac.actor(td.clone())["action"])
        >>> same
        True
    """

    def __init__(self, actor: ProbabilisticActor) -> None:
        super().__init__()
        self.net = actor.module[0].module  # MLP + NormalParamExtractor, shared
        self._net_fn = PlainActor(self.net)  # the same weights, no module calls
        space = actor.spec[keys.ACTION].space if keys.ACTION in actor.spec else actor.spec.space
        low, high = space.low.float(), space.high.float()
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("radius", (high - low) / 2)
        self.affine = bool((low != -1).any() or (high != 1).any())
        self.default = actor.default_interaction_type
        self.in_keys, self.out_keys = [keys.OBSERVATION], [keys.ACTION]

    def action(self, obs: Tensor, *, random: bool | None = None) -> Tensor:
        """Actions for observations ``[..., obs_dim]`` (no TensorDict)."""
        if random is None:
            kind = interaction_type() or self.default
            random = kind == InteractionType.RANDOM
        loc, scale = self._net_fn(obs)
        u = torch.normal(loc, scale) if random else loc
        lim = 1.0 - torch.finfo(u.dtype).resolution
        a = u.tanh().clamp(-lim, lim)
        return self.center + self.radius * a if self.affine else a

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write ``action`` for the TensorDict's ``observation``."""
        with torch.no_grad():
            tensordict.set(keys.ACTION, self.action(tensordict.get(keys.OBSERVATION)))
        return tensordict


@dataclass
class SACModules:
    """The pieces of one SAC agent.

    Attributes:
        actor: TorchRL ``ProbabilisticActor`` (reads ``observation``, writes ``action``).
        fast_actor: :class:`FastActor` on the same weights, for acting.
        qvalue: The Q network template (``SACLoss`` holds the twin copies).
        loss: TorchRL ``SACLoss`` or our :class:`~fastslow.sac.loss.FastSACLoss`.
        target_update: ``SoftUpdate`` of the critics' targets (``FastSoftUpdate`` with
            the fast loss).
    """

    actor: ProbabilisticActor
    qvalue: ValueOperator
    loss: SACLoss
    target_update: SoftUpdate
    fast_actor: FastActor

    def act(self, obs: Tensor) -> Tensor:
        """Deterministic action (the TanhNormal's mode) for plain tensors ``[N, obs]``."""
        with torch.no_grad():
            return self.fast_actor.action(obs, random=False)

    def sample(self, obs: Tensor) -> Tensor:
        """Stochastic action for plain tensors ``[N, obs]``."""
        with torch.no_grad():
            return self.fast_actor.action(obs, random=True)


def make_sac(
    obs_dim: int,
    low: Tensor,
    high: Tensor,
    *,
    hidden_size: int = 256,
    hidden_layers: int = 2,
    gamma: float = 0.99,
    tau: float = 0.005,
    alpha_init: float = 1.0,
    device: str | torch.device = "cpu",
    loss: Literal["fast", "torchrl"] = "fast",
) -> SACModules:
    """Actor, twin critics, ``SACLoss`` and ``SoftUpdate`` for a continuous action box.

    Args:
        obs_dim: Observation size.
        low: Lower action bounds ``[A]``.
        high: Upper action bounds ``[A]``.
        hidden_size: Units per hidden layer (actor and critics).
        hidden_layers: Hidden layers (actor and critics).
        gamma: Discount.
        tau: Soft target-update rate.
        alpha_init: Initial entropy coefficient (tuned automatically).
        device: Device of the networks.
        loss: ``"fast"``: :class:`~fastslow.sac.loss.FastSACLoss` (the same loss on
            plain tensors); ``"torchrl"``: TorchRL's ``SACLoss``, the reference. Both
            have the same parameters, initialisation and ``state_dict``.

    Returns:
        The modules.

    Examples:
        >>> sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=32)
        >>> sac.act(torch.zeros(4, 3)).shape
        torch.Size([4, 1])
    """
    act_dim = low.numel()
    spec = Bounded(low=low.to(device), high=high.to(device), shape=(act_dim,), device=device)
    cells = [hidden_size] * hidden_layers
    actor_net = nn.Sequential(
        MLP(
            in_features=obs_dim,
            out_features=2 * act_dim,
            num_cells=cells,
            activation_class=nn.ReLU,
            device=device,
        ),
        NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=1e-4),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[keys.OBSERVATION], out_keys=[keys.LOC, keys.SCALE]),
        in_keys=[keys.LOC, keys.SCALE],
        spec=spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": spec.space.low, "high": spec.space.high, "tanh_loc": False},
        return_log_prob=False,
    )
    qvalue = ValueOperator(
        MLP(
            in_features=obs_dim + act_dim,
            out_features=1,
            num_cells=cells,
            activation_class=nn.ReLU,
            device=device,
        ),
        in_keys=[keys.OBSERVATION, keys.ACTION],
    )
    if loss not in ("fast", "torchrl"):
        raise ValueError(f"make_sac: loss must be 'fast' or 'torchrl', got {loss!r}")
    loss_cls = FastSACLoss if loss == "fast" else SACLoss
    loss_module = loss_cls(
        actor_network=actor,
        qvalue_network=qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=alpha_init,
        action_spec=spec,
        delay_qvalue=True,
    )
    loss_module.make_value_estimator(gamma=gamma)
    return SACModules(
        actor=actor,
        qvalue=qvalue,
        loss=loss_module,
        target_update=(FastSoftUpdate if loss == "fast" else SoftUpdate)(loss_module, tau=tau),
        fast_actor=FastActor(actor),
    )
