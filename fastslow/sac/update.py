"""One SAC update as a composable object: loss, optimizers, target update, checks.

The loss (our :class:`~fastslow.sac.loss.FastSACLoss` by default, TorchRL's ``SACLoss``
as the reference) computes the three losses; this object owns the three Adam
optimizers (actor, critics, entropy coefficient) and the ``SoftUpdate``, as TorchRL's
``sota-implementations/sac`` loop does: one backward of the summed losses, then the
three steps and the target update. With ``FastSACLoss`` the batch's tensors go straight
into :meth:`~fastslow.sac.loss.FastSACLoss.losses` (no TensorDict in between), and a
batch may come as :class:`~fastslow.sac.replay.Transitions` (what the agents'
:func:`~fastslow.sac.replay.sample_transitions` draws).

Two things read values on the host, and both are optional per update:

- the **NaN guard**: with ``nan_check_every=1`` (the default on CPU, where reading a
  scalar costs microseconds) a non-finite loss stops the update before any optimizer
  step, naming the loss and the update; with ``N > 1`` (the default on CUDA) a device
  flag accumulates and is read every ``N`` updates, and the error names the window
  (a run's ``checkpoint.on_nan: rollback`` then restores the last checkpoint);
- the **metrics**: ``update(batch, metrics=False)`` returns nothing and syncs nothing;
  the agents ask for metrics on the last update of each training call only.

``autocast=torch.bfloat16`` (``sac.precision: bfloat16``) runs the loss's forward
under ``torch.autocast`` with the networks' first and last layers in float32
(:func:`~fastslow.sac.plain.float32_linear`): only the hidden-to-hidden GEMMs (and so
their backward) run in bfloat16, while the weights, their gradients, the Adam state
and every loss term stay float32. On a CPU with bfloat16 units (``avx512_bf16``,
``amx_bf16``) that is more updates per second (``fastslow bench --only sac``,
``sac/bf16``); on one without them bfloat16 GEMMs are emulated and slower. It changes
every update's numerics, so it is an option, not the default; docs/sac.md shows the
learning curves it gives beside float32's.
"""

from __future__ import annotations

import contextlib
from typing import Any, NamedTuple

import torch
from tensordict import TensorDictBase

from fastslow import keys
from fastslow.sac.loss import FastSACLoss
from fastslow.sac.networks import SACModules
from fastslow.sac.replay import Transitions

__all__ = ["SACUpdate"]

LOSSES = ("loss_actor", "loss_qvalue", "loss_alpha")
METRICS = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")


