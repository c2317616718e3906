"""The fast system's learning machinery, shared by the SAC and fast-slow agents.

One object holds SAC (TorchRL's modules and our update), ``D_real``, and — when
model-based — the dynamics model, its trainer and ``D_art``. Its methods are the steps
of MBPO that the agents call by name: :meth:`MBPOLearner.add_real`,
:meth:`~MBPOLearner.fit_model` and :meth:`~MBPOLearner.sac_step` (written once here:
:meth:`~MBPOLearner.rollout` into ``D_art``, then :meth:`~MBPOLearner.train_sac`). It
is built from components (the recipe's builder is
:func:`fastslow.experiments.build.make_learner`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import TensorDictReplayBuffer

from fastslow import keys
from fastslow.agents.real_data import extend_real, held_out_real
from fastslow.models import EnsembleTrainer, GaussianEnsemble, SampleWeighting, episode_error
from fastslow.models.ensemble import Propagation
from fastslow.sac import SACModules, SACUpdate, branch_rollouts
from fastslow.sac.replay import Transitions, sample_transitions, samples_directly
from fastslow.sac.termination import DoneFn, never
from fastslow.state import buffer_state, load_buffer_state
from fastslow.timing import Stopwatch

__all__ = ["MBPOLearner", "MBPOModel", "MBPOSchedule"]

SAC_KEYS = keys.TRANSITION

#: ``weights(collected_at, change_step) -> [N]`` per-sample weights of a model fit.
WeightFn = Callable[[torch.Tensor, "int | None"], torch.Tensor]


@dataclass
class MBPOModel:
    """The model side of MBPO: the ensemble, its trainer, ``D_art`` and how to roll.

    Attributes:
        model: The dynamics ensemble.
        trainer: Its trainer (fixed holdout, bounded refits).
        d_art: The buffer of model rollouts.
        done_fn: Termination rule of the env, applied to predicted states (default:
            never, as for HalfCheetah).
        weights: Per-sample weights of ``D_real`` for a fit, given when each sample was
            collected and the last change (default: the recipe's default weighting).
        propagation: How a rollout picks ensemble members (``random_member``, ...).
    """

    model: GaussianEnsemble
    trainer: EnsembleTrainer
    d_art: TensorDictReplayBuffer
    done_fn: DoneFn = never
    weights: WeightFn = field(default_factory=SampleWeighting)
    propagation: Propagation = "random_member"


@dataclass
class MBPOSchedule:
    """How much MBPO rolls out and how SAC batches mix real and model data.

    Attributes:
        batch_size: SAC minibatch size.
        real_ratio: Share of each minibatch drawn from ``D_real`` (model-based only).
        rollout_length: Branch length of each model rollout.
        rollouts_initial: Model transitions generated the first time.
        rollouts_per_epoch: Model transitions generated after each later refit.
    """

    batch_size: int = 256
    real_ratio: float = 0.0
    rollout_length: int = 10
    rollouts_initial: int = 10_000
    rollouts_per_epoch: int = 5_000


class MBPOLearner:
    """SAC plus (optionally) the model and ``D_art``.

    Args:
        sac: TorchRL actor, critics and loss (:func:`fastslow.sac.make_sac`).
        update: The SAC update on them.
        d_real: The buffer of real transitions.
        model: The model side; ``None`` for model-free SAC (it trains on ``D_real``).
        schedule: Batch mix and rollout amounts.
        seed: Seed of the learner's own generator (rollout starts, fit shuffles).

    Examples:
        >>> from fastslow.agents.real_data import make_real_buffer
        >>> from fastslow.sac import make_sac
        >>> sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=16)
        >>> learner = MBPOLearner(sac, SACUpdate(sac), make_real_buffer(100))
        >>> learner.model_based, sorted(learner.state_dict())[:3]
        (False, ['d_real', 'fitted', 'rng'])
    """

    def __init__(
        self,
        sac: SACModules,
        update: SACUpdate,
        d_real: TensorDictReplayBuffer,
        model: MBPOModel | None = None,
        *,
        schedule: MBPOSchedule | None = None,
        seed: int = 0,
    ) -> None:
        self.rng = torch.Generator().manual_seed(seed)
        self.sac, self.update, self.d_real = sac, update, d_real
        self.schedule = schedule if schedule is not None else MBPOSchedule()
        self.mbpo = model
        self.rolled = False
        self.fitted = False

    @property
    def model_based(self) -> bool:
        """Whether SAC trains on model rollouts (else on ``D_real``)."""
        return self.mbpo is not None

    @property
    def model(self) -> GaussianEnsemble:
        """The dynamics ensemble (model-based learners only)."""
        return self._mbpo().model

    def _mbpo(self) -> MBPOModel:
        if self.mbpo is None:
            raise AttributeError("MBPOLearner: a model-free learner has no model")
        return self.mbpo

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
        if self.mbpo is not None:
            state.update(
                model=self.mbpo.model.state_dict(),
                trainer=self.mbpo.trainer.state_dict(),
                d_art=buffer_state(self.mbpo.d_art),
            )
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` into a learner built the same way."""
        self.sac.loss.load_state_dict(state["sac_loss"])
        for name, opt in self.update.optimizers().items():
            opt.load_state_dict(state["sac_optimizers"][name])
        self.update.count = state["sac_updates"]
        load_buffer_state(self.d_real, state["d_real"])
        self.rng.set_state(state["rng"])
        self.rolled, self.fitted = state["rolled"], state["fitted"]
        if self.mbpo is not None:
            self.mbpo.model.load_state_dict(state["model"])
            self.mbpo.trainer.load_state_dict(state["trainer"])
            load_buffer_state(self.mbpo.d_art, state["d_art"])

    def held_out_real(self) -> TensorDictBase | None:
        """``D_real``'s fixed holdout once the model is fitted (None model-free)."""
        if self.mbpo is None or not self.fitted:
            return None
        return held_out_real(self.d_real, self.mbpo.trainer)

    def add_real(self, batch: TensorDictBase, first_step: int) -> None:
        """Real transitions into ``D_real``."""
        extend_real(self.d_real, batch, first_step)

    @torch.no_grad()
    def episode_error(self, batch: TensorDictBase) -> float | None:
        """One-step error of the current model on a batch of real transitions.

        The mean squared error of the elites' mean prediction in normalised target units
        (``None`` before the first fit, and for model-free learners). Called before the
        model is refitted on the batch, it says how well the model knew these
        transitions.
        """
        if not self.fitted or self.mbpo is None:
            return None
        return episode_error(self.mbpo.model, batch)

    def fit_model(self, change_step: int | None) -> dict[str, float]:
        """Retrain the model on ``D_real``; samples since ``change_step`` weighted."""
        mbpo = self._mbpo()
        data = self.d_real[:]
        weights = mbpo.weights(data[keys.COLLECTED_AT], change_step)
        fit = mbpo.trainer.fit(data, weights, generator=self.rng)
        self.fitted = True
        return {**fit.metrics(), "model/upweighted_samples": float((weights > 1).sum())}

    def rollout(self) -> dict[str, float]:
        """Branch rollouts from real start states into ``D_art``."""
        mbpo, cfg = self._mbpo(), self.schedule
        count = cfg.rollouts_per_epoch if self.rolled else cfg.rollouts_initial
        starts = max(1, count // cfg.rollout_length)
        idx = torch.randint(len(self.d_real), (starts,), generator=self.rng)
        start_obs = self.d_real[idx][keys.OBSERVATION]
        art = branch_rollouts(
            mbpo.model,
            self.sac.sample,
            start_obs,
            cfg.rollout_length,
            done_fn=mbpo.done_fn,
            mode=mbpo.propagation,
            generator=self.rng,
        )
        mbpo.d_art.extend(art)
        self.rolled = True
        reward = art[keys.NEXT, keys.REWARD]
        return {
            "mbpo/rollout_transitions": float(art.shape[0]),
            "mbpo/rollout_reward": float(reward.mean()),
            # outliers a mean hides: one model blow-up can wreck the critic
            "mbpo/rollout_reward_absmax": float(reward.abs().max()),
            "mbpo/rollout_obs_absmax": float(art[keys.NEXT, keys.OBSERVATION].abs().max()),
        }

    def _direct(self) -> bool:
        """Whether every buffer a batch comes from is sampled directly (``samples_directly``)."""
        if not samples_directly(self.d_real):
            return False
        return self.mbpo is None or samples_directly(self.mbpo.d_art)

    def _batch(self) -> TensorDictBase | Transitions:
        bs = self.schedule.batch_size
        if self.update.fast and self._direct():  # plain tensors; the TorchRL path's rows
            if self.mbpo is None:
                return sample_transitions(self.d_real, bs)
            n_real = round(bs * self.schedule.real_ratio)
            batches = [sample_transitions(self.mbpo.d_art, bs - n_real)]
            if n_real:
                batches.append(sample_transitions(self.d_real, n_real))
            return Transitions.cat(batches)
        if self.mbpo is None:  # sac.loss=torchrl (or another buffer): TorchRL's sampling
            return self.d_real.sample(bs).select(*SAC_KEYS)
        n_real = round(bs * self.schedule.real_ratio)
        parts = [self.mbpo.d_art.sample(bs - n_real).select(*SAC_KEYS)]
        if n_real:
            parts.append(self.d_real.sample(n_real).select(*SAC_KEYS))
        return torch.cat(parts) if len(parts) > 1 else parts[0]

    def sac_step(self, updates: int, timer: Stopwatch | None = None) -> dict[str, Any]:
        """MBPO's SAC step: rollouts into ``D_art`` (model-based), then SAC updates.

        Args:
            updates: SAC updates to run.
            timer: Where ``rollout`` and ``sac_update`` are timed.
        """
        watch = timer if timer is not None else Stopwatch()
        metrics: dict[str, Any] = {}
        if self.mbpo is not None:
            with watch.timed("rollout"):
                metrics.update(self.rollout())
        with watch.timed("sac_update"):
            metrics.update(self.train_sac(updates))
        return metrics

    def train_sac(self, updates: int) -> dict[str, Any]:
        """``updates`` SAC updates on ``D_art`` (model-based) or ``D_real``."""
        metrics = None
        for i in range(updates):  # metrics read on the host for the last update only
            metrics = self.update(self._batch(), metrics=i == updates - 1)
        if self.update.nan_check_every > 1:
            self.update.check()
        if not updates:
            return {}
        assert metrics is not None  # the last update ran with metrics=True
        return metrics
