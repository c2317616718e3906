"""The SAC networks run as plain tensor functions: the same arithmetic, no module calls.

A call of the actor through its modules — ``nn.Sequential`` → TorchRL's ``MLP`` → three
``nn.Linear`` and two ``nn.ReLU``, then tensordict's ``NormalParamExtractor`` and its
``biased_softplus`` — is nine ``nn.Module`` calls. On the AMD EPYC of 2026-12-23 that
took 122.9 µs per call at one row (acting) against 81.8 µs for the same ops called
directly, and 99.5 against 71.5 µs at 8 rows and 8 units
(``benchmarks/results/sac-overhead-amd.txt``). The SAC update calls
the actor twice and the collector once per real step, so :class:`PlainActor` runs the
actor's own ``Linear`` weights (the module's parameters themselves, never a copy) with
``torch.nn.functional.linear`` and the activation, then the extractor's mapping, in the
modules' own op order: its outputs are bitwise those of the modules
(``tests/test_sac_plain.py``). Anything it does not recognise (another layer type or
order, a ``Linear`` subclass, a scale mapping other than ``biased_softplus``, a module
hook, also one registered later) falls back to calling the module.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict.nn import NormalParamExtractor
from tensordict.nn.utils import biased_softplus
from torch import Tensor, nn

__all__ = ["PlainActor", "activation_fn", "float32_linear", "linear_layers"]

_ACTIVATIONS = (nn.ReLU, nn.Tanh, nn.ELU, nn.SiLU, nn.LeakyReLU)


def linear_layers(mlp: nn.Module, what: str) -> list[tuple[str, nn.Module | None]]:
    """An MLP's ``Linear`` layers, each with the activation layer that follows it.

    Args:
        mlp: An ``nn.Sequential`` (TorchRL's ``MLP`` is one) of exactly ``Linear``,
            activation, ``Linear``, …, ``Linear`` — ``nn.Linear`` itself, not a subclass;
            activations of one class (each keeps its own instance, e.g. its slope) — with
            no module hooks (a plain-tensor call would not run them).
        what: What the MLP is, for the error message (``"critic"``, ``"actor"``).

    Returns:
        ``[(linear_name, activation_after_it), …]``; the last activation is ``None``.

    Raises:
        TypeError: Naming what makes ``mlp`` something else.

    Examples:
        >>> linear_layers(nn.Sequential(nn.Linear(2, 4), nn.ReLU(), nn.Linear(4, 1)), "critic")
        [('0', ReLU()), ('2', None)]
    """
    if not isinstance(mlp, nn.Sequential):
        raise TypeError(f"FastSACLoss: the {what} must be an MLP (nn.Sequential), got {mlp}")
    children = list(mlp.named_children())
    for i, (name, layer) in enumerate(children):
        linear_slot = i % 2 == 0
        if linear_slot and type(layer) is not nn.Linear:
            raise TypeError(
                f"FastSACLoss: the {what}'s layer {name} is a {type(layer).__name__} where "
                "an nn.Linear belongs (Linear, activation, ..., Linear); use sac.loss=torchrl"
            )
        if not linear_slot and type(layer) not in _ACTIVATIONS:
            raise TypeError(
                f"FastSACLoss: the {what} has a {type(layer).__name__} layer ({name}) where "
                "an activation belongs; only Linear layers with one activation between "
                "them are supported (use sac.loss=torchrl)"
            )
    acts = {type(layer) for _, layer in children[1::2]}
    if not children or len(children) % 2 == 0 or len(acts) > 1:
        raise TypeError(
            f"FastSACLoss: the {what} needs one activation class between Linear layers "
            "and a Linear last layer (use sac.loss=torchrl)"
        )
    if any(_hooks(m) for m in mlp.modules()):
        raise TypeError(
            f"FastSACLoss: the {what} has module hooks, which its plain-tensor forward "
            "would not run (use sac.loss=torchrl)"
        )
    pairs: list[tuple[str, nn.Module | None]] = []
    for i in range(0, len(children), 2):
        act = children[i + 1][1] if i + 1 < len(children) else None
        pairs.append((children[i][0], act))
    return pairs


#: The hook dicts of an ``nn.Module`` that its call consults.
_HOOKS = ("_forward_hooks", "_forward_pre_hooks", "_backward_hooks", "_backward_pre_hooks")


def _hooks(module: nn.Module) -> list[dict[int, object]]:
    """The module's own hook dicts that are not empty."""
    return [d for n in _HOOKS if (d := getattr(module, n, None))]


def _hook_dicts(modules: list[nn.Module]) -> list[dict[int, object]]:
    """Every hook dict that a module call of ``modules`` would consult, global ones too.

    PyTorch adds hooks to these dicts in place, so a hook registered later shows here.
    """
    from torch.nn.modules import module as torch_module

    out: list[dict[int, object]] = [getattr(m, n) for m in modules for n in _HOOKS]
    return out + [getattr(torch_module, "_global" + n) for n in _HOOKS]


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


def float32_linear(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """``F.linear`` in float32 also under a bfloat16 autocast: the first and last layers.

    Under ``sac.precision: bfloat16`` the update runs in ``torch.autocast``, which
    would run every layer's GEMM in bfloat16 (8 bits of mantissa). Two layers must not:

    - the **first** reads raw observations: HalfCheetah's reach 29.7 in the kept
      pretrainings, where bfloat16's spacing is 0.125;
    - the **last** writes Q values (bfloat16 spacing: 1 from 128, 2 from 256) and the actor's
      ``loc``/``scale``, hence every log-probability.

    On the critics of three kept pretrainings (``benchmarks/bf16_qerror.py``, report
    ``benchmarks/results/bf16-qerror.txt``) the mean absolute Q error against float32
    is 0.046–0.055 with these two layers in float32, 0.060–0.111 with only the last,
    0.100–0.265 with none. The hidden-to-hidden GEMM left in bfloat16 is most of the
    arithmetic: per row, 256 · 256 of a critic's (17 + 6) · 256 + 256 · 256 + 256 · 1
    multiply-adds (91 %), 256 · 256 of the actor's 17 · 256 + 256 · 256 + 256 · 12 (90 %).
    Without autocast this is ``F.linear`` itself (bitwise the same op).

    Examples:
        >>> x, w, b = torch.randn(4, 8), torch.randn(2, 8), torch.randn(2)
        >>> with torch.autocast("cpu", dtype=torch.bfloat16):
        ...     float32_linear(x, w, b).dtype
        torch.float32
    """
    if torch.is_autocast_enabled(x.device.type):
        with torch.autocast(x.device.type, enabled=False):
            return nn.functional.linear(x.float(), weight, bias)
    return nn.functional.linear(x, weight, bias)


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
        if not (type(net) is nn.Sequential and len(net) == 2):
            return
        mlp, head = net[0], net[1]
        if type(head) is not NormalParamExtractor:
            return
        mapping = head.scale_mapping
        if not isinstance(mapping, biased_softplus) or type(mapping) is not biased_softplus:
            return
        if not _numbers(mapping.bias, mapping.min_val, head.scale_lb):
            return  # a tensor-valued mapping has its own dtype rules: the module's call
        if not _sequential_forward(mlp):
            return
        try:
            pairs = linear_layers(mlp, "actor")
        except TypeError:
            return
        self._layers = [
            (mlp.get_submodule(name), None if act is None else activation_fn(act))
            for name, act in pairs
        ]
        self._head: NormalParamExtractor = head
        self._mapping: biased_softplus = mapping
        # a hook registered after construction goes into one of these dicts: then the
        # module's call (which runs it) instead of the plain path
        self._hook_dicts = _hook_dicts(list(net.modules()))
        self.plain = True

    def __call__(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """``(loc, scale)`` for observations ``[..., obs_dim]``."""
        autocast = torch.is_autocast_enabled(obs.device.type)
        if not self.plain or any(self._hook_dicts):
            if autocast:  # a network we cannot split by layer: all of it in float32
                with torch.autocast(obs.device.type, enabled=False):
                    loc, scale = self.net(obs.float())
            else:
                loc, scale = self.net(obs)
            return loc, scale
        x = obs
        last = len(self._layers) - 1
        for i, (layer, act) in enumerate(self._layers):
            # the first and last layers in float32 also under autocast (float32_linear)
            edge = autocast and i in (0, last)
            linear = float32_linear if edge else nn.functional.linear
            x = linear(x, layer.weight, layer.bias)  # type: ignore[arg-type]
            if act is not None:
                x = act(x)
        loc, scale = x.chunk(2, -1)
        # biased_softplus, then NormalParamExtractor's lower bound, in their op order
        mapping, lb = self._mapping, self._head.scale_lb
        shift, min_val = mapping.bias, mapping.min_val
        scale = (nn.functional.softplus(scale + shift) + min_val).clamp_min(lb)  # type: ignore[operator, arg-type]
        return loc, scale


def _numbers(*values: object) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _sequential_forward(mlp: nn.Module) -> bool:
    """Whether calling ``mlp`` on one tensor is ``nn.Sequential``'s forward.

    True for a plain ``Sequential`` and for TorchRL's ``MLP`` with an int
    ``out_features`` (no reshape).
    """
    from torchrl.modules import MLP

    if type(mlp) is nn.Sequential:
        return True
    return type(mlp) is MLP and not getattr(mlp, "_reshape_out", True)