class SACUpdate:
    """``update(batch) -> metrics``: one gradient step of actor, critics and alpha.

    Args:
        sac: The SAC modules.
        learning_rate: Adam learning rate for all three.
        fused: Use fused Adam kernels (one kernel per parameter group).
        compile: ``torch.compile`` the loss computation (first calls pay the compile).
        nan_check_every: Read the non-finite flag every this many updates (``None``: 1
            on CPU, 100 on CUDA). 1 means no step is ever taken on a non-finite loss.
        autocast: ``torch.bfloat16`` to run the hidden-to-hidden GEMMs in bfloat16 (see
            the module docstring; needs :class:`FastSACLoss`); ``None``: float32 only.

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
        >>> update(batch, metrics=False) is None, update.count
        (True, 2)
    """

    def __init__(
        self,
        sac: SACModules,
        *,
        learning_rate: float = 3e-4,
        fused: bool = True,
        compile: bool = False,
        nan_check_every: int | None = None,
        autocast: torch.dtype | None = None,
    ) -> None:
        self.sac = sac
        loss = sac.loss
        if autocast not in (None, torch.bfloat16):
            raise ValueError(f"SACUpdate: autocast must be None or torch.bfloat16, got {autocast}")
        if autocast is not None:
            _check_autocast(loss)
        self.autocast = autocast
        kw: dict[str, Any] = {"lr": learning_rate}
        if fused:
            kw["fused"] = True
        self.actor_opt = torch.optim.Adam(list(loss.actor_network_params.values(True, True)), **kw)
        self.critic_opt = torch.optim.Adam(
            list(loss.qvalue_network_params.values(True, True)), **kw
        )
        self.alpha_opt = torch.optim.Adam([loss.log_alpha], **kw)
        self._opts = (self.actor_opt, self.critic_opt, self.alpha_opt)
        self._fast = isinstance(loss, FastSACLoss)
        self._fused = fused
        fn = loss.losses if self._fast else loss
        self._loss = torch.compile(fn) if compile else fn
        if nan_check_every is None:
            nan_check_every = 1 if loss.log_alpha.device.type == "cpu" else 100
        if nan_check_every < 1:
            raise ValueError(f"SACUpdate: nan_check_every must be >= 1, got {nan_check_every}")
        self.nan_check_every = nan_check_every
        self._bad: torch.Tensor | None = None  # accumulated non-finite flags (N > 1)
        self._bad_since = 0  # the first update the flag covers
        self.count = 0

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The optimizers by name (for checkpoints)."""
        return {"actor": self.actor_opt, "critic": self.critic_opt, "alpha": self.alpha_opt}

    @property
    def fast(self) -> bool:
        """Whether the loss is :class:`FastSACLoss` (batches may come as :class:`Transitions`)."""
        return self._fast

    def losses(self, batch: TensorDictBase | Transitions) -> dict[str, torch.Tensor]:
        """The loss module's outputs for a batch (``loss_*``, ``alpha``, ``entropy``)."""
        if not self._fast:
            if isinstance(batch, Transitions):
                batch = batch.to_tensordict()
            out = self._loss(batch)
            return {k: out[k] for k in METRICS}
        if isinstance(batch, Transitions):  # the learner's hot path: tensors throughout
            values = self._loss(
                batch.observation,
                batch.action,
                batch.reward,
                batch.next_observation,
                batch.terminated,
            )
            return dict(zip(METRICS, values[:5], strict=True))
        tk = self.sac.loss.tensor_keys
        if batch.get(tk.priority_weight, None) is not None:
            raise NotImplementedError(
                "SACUpdate: FastSACLoss does not weight by priority; use sac.loss=torchrl"
            )
        values = self._loss(
            batch.get(keys.OBSERVATION),
            batch.get(tk.action),
            batch.get((keys.NEXT, tk.reward)),
            batch.get((keys.NEXT, keys.OBSERVATION)),
            batch.get((keys.NEXT, tk.terminated)),
        )
        return dict(zip(METRICS, values[:5], strict=True))

    def __call__(
        self, batch: TensorDictBase | Transitions, *, metrics: bool = True
    ) -> dict[str, float] | None:
        """Take one update on a batch of transitions.

        Args:
            batch: Transitions (``observation``, ``action``, ``("next", …)``), as a
                TensorDict or as :class:`~fastslow.sac.replay.Transitions`.
            metrics: Return the ``sac/…`` metrics of this update (reads them on the host).

        Returns:
            The metrics, or ``None`` when ``metrics=False``.

        Raises:
            FloatingPointError: On a non-finite loss (see the module docstring for when).
        """
        if self.autocast is None:
            out = self.losses(batch)
        else:
            with self._autocast():
                out = self.losses(batch)
        total = out[LOSSES[0]] + out[LOSSES[1]] + out[LOSSES[2]]
        if self.nan_check_every == 1:
            if not torch.isfinite(total):
                self._raise(out, f"at update {self.count}; no step taken")
        else:
            bad = ~torch.isfinite(total)
            if self._bad is None:
                self._bad, self._bad_since = bad, self.count
            else:
                self._bad = self._bad | bad
        for opt in self._opts:  # zero_grad(set_to_none=True), without its profiler hooks
            for group in opt.param_groups:
                for p in group["params"]:
                    p.grad = None
        total.backward()
        self._step()
        self.sac.target_update.step()
        self.count += 1
        if self._bad is not None and self.count % self.nan_check_every == 0:
            self.check()
        if not metrics:
            return None
        return {
            f"sac/{k.removeprefix('loss_') if k in ('alpha', 'entropy') else k}": float(
                out[k].detach()
            )
            for k in METRICS
        }

    def _autocast(self) -> contextlib.AbstractContextManager[None]:
        device = self.sac.loss.log_alpha.device.type
        return torch.autocast(device, dtype=self.autocast)  # type: ignore[return-value]

    def _step(self) -> None:
        """The three optimizers' steps: one fused Adam call where that is the same update.

        ``torch.optim.Adam(fused=True).step`` is one ``_foreach_add_`` on the step counts
        and one ``_fused_adam_`` kernel per optimizer, with Python around them: the three
        ``step()`` calls of an update took 497.6 µs against 248.9 µs for the one call
        below at 256 units, 329.2 against 89.8 µs at 8 (AMD EPYC, 2026-12-23,
        ``benchmarks/results/sac-overhead-amd.txt``). When the three share one group
        each with the same hyperparameters, have been stepped once (their state
        exists), and nothing else hooks into ``step`` (an optimizer or global hook, an
        LR scheduler, a patched ``step``, a grad scaler), this issues those two calls
        once for all their parameters: Adam is elementwise, so every parameter and state
        tensor comes out bitwise as from the three steps (``tests/test_sac_plain.py``).
        Anything else — differing learning rates or betas, a parameter without state or
        gradient, a parameter group added later, ``fused=False`` — takes the three
        ``step()`` calls. The one difference left: no ``Optimizer.step#Adam.step``
        profiler label.
        """
        merged = _merged_adam(self._opts) if self._fused else None
        if merged is None:
            for opt in self._opts:
                opt.step()
            return
        params, grads, avgs, sqs, steps, group = merged
        with torch.no_grad():  # as Adam.step (not differentiable)
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(
                params,
                grads,
                avgs,
                sqs,
                [],
                steps,
                amsgrad=False,
                lr=group["lr"],
                beta1=group["betas"][0],
                beta2=group["betas"][1],
                weight_decay=group["weight_decay"],
                eps=group["eps"],
                maximize=False,
                grad_scale=None,
                found_inf=None,
            )

    def check(self) -> None:
        """Read the accumulated non-finite flag now (``nan_check_every > 1``)."""
        if self._bad is not None and bool(self._bad):
            first = self._bad_since
            self._bad = None
            raise FloatingPointError(
                f"SACUpdate: non-finite loss between update {first} and {self.count - 1} "
                f"(checked every {self.nan_check_every} updates)"
            )
        self._bad = None

    def _raise(self, out: dict[str, torch.Tensor], where: str) -> None:
        bad = [k for k in LOSSES if not torch.isfinite(out[k])]
        raise FloatingPointError(f"SACUpdate: non-finite {', '.join(bad)} {where}")


