"""Fit the ensemble on real transitions: weighted Gaussian NLL, bootstrap, early stopping.

TorchRL has no ensemble trainer; this one is ours. It follows PETS/MBPO/mbrl-lib:

- Gaussian negative log-likelihood in normalised target space, plus
  ``0.01 * (sum(max_logvar) - sum(min_logvar))`` so the soft log-variance bounds stay
  tight, plus L2 weight decay on the network weights;
- every member trains on its own bootstrap resample of the training split;
- a holdout split scores every member after every epoch; training stops when no member
  improved its holdout MSE by more than 1 % for ``patience`` epochs (or at the epoch
  cap); each member is restored to its best epoch; the ``elites`` members with the
  lowest holdout MSE are chosen for prediction;
- **the holdout is assigned once per row**: row ``i`` of the data (``D_real`` is
  append-only, so a transition keeps its row) is held out or trained on for good, by a
  draw seeded from ``split_seed`` and ``i`` alone. MBPO and mbrl-lib redraw the split
  each fit, so on a growing buffer most "holdout" rows were trained on by earlier fits,
  the holdout error keeps falling with the training error and early stopping almost
  never fires (72 % of a 50k-step run went to fits that ran to the cap). With a fixed
  split the holdout error measures generalisation, and patience means something;
- every fit runs up to ``max_epochs`` epochs; every fit after the first (a *refit* on a
  buffer that grew by an episode, starting from the last fit's weights) also stops
  after ``refit_steps`` gradient steps, so its cost stays flat as ``D_real`` grows
  (an epoch cap would not: an epoch on 50k rows is 20 times one on 2.5k);
- **per-sample weights** scale each transition's loss and its holdout error, so samples
  collected after a dynamics change can count more (paper Sec. III); see
  :func:`~fastslow.models.weights.recency_weights`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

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
        grad_steps: Gradient steps taken (per member).
    """

    epochs: int
    train_nll: float
    train_mse: float
    holdout_mse: list[float]
    holdout_nll: list[float]
    elites: list[int]
    stopped_early: bool
    history: list[float] = field(default_factory=list)
    grad_steps: int = 0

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
            f"{prefix}stopped_early": float(self.stopped_early),
            f"{prefix}grad_steps": float(self.grad_steps),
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
        max_epochs: Epoch cap of the first fit (paper: 100).
        patience: Epochs without a > 1 % holdout improvement before stopping.
        max_holdout: Cap on the holdout rows scored per fit (a random subset of the
            held-out rows, redrawn each fit; they never train either way).
        logvar_penalty: Weight of the soft log-variance bound term.
        refit_steps: Gradient-step cap of every fit after the first (``None``: none,
            only ``max_epochs``); the holdout is scored when the cap is reached.
        split: ``"fixed"``: each row is held out or trained on for good (see
            :meth:`holdout_mask`); ``"redrawn"``: a fresh random holdout of
            ``min(holdout_ratio * N, max_holdout)`` rows each fit (MBPO's and this
            library's behaviour before 2026-12-15, kept for comparisons).
        split_seed: Seed of the fixed per-row holdout assignment.
        autocast: ``torch.bfloat16`` (``model.precision: bfloat16``) runs each training
            minibatch's forward under ``torch.autocast``: the GEMMs of the input and
            hidden layers in bfloat16 (the inputs are normalised to unit scale, unlike
            SAC's raw observations); the weights, Adam state, the output layer, the NLL
            and every holdout evaluation (early stopping, elites) stay float32.
            ``None``: float32.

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

    #: Rows per block of the holdout assignment (see :meth:`holdout_mask`).
    SPLIT_BLOCK = 1024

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
        refit_steps: int | None = 500,
        split: Literal["fixed", "redrawn"] = "fixed",
        split_seed: int = 0,
        autocast: torch.dtype | None = None,
    ) -> None:
        if autocast not in (None, torch.bfloat16):
            raise ValueError(
                f"EnsembleTrainer: autocast must be None or torch.bfloat16, got {autocast}"
            )
        device = model.in_mean.device
        if autocast is not None and device.type == "cuda" and not torch.cuda.is_bf16_supported():
            raise ValueError(
                f"EnsembleTrainer: {device} has no bfloat16 support; use model.precision=float32"
            )
        self.autocast = autocast
        if split not in ("fixed", "redrawn"):
            raise ValueError(f"EnsembleTrainer: split must be 'fixed' or 'redrawn', got {split!r}")
        self.split = split
        self.model = model
        self.batch_size, self.holdout_ratio = batch_size, holdout_ratio
        self.max_epochs, self.patience, self.max_holdout = max_epochs, patience, max_holdout
        self.logvar_penalty = logvar_penalty
        #: Rows dropped from the front of the data this trainer's split was drawn for
        #: (a packaged checkpoint keeps only the newest ``D_real`` rows): row ``i`` keeps
        #: the assignment of row ``i + row_offset``.
        self.row_offset = 0
        self.refit_steps = refit_steps
        self.split_seed = split_seed
        #: Fits done so far (those after the first are capped at ``refit_steps``
        #: gradient steps); checkpointed.
        self.fits = 0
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
        """The optimizer's state and fit count (the model has its own ``state_dict``)."""
        return {
            "optimizer": self.optimizer.state_dict(),
            "fits": self.fits,
            "split_seed": self.split_seed,
            "row_offset": self.row_offset,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (a checkpoint without a fit count had fitted)."""
        self.optimizer.load_state_dict(state["optimizer"])
        self.fits = int(state.get("fits", 1))
        # the holdout belongs to the data: a run that continues another's D_real keeps
        # its split (run.init_from checks holdout_ratio and holdout_split agree)
        self.split_seed = int(state.get("split_seed", self.split_seed))
        self.row_offset = int(state.get("row_offset", 0))

    def holdout_mask(self, n: int) -> Tensor:
        """``[n]`` bool: which rows are held out, the same for row ``i`` at every ``n``.

        Rows are drawn in blocks of :attr:`SPLIT_BLOCK`, each from a generator seeded by
        ``split_seed`` and the block's index, so a row's assignment never depends on how
        many rows follow it.

        Examples:
            >>> trainer = EnsembleTrainer(GaussianEnsemble(2, 1, members=2, elites=1))
            >>> bool((trainer.holdout_mask(3000)[:1000] == trainer.holdout_mask(1000)).all())
            True
        """
        n_all = n + self.row_offset  # row i here was row i + row_offset of the data
        blocks = []
        for b in range((n_all + self.SPLIT_BLOCK - 1) // self.SPLIT_BLOCK):
            gen = torch.Generator().manual_seed(self.split_seed * 1_000_003 + b)
            blocks.append(torch.rand(self.SPLIT_BLOCK, generator=gen))
        u = torch.cat(blocks)[self.row_offset : n_all] if blocks else torch.zeros(0)
        return u < self.holdout_ratio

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

    def minibatch_loss(self, x: Tensor, y: Tensor, w: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`loss` as :meth:`fit` computes it per minibatch: under the autocast, if any."""
        if self.autocast is None:
            return self.loss(x, y, w)
        with torch.autocast(x.device.type, dtype=self.autocast):
            return self.loss(x, y, w)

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

    def _split(
        self, n: int, generator: torch.Generator | None, device: torch.device
    ) -> tuple[Tensor, Tensor]:
        """``(holdout rows, training rows)`` of a fit on ``n`` rows."""
        if self.split == "redrawn":  # MBPO's split: a fresh random holdout each fit
            perm = torch.randperm(n, generator=generator).to(device)
            n_hold = min(int(n * self.holdout_ratio), self.max_holdout)
            n_hold = 0 if n - n_hold < 1 else n_hold
            return perm[:n_hold], perm[n_hold:]
        held = self.holdout_mask(n).to(device)
        if held.all() or not held.any():  # too few rows to split: score the training rows
            held = torch.zeros(n, dtype=torch.bool, device=device)
        hold, train = held.nonzero().squeeze(-1), (~held).nonzero().squeeze(-1)
        if hold.numel() > self.max_holdout:  # score a random subset; none of it trains
            pick = torch.randperm(hold.numel(), generator=generator)[: self.max_holdout]
            hold = hold[pick.to(device)]
        return hold, train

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

        hold, train = self._split(n, generator, device)
        n_hold = hold.numel()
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
        step_cap = None if self.fits == 0 else self.refit_steps
        grad_steps = 0
        for epochs in range(1, self.max_epochs + 1):
            shuffle = torch.argsort(torch.rand(e, n_tr, generator=generator), dim=1).to(device)
            order = torch.gather(boot, 1, shuffle)
            nll_sum = mse_sum = torch.zeros((), device=device)
            n_batches = 0
            for start in range(0, n_tr, bs):
                idx = order[:, start : start + bs]
                loss, nll, mse = self.minibatch_loss(x_tr[idx], y_tr[idx], w_tr[idx])
                if not torch.isfinite(loss):
                    raise FloatingPointError(
                        f"EnsembleTrainer.fit: non-finite model loss at epoch "
                        f"{epochs}, minibatch {n_batches}; no step taken"
                    )
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                nll_sum, mse_sum, n_batches = nll_sum + nll, mse_sum + mse, n_batches + 1
                grad_steps += 1
                if step_cap is not None and grad_steps >= step_cap:
                    break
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
            if step_cap is not None and grad_steps >= step_cap:
                break
        stopped_early = since_improved >= self.patience
        keep = {k: v for k, v in best_state.items() if k.startswith(("layers", "head"))}
        model.load_state_dict({**model.state_dict(), **keep})
        mse_ho, nll_ho = self.evaluate(x_ho, y_ho, w_ho)
        elites = torch.argsort(mse_ho)[: model.num_elites]
        model.set_elites(elites)
        self.fits += 1
        return FitResult(
            epochs=epochs,
            train_nll=float(nll_sum / max(n_batches, 1)),
            train_mse=float(mse_sum / max(n_batches, 1)),
            holdout_mse=mse_ho.tolist(),
            holdout_nll=nll_ho.tolist(),
            elites=elites.tolist(),
            stopped_early=stopped_early,
            history=history,
            grad_steps=grad_steps,
        )
