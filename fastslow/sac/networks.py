"""SAC networks and loss, built from TorchRL's own components.

Actor: ``ProbabilisticActor`` over a ``TanhNormal`` whose location and scale come from an
MLP (``NormalParamExtractor``); critics: twin Q ``ValueOperator`` MLPs; loss: TorchRL's
``SACLoss`` with automatic entropy tuning; targets: TorchRL's ``SoftUpdate``. The same
construction as TorchRL's ``sota-implementations/sac``; nothing here re-implements SAC.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import Tensor, nn
from torchrl.data import Bounded
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from fastslow import keys

__all__ = ["SACModules", "make_sac"]


@dataclass
class SACModules:
    """The pieces of one SAC agent.

    Attributes:
        actor: TorchRL ``ProbabilisticActor`` (reads ``observation``, writes ``action``).
        qvalue: The Q network template (``SACLoss`` holds the twin copies).
        loss: TorchRL ``SACLoss``.
        target_update: TorchRL ``SoftUpdate`` of the critics' targets.
    """

    actor: ProbabilisticActor
    qvalue: ValueOperator
    loss: SACLoss
    target_update: SoftUpdate

    def act(self, obs: Tensor) -> Tensor:
        """Deterministic action (the TanhNormal's mode) for plain tensors ``[N, obs]``."""
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = TensorDict({keys.OBSERVATION: obs}, obs.shape[:-1])
            return self.actor(td)[keys.ACTION]

    def sample(self, obs: Tensor) -> Tensor:
        """Stochastic action for plain tensors ``[N, obs]``."""
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            td = TensorDict({keys.OBSERVATION: obs}, obs.shape[:-1])
            return self.actor(td)[keys.ACTION]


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
    loss = SACLoss(
        actor_network=actor,
        qvalue_network=qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=alpha_init,
        action_spec=spec,
        delay_qvalue=True,
    )
    loss.make_value_estimator(gamma=gamma)
    return SACModules(
        actor=actor, qvalue=qvalue, loss=loss, target_update=SoftUpdate(loss, tau=tau)
    )
