"""Fit the ensemble on real transitions: weighted Gaussian NLL, bootstrap, early stopping.

TorchRL has no ensemble trainer; this one is ours. It follows PETS/MBPO/mbrl-lib:

- Gaussian negative log-likelihood in normalised target space, plus
  ``0.01 * (sum(max_logvar) - sum(min_logvar))`` so the soft log-variance bounds stay
  tight, plus L2 weight decay on the network weights;
- every member trains on its own bootstrap resample of the training split;
- a holdout split scores every member after every epoch; training stops when no member
  improved its holdout MSE by more than 1 % for ``patience`` epochs (or at
  ``max_epochs``); each member is restored to its best epoch; the ``elites`` members with
  the lowest holdout MSE are chosen for prediction;
- **per-sample weights** scale each transition's loss and its holdout error, so samples
  collected after a dynamics change can count more (paper Sec. III); see
  :func:`~fastslow.models.weights.recency_weights`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.data import ReplayBuffer

from fastslow import keys
from fastslow.models.ensemble import GaussianEnsemble

__all__ = ["EnsembleTrainer", "FitResult", "transitions"]


def transitions(data: TensorDictBase) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``(observation, action, next observation, reward)`` of a batch of transitions.

    Args:
        data: A TensorDict with ``observation``, ``action``, ``("next", "observation")``
            and ``("next", "reward")``, or a TorchRL replay buffer (``D_real``) holding
            such transitions.

    Returns:
        Four tensors flattened to ``[N, ...]``.
    """
    from torchrl.data import ReplayBuffer

    if isinstance(data, ReplayBuffer):
        if len(data) == 0:
            raise ValueError("transitions: the replay buffer is empty")
        data = data[:]
    missing = [
        k
        for k in (
            keys.OBSERVATION,
            keys.ACTION,
            (keys.NEXT, keys.OBSERVATION),
            (keys.NEXT, keys.REWARD),
        )
        if k not in data.keys(True)
    ]
    if missing:
        raise KeyError(f"transitions: the TensorDict lacks {missing}")
    flat = data.reshape(-1)
    return (
        flat[keys.OBSERVATION],
        flat[keys.ACTION],
        flat[keys.NEXT, keys.OBSERVATION],
        flat[keys.NEXT, keys.REWARD].reshape(-1, 1),
    )


@dataclass
class FitResult:
    """What one fit did, for logging (``model/…`` metrics).

    Attributes:
        epochs: Epochs run.
        train_nll: Mean weighted NLL over the last epoch's minibatches.
        train_mse: Mean weighted MSE over the last epoch's minibatches (normalised).
        holdout_mse: Per-member best holdout MSE (normalised, weighted).
        holdout_nll: Per-member holdout NLL at the restored epoch.
        elites: The chosen elite members.
        stopped_early: Whether patience ran out before ``max_epochs``.
    """

    epochs: int
    train_nll: float
    train_mse: float
    holdout_mse: list[float]
    holdout_nll: list[float]
    elites: list[int]
    stopped_early: bool
    history: list[float] = field(default_factory=list)

    def metrics(self, prefix: str = "model/") -> dict[str, float]:
        """Flat scalar metrics for a metrics file or W&B."""
        elite_mse = [self.holdout_mse[i] for i in self.elites]
        return {
            f"{prefix}epochs": float(self.epochs),
            f"{prefix}train_nll": self.train_nll,
            f"{prefix}train_mse": self.train_mse,
            f"{prefix}holdout_mse": sum(elite_mse) / len(elite_mse),
            f"{prefix}holdout_nll": sum(self.holdout_nll[i] for i in self.elites)
            / len(self.elites),
        }


