"""Where a run's tensors live: the learning parts on ``run.device``, the envs on the CPU.

The real envs (gymnasium's MuJoCo through TorchRL's ``GymEnv``), their transforms and
the collector stay on the CPU: a simulator steps there whatever the device. The model,
SAC, ``D_real``, ``D_art`` and the planners live on the run's device
(:func:`fastslow.experiments.build.build_agent` places them). Two things join the sides:

- :class:`OnDevice` wraps a policy so that it reads the env's CPU TensorDict on its own
  device and writes its action back to the CPU (the collector and evaluation use it);
  the change detectors, env transforms that query the model, move their inputs to the
  model's device themselves.
- :func:`randn` and :func:`randperm` draw from a generator wherever that generator
  lives and move the draw to the device asked for. Every RNG an agent keeps is a CPU
  generator, checkpointed the same way on every device: a planner's candidate noise,
  MBPO's rollout starts and model samples, the fits' splits and shuffles are the same
  draws on a GPU as on the CPU. What the device's own global RNG draws differs: SAC's
  action samples, and the model's samples inside a planner's objective when
  ``planner.deterministic`` is false. SAC's initial weights are drawn on the CPU and
  copied (the same on every device).
"""

from __future__ import annotations

from typing import TypeVar

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

__all__ = ["OnDevice", "on_device", "randn", "randperm"]


def _same(a: torch.device, b: torch.device) -> bool:
    return a.type == b.type and (a.index is None or b.index is None or a.index == b.index)


def randn(
    *size: int,
    generator: torch.Generator | None,
    device: torch.device | str,
    dtype: torch.dtype | None = None,
) -> torch.Tensor:
    """Standard normal draws of shape ``size`` from ``generator``, on ``device``.

    Where the generator lives on another device than ``device`` (a CPU generator, a CUDA
    tensor), it draws on its own device and the result moves: the same numbers on every
    device. Without a generator, the global RNG of ``device`` draws.

    Examples:
        >>> a = randn(2, 3, generator=torch.Generator().manual_seed(0), device="cpu")
        >>> b = torch.randn(2, 3, generator=torch.Generator().manual_seed(0))
        >>> bool((a == b).all())
        True
    """
    device = torch.device(device)
    if generator is None or _same(generator.device, device):
        return torch.randn(*size, generator=generator, device=device, dtype=dtype)
    draw = torch.randn(*size, generator=generator, device=generator.device, dtype=dtype)
    return draw.to(device)


def randperm(
    n: int, *, generator: torch.Generator | None, device: torch.device | str
) -> torch.Tensor:
    """A random permutation of ``range(n)`` from ``generator``, on ``device`` (as :func:`randn`).

    Examples:
        >>> a = randperm(6, generator=torch.Generator().manual_seed(0), device="cpu")
        >>> a.tolist() == torch.randperm(6, generator=torch.Generator().manual_seed(0)).tolist()
        True
    """
    device = torch.device(device)
    if generator is None or _same(generator.device, device):
        return torch.randperm(n, generator=generator, device=device)
    return torch.randperm(n, generator=generator, device=generator.device).to(device)


#: A policy of any kind (a TensorDict module, or TorchRL's ``RandomPolicy``).
P = TypeVar("P")


class OnDevice(TensorDictModuleBase):
    """A policy on ``device`` acting in an env whose TensorDicts are elsewhere (the CPU).

    The env's TensorDict moves to ``device`` for the policy; what the policy wrote (its
    action, a planner's diagnostics) is copied back into the env's TensorDict, on its
    device. Used by
    the runner for the collector and the evaluation episodes when ``run.device`` is not
    the CPU (:func:`on_device`).

    Args:
        policy: A TensorDict policy whose parameters are on ``device``.
        device: Where the policy computes.

    Examples:
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> net = TensorDictModule(torch.nn.Linear(3, 1), ["observation"], ["action"])
        >>> policy = OnDevice(net, "cpu")
        >>> policy(TensorDict({"observation": torch.zeros(2, 3)}, [2]))["action"].shape
        torch.Size([2, 1])
    """

    def __init__(self, policy: TensorDictModuleBase, device: torch.device | str) -> None:
        super().__init__()
        self.policy, self.device = policy, torch.device(device)
        self.in_keys, self.out_keys = list(policy.in_keys), list(policy.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Act on ``device``; the action (and the policy's other outputs) come back."""
        out = self.policy(tensordict.to(self.device))
        home = tensordict.device if tensordict.device is not None else torch.device("cpu")
        return tensordict.update(out.to(home))


def on_device(policy: P, device: torch.device | str) -> P | OnDevice:
    """``policy`` wrapped in :class:`OnDevice`, or as it is on the CPU.

    Policies that are not TensorDict modules (TorchRL's ``RandomPolicy``: it draws from
    the env's action spec) pass unchanged.

    Examples:
        >>> from tensordict.nn import TensorDictModule
        >>> net = TensorDictModule(torch.nn.Linear(3, 1), ["observation"], ["action"])
        >>> on_device(net, "cpu") is net
        True
    """
    device = torch.device(device)
    if device.type == "cpu" or not isinstance(policy, TensorDictModuleBase):
        return policy
    return OnDevice(policy, device)
