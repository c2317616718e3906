"""The SAC networks run as plain tensor functions: the same arithmetic, no module calls.

A call of the actor through its modules — ``nn.Sequential`` → TorchRL's ``MLP`` → three
``nn.Linear`` and two ``nn.ReLU``, then tensordict's ``NormalParamExtractor`` and its
``biased_softplus`` — is nine ``nn.Module`` calls. On the AMD EPYC of 2026-12-23 that
took 132 µs per call at 8 rows and 8 units, where the same ops called directly take
about 60 µs less (``benchmarks/results/sac-overhead-amd.txt``). The SAC update calls
the actor twice and the collector once per real step, so :class:`PlainActor` runs the
actor's own ``Linear`` weights (the module's parameters themselves, never a copy) with
``torch.nn.functional.linear`` and the activation, then the extractor's mapping, in the
modules' own op order: its outputs are bitwise those of the modules
(``tests/test_sac_loss.py``). Anything it does not recognise (another layer type, a
scale mapping other than ``biased_softplus``) falls back to calling the module.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict.nn import NormalParamExtractor
from tensordict.nn.utils import biased_softplus
from torch import Tensor, nn

__all__ = ["PlainActor", "activation_fn", "linear_layers"]

_ACTIVATIONS = (nn.ReLU, nn.Tanh, nn.ELU, nn.SiLU, nn.LeakyReLU)


def linear_layers(mlp: nn.Module, what: str) -> tuple[list[str], nn.Module]:
    """Names of an MLP's ``Linear`` layers and its (single kind of) activation layer.

    Args:
        mlp: An ``nn.Sequential`` of ``Linear`` layers with one activation class between
            them (TorchRL's ``MLP`` is one), ending in a ``Linear``.
        what: What the MLP is, for the error message (``"critic"``, ``"actor"``).

    Returns:
        The ``Linear`` layers' child names in order, and the first activation layer.

    Raises:
        TypeError: Naming the layer that makes ``mlp`` something else.

    Examples:
        >>> linear_layers(nn.Sequential(nn.Linear(2, 4), nn.ReLU(), nn.Linear(4, 1)), "critic")
        (['0', '2'], ReLU())
    """
    if not isinstance(mlp, nn.Sequential):
        raise TypeError(f"FastSACLoss: the {what} must be an MLP (nn.Sequential), got {mlp}")
    names: list[str] = []
    acts: list[nn.Module] = []
    for name, layer in mlp.named_children():
        if isinstance(layer, nn.Linear):
            names.append(name)
        elif isinstance(layer, _ACTIVATIONS):
            acts.append(layer)
        else:
            raise TypeError(
                f"FastSACLoss: the {what} has a {type(layer).__name__} layer; only Linear "
                "layers and one activation are supported (use sac.loss=torchrl)"
            )
    if len({type(a) for a in acts}) != 1 or not isinstance(mlp[-1], nn.Linear):
        raise TypeError(
            f"FastSACLoss: the {what} needs one activation class between Linear layers "
            "and a Linear last layer (use sac.loss=torchrl)"
        )
    return names, acts[0]


def activation_fn(layer: nn.Module) -> Callable[[Tensor], Tensor]:
    """The activation layer as a function.

    ``torch.relu`` / ``torch.tanh`` for those two (what their modules call), the layer
    itself otherwise (it may hold a slope).

    Examples:
        >>> activation_fn(nn.ReLU()) is torch.relu
        True
    """
    if type(layer) is nn.ReLU:
        return torch.relu
    if type(layer) is nn.Tanh:
        return torch.tanh
    return layer


class PlainActor:
    """``loc, scale = actor(obs)`` without module calls, bitwise the modules' outputs.

    Args:
        net: The actor's network: ``nn.Sequential(MLP, NormalParamExtractor)`` as
            :func:`~fastslow.sac.make_sac` builds it. Any other network is called as a
            module (``plain`` is then ``False``).

    Examples:
        >>> net = nn.Sequential(nn.Sequential(nn.Linear(3, 8), nn.ReLU(), nn.Linear(8, 2)),
        ...                     NormalParamExtractor())
        >>> actor = PlainActor(net)
        >>> obs = torch.randn(4, 3)
        >>> actor.plain, all(torch.equal(a, b) for a, b in zip(actor(obs), net(obs)))
        (True, True)
    """

    def __init__(self, net: nn.Module) -> None:
        self.net = net
        self.plain = False
        if not (isinstance(net, nn.Sequential) and len(net) == 2):
            return
        mlp, head = net[0], net[1]
        if type(head) is not NormalParamExtractor:
            return
        mapping = head.scale_mapping
        if not isinstance(mapping, biased_softplus) or type(mapping) is not biased_softplus:
            return
        try:
            names, act = linear_layers(mlp, "actor")
        except TypeError:
            return
        if not _sequential_forward(mlp):
            return
        self._linears: list[nn.Linear] = [mlp.get_submodule(n) for n in names]  # type: ignore[misc]
        self._act = activation_fn(act)
        shift, min_val = mapping.bias, mapping.min_val
        if not (isinstance(shift, (int, float)) and isinstance(min_val, (int, float))):
            return  # a tensor-valued mapping: its own dtype rules, so the module's call
        self._shift, self._min_val = float(shift), float(min_val)
        lb = head.scale_lb
        if not isinstance(lb, (int, float)):
            return
        self._scale_lb = float(lb)
        self.plain = True

    def __call__(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """``(loc, scale)`` for observations ``[..., obs_dim]``."""
        if not self.plain:
            loc, scale = self.net(obs)
            return loc, scale
        x = obs
        last = len(self._linears) - 1
        for i, layer in enumerate(self._linears):
            x = nn.functional.linear(x, layer.weight, layer.bias)
            if i < last:
                x = self._act(x)
        loc, scale = x.chunk(2, -1)
        # biased_softplus, then NormalParamExtractor's lower bound, in their op order
        scale = (nn.functional.softplus(scale + self._shift) + self._min_val).clamp_min(
            self._scale_lb
        )
        return loc, scale


def _sequential_forward(mlp: nn.Module) -> bool:
    """Whether calling ``mlp`` on one tensor is ``nn.Sequential``'s forward.

    True for a plain ``Sequential`` and for TorchRL's ``MLP`` with an int
    ``out_features`` (no reshape).
    """
    from torchrl.modules import MLP

    if type(mlp) is nn.Sequential:
        return True
    return type(mlp) is MLP and not getattr(mlp, "_reshape_out", True)