class EnsembleTrainer:
    """Trains a :class:`~fastslow.models.ensemble.GaussianEnsemble` on real data.

    The optimizer persists across fits (as in MBPO, where the model is refitted on the
    growing ``D_real`` every few hundred steps).

    Args:
        model: The ensemble.
        learning_rate: Adam learning rate.
        weight_decay: L2 weight decay on network weights.
        batch_size: Minibatch size per member.
        holdout_ratio: Share of the data held out for early stopping and elite choice.
        max_epochs: Epoch cap per fit (paper: 100).
        patience: Epochs without a > 1 % holdout improvement before stopping.
        max_holdout: Cap on the holdout size (the most recent samples are not favoured;
            the split is random).

    Examples:
        >>> from tensordict import TensorDict
        >>> obs, act = torch.randn(512, 2), torch.rand(512, 1) * 2 - 1
        >>> data = TensorDict({"observation": obs, "action": act,
        ...                    "next": {"observation": obs + 0.1 * act,
        ...                             "reward": -obs[:, :1] ** 2}}, [512])
        >>> model = GaussianEnsemble(2, 1, members=3, elites=2, hidden_size=32)
        >>> trainer = EnsembleTrainer(model, max_epochs=5)
        >>> result = trainer.fit(data, generator=torch.Generator().manual_seed(0))
        >>> result.epochs <= 5, len(result.elites)
        (True, 2)
    """

    def __init__(
        self,
        model: GaussianEnsemble,
        *,
        learning_rate: float = 1e-3,
        weight_decay: float = 5e-5,
        batch_size: int = 256,
        holdout_ratio: float = 0.2,
        max_epochs: int = 100,
        patience: int = 5,
        max_holdout: int = 5_000,
        logvar_penalty: float = 0.01,
    ) -> None:
        self.model = model
        self.batch_size, self.holdout_ratio = batch_size, holdout_ratio
        self.max_epochs, self.patience, self.max_holdout = max_epochs, patience, max_holdout
        self.logvar_penalty = logvar_penalty
        net = [p for n, p in model.named_parameters() if "logvar" not in n]
        bounds = [model.max_logvar, model.min_logvar]
        self.optimizer = torch.optim.Adam(
            [
                {"params": net, "weight_decay": weight_decay},
                {"params": bounds, "weight_decay": 0.0},
            ],
            lr=learning_rate,
        )

    def state_dict(self) -> dict[str, Any]:
        """The optimizer's state (the model has its own ``state_dict``)."""
        return {"optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.optimizer.load_state_dict(state["optimizer"])

    # -------------------------------------------------------------------------- loss
    def _nll(self, mean: Tensor, logvar: Tensor, target: Tensor) -> Tensor:
        """Per-sample Gaussian NLL (up to a constant), ``[M, B]``."""
        return 0.5 * (((mean - target) ** 2) * torch.exp(-logvar) + logvar).mean(-1)

    def loss(self, x: Tensor, y: Tensor, w: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Weighted training loss on one minibatch per member.

        Args:
            x: ``[E, B, in]`` normalised inputs.
            y: ``[E, B, out]`` normalised targets.
            w: ``[E, B]`` sample weights (mean 1 over the data set).

        Returns:
            ``(loss, nll, mse)`` scalars.
        """
        mean, logvar = self.model(x)
        nll = (self._nll(mean, logvar, y) * w).mean()
        mse = ((((mean - y) ** 2).mean(-1)) * w).mean()
        m = self.model
        penalty = self.logvar_penalty * (m.max_logvar.sum() - m.min_logvar.sum())
        return nll + penalty, nll.detach(), mse.detach()

    @torch.no_grad()
    def evaluate(self, x: Tensor, y: Tensor, w: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Per-member weighted MSE and NLL on normalised data.

        Args:
            x: ``[N, in]`` normalised inputs.
            y: ``[N, out]`` normalised targets.
            w: ``[N]`` weights, or ``None`` for uniform.

        Returns:
            ``(mse [E], nll [E])``.
        """
        e = self.model.members
        mean, logvar = self.model(x.expand(e, *x.shape))
        w = torch.ones(x.shape[0], device=x.device) if w is None else w
        w = w / w.sum()
        mse = (((mean - y) ** 2).mean(-1) * w).sum(-1)
        nll = (self._nll(mean, logvar, y) * w).sum(-1)
        return mse, nll

    # --------------------------------------------------------------------------- fit
    def fit(
        self,
        data: TensorDictBase | ReplayBuffer,
        weights: Tensor | None = None,
        *,
        generator: torch.Generator | None = None,
    ) -> FitResult:
        """Fit the ensemble on a batch of real transitions.

        Args:
            data: Transitions (see :func:`transitions`): a TensorDict or ``D_real``
                itself (a TorchRL replay buffer).
            weights: ``[N]`` non-negative per-sample weights; ``None`` for uniform.
            generator: RNG for the split, bootstrap and shuffles (a CPU generator).

        Returns:
            What the fit did.

        Raises:
            ValueError: On bad weights or a non-finite loss.
        """
        model = self.model
        device = model.in_mean.device
        obs, act, next_obs, rew = (t.to(device) for t in transitions(data))
        n = obs.shape[0]
        if n < 2:
            raise ValueError(f"EnsembleTrainer.fit: need at least 2 transitions, got {n}")
        for name, t in (
            ("observation", obs),
            ("action", act),
            ("next observation", next_obs),
            ("reward", rew),
        ):
            if not torch.isfinite(t).all():
                raise ValueError(f"EnsembleTrainer.fit: non-finite values in {name}")
        w = torch.ones(n, device=device) if weights is None else weights.to(device).flatten()
        if w.shape != (n,) or (w < 0).any() or not torch.isfinite(w).all() or w.sum() <= 0:
            raise ValueError(
                f"EnsembleTrainer.fit: weights must be [{n}] finite and >= 0 with "
                f"a positive sum, got shape {tuple(w.shape)}"
            )
        w = w / w.mean()

        perm = torch.randperm(n, generator=generator).to(device)
        n_hold = min(int(n * self.holdout_ratio), self.max_holdout)
        if n - n_hold < 1:
            n_hold = 0
        hold, train = perm[:n_hold], perm[n_hold:]
        inputs = torch.cat([obs, act], -1)
        targets = torch.cat([next_obs - obs, rew], -1)
        model.fit_normalizers(inputs[train], targets[train])
        x = model.normalize_inputs(obs, act)
        y = (targets - model.out_mean) / model.out_std
        x_tr, y_tr, w_tr = x[train], y[train], w[train]
        x_ho, y_ho, w_ho = (x[hold], y[hold], w[hold]) if n_hold else (x_tr, y_tr, w_tr)

        e, n_tr, bs = model.members, train.numel(), min(self.batch_size, train.numel())
        boot = torch.randint(n_tr, (e, n_tr), generator=generator).to(device)
        best_mse, _ = self.evaluate(x_ho, y_ho, w_ho)
        best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        since_improved, epochs, history = 0, 0, []
        nll_sum = mse_sum = torch.zeros((), device=device)
        for epochs in range(1, self.max_epochs + 1):
            shuffle = torch.argsort(torch.rand(e, n_tr, generator=generator), dim=1).to(device)
            order = torch.gather(boot, 1, shuffle)
            nll_sum = mse_sum = torch.zeros((), device=device)
            n_batches = 0
            for start in range(0, n_tr, bs):
                idx = order[:, start : start + bs]
                loss, nll, mse = self.loss(x_tr[idx], y_tr[idx], w_tr[idx])
                if not torch.isfinite(loss):
                    raise FloatingPointError(
                        f"EnsembleTrainer.fit: non-finite model loss at epoch "
                        f"{epochs}, minibatch {n_batches}; no step taken"
                    )
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                nll_sum, mse_sum, n_batches = nll_sum + nll, mse_sum + mse, n_batches + 1
            mse_ho, _ = self.evaluate(x_ho, y_ho, w_ho)
            history.append(float(mse_ho.mean()))
            improved = (best_mse - mse_ho) / best_mse.clamp_min(1e-12) > 0.01
            if improved.any():
                state = model.state_dict()
                for k, v in state.items():
                    if v.dim() >= 1 and v.shape[0] == e and k.startswith(("layers", "head")):
                        best_state[k][improved] = v.detach()[improved]
                for k in ("max_logvar", "min_logvar"):
                    best_state[k] = state[k].detach().clone()
                best_mse = torch.where(improved, mse_ho, best_mse)
                since_improved = 0
            else:
                since_improved += 1
                if since_improved >= self.patience:
                    break
        stopped_early = since_improved >= self.patience
        keep = {k: v for k, v in best_state.items() if k.startswith(("layers", "head"))}
        model.load_state_dict({**model.state_dict(), **keep})
        mse_ho, nll_ho = self.evaluate(x_ho, y_ho, w_ho)
        elites = torch.argsort(mse_ho)[: model.num_elites]
        model.set_elites(elites)
        return FitResult(
            epochs=epochs,
            train_nll=float(nll_sum / max(n_batches, 1)),
            train_mse=float(mse_sum / max(n_batches, 1)),
            holdout_mse=mse_ho.tolist(),
            holdout_nll=nll_ho.tolist(),
            elites=elites.tolist(),
            stopped_early=stopped_early,
            history=history,
        )