def _check_autocast(loss: object) -> None:
    """Refuse a bfloat16 autocast where it would not run as documented."""
    if not isinstance(loss, FastSACLoss):
        raise ValueError(
            "SACUpdate: autocast needs FastSACLoss (sac.loss=fast), whose first and last "
            "layers and losses stay float32; TorchRL's SACLoss would run them in bfloat16"
        )
    actor = loss._actor_fn
    layers = len(actor._layers) if actor.plain else 0
    if layers < 3 or len(loss._q_keys) < 3:
        raise ValueError(
            "SACUpdate: autocast runs only the hidden-to-hidden GEMMs in bfloat16; the "
            f"actor ({layers or 'not a plain MLP'} Linear layers) and critics "
            f"({len(loss._q_keys)}) need at least 3 each (sac.hidden_layers >= 2)"
        )
    device = loss.log_alpha.device
    if device.type == "cuda" and not torch.cuda.is_bf16_supported():
        raise ValueError(f"SACUpdate: {device} has no bfloat16 support; use sac.precision=float32")


_HYPER = ("lr", "betas", "eps", "weight_decay")


class _AdamBatch(NamedTuple):
    params: list[torch.Tensor]
    grads: list[torch.Tensor]
    exp_avgs: list[torch.Tensor]
    exp_avg_sqs: list[torch.Tensor]
    steps: list[torch.Tensor]
    group: dict[str, Any]


def _merged_adam(opts: tuple[torch.optim.Optimizer, ...]) -> _AdamBatch | None:
    """Parameters, gradients and Adam states of ``opts`` for one fused call.

    ``None`` where one call would not be the same as each optimizer's own ``step()``.
    """
    from torch.optim.optimizer import (
        _global_optimizer_post_hooks,
        _global_optimizer_pre_hooks,
    )

    if _global_optimizer_pre_hooks or _global_optimizer_post_hooks:
        return None
    first = opts[0].param_groups[0]
    hyper = tuple(first[k] for k in _HYPER)
    params: list[torch.Tensor] = []
    grads: list[torch.Tensor] = []
    avgs: list[torch.Tensor] = []
    sqs: list[torch.Tensor] = []
    steps: list[torch.Tensor] = []
    for opt in opts:
        if (
            type(opt) is not torch.optim.Adam
            or len(opt.param_groups) != 1
            or opt._optimizer_step_pre_hooks
            or opt._optimizer_step_post_hooks
            or "step" in vars(opt)  # patched (an LR scheduler counts the steps so)
            or getattr(opt, "grad_scale", None) is not None
            or getattr(opt, "found_inf", None) is not None
        ):
            return None
        group = opt.param_groups[0]
        if (
            not group["fused"]
            or group["amsgrad"]
            or group["maximize"]
            or group["capturable"]
            or group["differentiable"]
            or group["decoupled_weight_decay"]
            or isinstance(group["lr"], torch.Tensor)
            or tuple(group[k] for k in _HYPER) != hyper
        ):
            return None
        for p in group["params"]:
            state = opt.state.get(p)
            if p.grad is None or not state or p.grad.is_sparse:
                return None
            params.append(p)
            grads.append(p.grad)
            avgs.append(state["exp_avg"])
            sqs.append(state["exp_avg_sq"])
            steps.append(state["step"])
    if len({(p.device, p.dtype) for p in params}) != 1 or len({id(p) for p in params}) != len(
        params
    ):
        return None  # one kernel per device and dtype, and no tensor stepped twice
    return _AdamBatch(params, grads, avgs, sqs, steps, first)
