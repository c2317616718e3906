"""The SAC loss on plain tensors: TorchRL's ``SACLoss``, computed without its overhead.

TorchRL's ``SACLoss`` is the reference; a SAC update through it spends a large share of
its time outside arithmetic: it builds TensorDicts per call, runs the twin critics by
``vmap`` over expanded inputs (``bmm`` plus copies) and, through ``TensorDictModule``,
probes for pandas on every output (docs/performance.md, "SAC"). :class:`FastSACLoss`
*is* a ``SACLoss`` — same constructor, parameters, target parameters, value estimator,
``set_keys``, ``state_dict`` (a checkpoint loads into either) and ``SoftUpdate`` — whose
forward does the same arithmetic on plain tensors:

- the actor's own network gives ``loc, scale``; the TanhNormal sample and its
  log-probability are written out as TorchRL computes them (one ``normal_`` draw per
  batch, a tanh clamped to ``1 - resolution``, the Normal log-density minus the tanh
  Jacobian ``2 (log 2 - u - softplus(-2u))``, the affine map for non-unit bounds);
- the twin critics are one batched network: their stacked weights ``[2, out, in]``
  (the ``SACLoss`` parameters themselves) in one GEMM for the first layer and ``baddbmm``
  after it, no ``vmap``, no expanded copies;
- the TD(0) target ``r + gamma (1 - terminated) min_k (Q'_k(s', a') - alpha log pi(a'|s'))``,
  as SACLoss's TD0 estimator.

Nothing syncs with the host. :meth:`FastSACLoss.losses` takes and returns tensors
(the update's hot path); :meth:`FastSACLoss.forward` reads and writes TensorDicts like
``SACLoss`` (it also writes the TD error under the ``priority`` key). Tested equal to
``SACLoss`` (each loss and every parameter's gradient, with and without terminal
transitions) in ``tests/test_sac_loss.py``; ``sac.loss: torchrl`` selects the reference.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential, TensorDictModule
from torch import Tensor, nn
from torchrl.modules import TanhNormal
from torchrl.objectives import SACLoss
from torchrl.objectives.utils import ValueEstimators

from fastslow import keys
from fastslow.sac.plain import PlainActor, activation_fn, float32_linear, linear_layers

__all__ = ["FastSACLoss", "SACLosses"]

_LOG2 = math.log(2.0)
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))

#: ``(loss_actor, loss_qvalue, loss_alpha, alpha, entropy, td_error)`` of one batch.
SACLosses = tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]


class FastSACLoss(SACLoss):
    """TorchRL's ``SACLoss`` with a plain-tensor forward (twin critics, TD(0), no vmap).

    Takes the same arguments as ``SACLoss`` for an actor of the shape
    :func:`~fastslow.sac.make_sac` builds (``ProbabilisticActor`` over a ``TanhNormal``
    whose ``loc, scale`` come from one ``TensorDictModule``) and MLP critics; anything
    else fails at construction, naming what is missing. Only the TD(0) value estimator
    (``SACLoss``'s default) and the v2 loss (no state-value network) are supported.

    Examples:
        >>> from fastslow.sac import make_sac
        >>> sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=16, loss="fast")
        >>> type(sac.loss).__name__
        'FastSACLoss'
        >>> batch = TensorDict({"observation": torch.randn(8, 3), "action": torch.rand(8, 1),
        ...     "next": {"observation": torch.randn(8, 3), "reward": torch.randn(8, 1),
        ...              "done": torch.zeros(8, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(8, 1, dtype=torch.bool)}}, [8])
        >>> out = sac.loss(batch)
        >>> sorted(out.keys())
        ['alpha', 'entropy', 'loss_actor', 'loss_alpha', 'loss_qvalue']
        >>> out["loss_qvalue"].shape
        torch.Size([])
    """

    def __init__(
        self,
        actor_network: ProbabilisticTensorDictSequential,
        qvalue_network: TensorDictModule,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("value_network") is not None:
            raise TypeError("FastSACLoss: the v1 loss (a value network) is not supported")
        if kwargs.get("num_qvalue_nets", 2) < 1:
            raise ValueError("FastSACLoss: num_qvalue_nets must be >= 1")
        for key in ("reduction", "skip_done_states"):
            if kwargs.get(key) not in (None, "mean", False):
                raise ValueError(f"FastSACLoss: {key}={kwargs[key]!r} is not supported")
        if kwargs.get("loss_function", "smooth_l1") != "l2":
            raise ValueError(
                "FastSACLoss: computes the squared-error critic loss only; pass "
                f"loss_function='l2' (got {kwargs.get('loss_function', 'smooth_l1')!r}, "
                "SACLoss's default is 'smooth_l1'), or use sac.loss=torchrl"
            )
        super().__init__(actor_network, qvalue_network, **kwargs)
        params_module, dist_module = actor_network.module[0], actor_network.module[-1]
        if getattr(dist_module, "distribution_class", None) is not TanhNormal:
            raise TypeError("FastSACLoss: the actor must sample from torchrl's TanhNormal")
        dist_kw = dict(dist_module.distribution_kwargs)
        if dist_kw.get("tanh_loc", False) or not dist_kw.get("safe_tanh", True):
            raise TypeError("FastSACLoss: TanhNormal(tanh_loc=True / safe_tanh=False) unsupported")
        if len(params_module.in_keys) != 1 or len(params_module.out_keys) != 2:
            raise TypeError(
                "FastSACLoss: the actor's first module must map one observation key to "
                f"(loc, scale), got {params_module.in_keys} -> {params_module.out_keys}"
            )
        # The actor's network module holds the very parameters of actor_network_params
        # (not registered again: the state_dict stays SACLoss's). Build the loss on its
        # device (make_sac does) rather than moving it: .to() would part the two.
        self.__dict__["_actor_net"] = params_module.module
        self.__dict__["_actor_fn"] = PlainActor(params_module.module)
        self._obs_key = params_module.in_keys[0]
        low = torch.as_tensor(dist_kw.get("low", -1.0), dtype=torch.float32)
        high = torch.as_tensor(dist_kw.get("high", 1.0), dtype=torch.float32)
        self._affine = bool((low != -1).any() or (high != 1).any())
        device = self.log_alpha.device
        # not persistent: the state_dict stays SACLoss's, so checkpoints load into either
        self.register_buffer("_act_center", ((high + low) / 2).to(device), persistent=False)
        self.register_buffer("_act_radius", ((high - low) / 2).to(device), persistent=False)
        self.register_buffer("_log_radius", self._act_radius.log(), persistent=False)
        q_in = list(qvalue_network.in_keys)
        if q_in != [self._obs_key, self.tensor_keys.action]:
            raise TypeError(
                f"FastSACLoss: the critic must read [{self._obs_key!r}, "
                f"{self.tensor_keys.action!r}], got {q_in}"
            )
        mlp = qvalue_network.module
        pairs = linear_layers(mlp, "critic")
        self._q_keys = [(("module", n, "weight"), ("module", n, "bias")) for n, _ in pairs]
        # each layer's own activation instance (a LeakyReLU keeps its slope)
        self.__dict__["_q_acts"] = [activation_fn(a) for _, a in pairs if a is not None]

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hp: Any) -> None:
        """As ``SACLoss``; only TD(0) (the default), whose target the fast path computes.

        Any other type, an estimator instance or class among them, is refused before
        ``SACLoss`` sees it, so this returns ``None``, as ``SACLoss`` does for TD(0).
        """
        if value_type not in (None, ValueEstimators.TD0):
            raise ValueError(
                f"FastSACLoss computes the TD(0) target only, got {value_type}; "
                "use sac.loss=torchrl for other estimators"
            )
        super().make_value_estimator(value_type, **hp)

    # ------------------------------------------------------------------ tensor pieces
    def _sample(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """Reparameterised TanhNormal action and its log-probability, as TorchRL draws."""
        loc, scale = self._actor_fn(obs)
        u = loc + torch.empty_like(loc).normal_() * scale  # Normal.rsample
        log_prob = (-((u - loc) ** 2) / (2 * scale**2) - scale.log() - _LOG_SQRT_2PI).sum(-1)
        log_prob = log_prob - (2.0 * (_LOG2 - u - nn.functional.softplus(-2.0 * u))).sum(-1)
        lim = 1.0 - torch.finfo(u.dtype).resolution
        action = _SafeTanh.apply(u, lim)
        if self._affine:
            action = self._act_center + self._act_radius * action
            # per action dimension, also for scalar bounds
            log_prob = log_prob - self._log_radius.expand_as(u).sum(-1)
        return action, log_prob

    def _critics(self, params: TensorDictBase) -> list[tuple[Tensor, Tensor]]:
        return [(params.get(w), params.get(b)) for w, b in self._q_keys]

    def _q(self, layers: list[tuple[Tensor, Tensor]], obs: Tensor, act: Tensor) -> Tensor:
        """All critics at once: ``[K, B]`` for ``obs [B, o]``, ``act [B, a]``."""
        x = torch.cat([obs, act], -1)
        w, b = layers[0]
        k, out = w.shape[0], w.shape[1]
        # raw observations in: float32 also under autocast (float32_linear)
        h = float32_linear(x, w.reshape(k * out, -1), b.reshape(k * out))
        h = h.view(-1, k, out).transpose(0, 1)  # [K, B, out]
        last = len(self._q_acts) - 1
        for i, ((w, b), act) in enumerate(zip(layers[1:], self._q_acts, strict=True)):
            if i == last and torch.is_autocast_enabled(h.device.type):
                # the output layer in float32 under a bfloat16 autocast (see
                # fastslow.sac.plain.float32_linear): Q values keep their precision
                with torch.autocast(h.device.type, enabled=False):
                    h = torch.baddbmm(b.unsqueeze(1), act(h).float(), w.transpose(1, 2))
            else:
                h = torch.baddbmm(b.unsqueeze(1), act(h), w.transpose(1, 2))
        return h.squeeze(-1)

    def losses(
        self, obs: Tensor, action: Tensor, reward: Tensor, next_obs: Tensor, terminated: Tensor
    ) -> SACLosses:
        """The SAC losses of a batch of plain tensors (no TensorDict, no host sync).

        Args:
            obs: ``[B, obs_dim]``.
            action: ``[B, act_dim]``.
            reward: ``[B]`` or ``[B, 1]``.
            next_obs: ``[B, obs_dim]``.
            terminated: ``[B]`` or ``[B, 1]`` bool (done without bootstrapping).

        Returns:
            ``(loss_actor, loss_qvalue, loss_alpha, alpha, entropy, td_error [B])``.
        """
        alpha = self._alpha
        gamma = self.value_estimator.gamma
        q_params = self._critics(self.qvalue_network_params)
        with torch.no_grad():  # TD(0) target on the target critics
            next_action, next_log_prob = self._sample(next_obs)
            next_q = self._q(
                self._critics(self.target_qvalue_network_params), next_obs, next_action
            )
            next_value = (next_q - alpha * next_log_prob).min(0)[0]
            not_done = (~terminated.reshape(-1)).to(next_value.dtype)
            target = reward.reshape(-1) + gamma * not_done * next_value
        q = self._q(q_params, obs, action)
        loss_qvalue = (q - target).pow(2).sum(0).mean()
        new_action, log_prob = self._sample(obs)
        q_pi = self._q([(w.detach(), b.detach()) for w, b in q_params], obs, new_action)
        loss_actor = (alpha * log_prob - q_pi.min(0)[0]).mean()
        log_prob = log_prob.detach()
        entropy_target = self.target_entropy
        if entropy_target is None:  # as SACLoss: no entropy tuning term
            loss_alpha = torch.zeros((), device=log_prob.device)
        else:
            loss_alpha = (-self.log_alpha * (log_prob + entropy_target)).mean()
        td_error = (q.detach() - target).abs().max(0)[0]
        return loss_actor, loss_qvalue, loss_alpha, alpha, -log_prob.mean(), td_error

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """``SACLoss``'s interface: losses, ``alpha`` and ``entropy`` as a TensorDict."""
        if self.use_prioritized_weights in (
            True,
            "auto",
        ) and self.tensor_keys.priority_weight in tensordict.keys(include_nested=True):
            raise NotImplementedError(
                "FastSACLoss: prioritized-replay weights are not supported; use sac.loss=torchrl"
            )
        tk = self.tensor_keys
        actor, qvalue, alpha_loss, alpha, entropy, td_error = self.losses(
            tensordict.get(self._obs_key),
            tensordict.get(tk.action),
            tensordict.get((keys.NEXT, tk.reward)),
            tensordict.get((keys.NEXT, self._obs_key)),
            tensordict.get((keys.NEXT, tk.terminated)),
        )
        tensordict.set(tk.priority, td_error)
        return TensorDict(
            {
                "loss_actor": actor,
                "loss_qvalue": qvalue,
                "loss_alpha": alpha_loss,
                "alpha": alpha,
                "entropy": entropy,
            },
            batch_size=[],
        )


class _SafeTanh(torch.autograd.Function):
    """``tanh(u)`` clamped to ``±lim``, with the gradient of the clamped value.

    TorchRL's ``safetanh_noeps``: the clamp keeps ``atanh`` finite, and the gradient is
    ``1 - tanh²`` of the clamped output (not zero where the clamp binds).
    """

    @staticmethod
    def forward(ctx: Any, u: Tensor, lim: float) -> Tensor:
        out = u.tanh().clamp(-lim, lim)
        ctx.save_for_backward(out)
        return out

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor, None]:
        (out,) = ctx.saved_tensors
        return grad * (1 - out.pow(2)), None
