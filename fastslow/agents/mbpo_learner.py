"""The fast system's learning machinery, shared by the SAC and fast-slow agents.

One object holds SAC (TorchRL's modules and our update), ``D_real``, and — when
model-based — the dynamics model, its trainer and ``D_art``. Its methods are the steps
of MBPO that the agent loops call by name: :meth:`add_real`, :meth:`fit_model`,
:meth:`rollout`, :meth:`train_sac`.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from fastslow import keys
from fastslow.agents.common import extend_real, make_real_buffer
from fastslow.config import Config
from fastslow.experiments.checkpoint import buffer_state, load_buffer_state
from fastslow.factory import make_model, make_model_trainer, make_sample_weights
from fastslow.models import episode_error
from fastslow.sac import SACUpdate, branch_rollouts, done_fn_for, make_sac

__all__ = ["MBPOLearner"]

SAC_KEYS = keys.TRANSITION


class MBPOLearner:
    """SAC plus (optionally) the model and ``D_art``, built from a recipe.

    Args:
        cfg: The resolved config.
        obs_dim: Observation size.
        low: Lower action bounds.
        high: Upper action bounds.
        model_based: Build the model and ``D_art`` (the fast-slow agent always does: the
            planner needs the model).
    """

    def __init__(
        self, cfg: Config, obs_dim: int, low: torch.Tensor, high: torch.Tensor, *, model_based: bool
    ) -> None:
        self.cfg = cfg
        self.rng = torch.Generator().manual_seed(cfg.run.seed)
        self.sac = make_sac(
            obs_dim,
            low,
            high,
            hidden_size=cfg.sac.hidden_size,
            hidden_layers=cfg.sac.hidden_layers,
            gamma=cfg.sac.gamma,
            tau=cfg.sac.tau,
            alpha_init=cfg.sac.alpha_init,
            loss=cfg.sac.loss,
        )
        self.update = SACUpdate(
            self.sac,
            learning_rate=cfg.sac.learning_rate,
            fused=cfg.sac.fused,
            compile=cfg.sac.compile,
            nan_check_every=cfg.sac.nan_check_every,
        )
        self.d_real = make_real_buffer(cfg)
        self.model_based = model_based
        self.rolled = False
        self.fitted = False
        if model_based:
            self.model = make_model(cfg.model, obs_dim, low.numel())
            self.trainer = make_model_trainer(cfg.model, self.model, split_seed=cfg.run.seed)
            self.done_fn = done_fn_for(cfg.env.name)
            self.d_art = TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.sac.art_capacity))

    def state_dict(self) -> dict[str, Any]:
        """Everything the learner has learned and drawn (for checkpoints).

        SAC's loss module (actor and twin critics, their targets, the entropy
        coefficient), the three optimizers, the update count, ``D_real``, the RNG and,
        when model-based, the model, its optimizer and ``D_art``.
        """
        state: dict[str, Any] = {
            "sac_loss": self.sac.loss.state_dict(),
            "sac_optimizers": {k: o.state_dict() for k, o in self.update.optimizers().items()},
            "sac_updates": self.update.count,
            "d_real": buffer_state(self.d_real),
            "rng": self.rng.get_state(),
            "rolled": self.rolled,
            "fitted": self.fitted,
        }
        if self.model_based:
            state.update(
                model=self.model.state_dict(),
                trainer=self.trainer.state_dict(),
                d_art=buffer_state(self.d_art),
            )
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into a learner built from the same recipe."""
        self.sac.loss.load_state_dict(state["sac_loss"])
        for name, opt in self.update.optimizers().items():
            opt.load_state_dict(state["sac_optimizers"][name])
        self.update.count = state["sac_updates"]
        load_buffer_state(self.d_real, state["d_real"])
        self.rng.set_state(state["rng"])
        self.rolled, self.fitted = state["rolled"], state["fitted"]
        if self.model_based:
            self.model.load_state_dict(state["model"])
            self.trainer.load_state_dict(state["trainer"])
            load_buffer_state(self.d_art, state["d_art"])

    def add_real(self, batch: TensorDictBase, first_step: int) -> None:
        """Real transitions into ``D_real``."""
        extend_real(self.d_real, batch, first_step)

    @torch.no_grad()
    def episode_error(self, batch: TensorDictBase) -> float | None:
        """One-step error of the current model on a batch of real transitions.

        The mean squared error of the elites' mean prediction in normalised target units
        (``None`` before the first fit). Called before the model is refitted on the
        batch, it says how well the model knew these transitions.
        """
        if not self.fitted:
            return None
        return episode_error(self.model, batch)

    def fit_model(self, change_step: int | None) -> dict[str, float]:
        """Retrain the model on ``D_real``; samples since ``change_step`` weighted by recipe."""
        data = self.d_real[:]
        weights = make_sample_weights(self.cfg.model, data[keys.COLLECTED_AT], change_step)
        fit = self.trainer.fit(data, weights, generator=self.rng)
        self.fitted = True
        return {**fit.metrics(), "model/upweighted_samples": float((weights > 1).sum())}

    def rollout(self) -> dict[str, float]:
        """Branch rollouts from real start states into ``D_art``."""
        cfg = self.cfg.sac
        count = cfg.rollouts_per_epoch if self.rolled else cfg.rollouts_initial
        starts = max(1, count // cfg.rollout_length)
        idx = torch.randint(len(self.d_real), (starts,), generator=self.rng)
        start_obs = self.d_real[idx][keys.OBSERVATION]
        art = branch_rollouts(
            self.model,
            self.sac.sample,
            start_obs,
            cfg.rollout_length,
            done_fn=self.done_fn,
            mode=self.cfg.model.propagation,
            generator=self.rng,
        )
        self.d_art.extend(art)
        self.rolled = True
        reward = art[keys.NEXT, keys.REWARD]
        return {
            "mbpo/rollout_transitions": float(art.shape[0]),
            "mbpo/rollout_reward": float(reward.mean()),
            # outliers a mean hides: one model blow-up can wreck the critic
            "mbpo/rollout_reward_absmax": float(reward.abs().max()),
            "mbpo/rollout_obs_absmax": float(art[keys.NEXT, keys.OBSERVATION].abs().max()),
        }

    def _batch(self) -> TensorDictBase:
        bs = self.cfg.sac.batch_size
        if not self.model_based:
            return self.d_real.sample(bs).select(*SAC_KEYS)
        n_real = round(bs * self.cfg.sac.real_ratio)
        parts = [self.d_art.sample(bs - n_real).select(*SAC_KEYS)]
        if n_real:
            parts.append(self.d_real.sample(n_real).select(*SAC_KEYS))
        return torch.cat(parts) if len(parts) > 1 else parts[0]

    def train_sac(self, updates: int) -> dict[str, Any]:
        """``updates`` SAC updates on ``D_art`` (model-based) or ``D_real``."""
        for i in range(updates):  # metrics read on the host for the last update only
            metrics = self.update(self._batch(), metrics=i == updates - 1)
        if self.update.nan_check_every > 1:
            self.update.check()
        if not updates:
            return {}
        assert metrics is not None  # the last update ran with metrics=True
        return metrics
