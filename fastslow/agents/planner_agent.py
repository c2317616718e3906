"""The planner-only agent (paper Sec. IV-A, Fig. 5): CEM acts, the model learns.

Per episode (:meth:`PlannerAgent.observe`): the planner has acted on the real env,
every transition goes into ``D_real``, and the model is refitted on ``D_real``. The
first ``random_steps`` steps act at random so that the first fit has data.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import TensorDictReplayBuffer

from fastslow import keys
from fastslow.agents.base import AgentBase, Evaluation, Steps, last_change
from fastslow.agents.real_data import extend_real, held_out_real
from fastslow.models import EnsembleTrainer, GaussianEnsemble, episode_error
from fastslow.planners import PlannerPolicy
from fastslow.timing import Stopwatch

__all__ = ["PlannerAgent"]


@dataclass
class _Loop(Steps):
    fitted: bool = False


class PlannerAgent(AgentBase):
    """A planner acting on a model that is refitted after every episode.

    Args:
        model: The dynamics ensemble the planners plan on.
        trainer: Its trainer.
        planner: The acting planner.
        eval_planner: The planner evaluated (its own RNG, so evaluation draws nothing
            from the acting one).
        d_real: The buffer of real transitions.
        weights: Per-sample weights of a fit, ``weights(collected_at, change_step)``.
        random_steps: Steps acted at random before the first fit.
        shift_steps: The steps at which the env's dynamics change (the schedule).
        seed: Seed of the fits' generator.
        timer: Where the fits are timed.
    """

    loop: _Loop

    def __init__(
        self,
        model: GaussianEnsemble,
        trainer: EnsembleTrainer,
        planner: PlannerPolicy,
        eval_planner: PlannerPolicy,
        d_real: TensorDictReplayBuffer,
        *,
        weights: Callable[[torch.Tensor, int | None], torch.Tensor],
        random_steps: int = 7_500,
        shift_steps: Sequence[int] = (),
        seed: int = 0,
        timer: Stopwatch | None = None,
    ) -> None:
        super().__init__(timer)
        self.model, self.trainer, self.d_real = model, trainer, d_real
        self.fit_rng = torch.Generator().manual_seed(seed)
        self.policy, self.eval_planner = planner, eval_planner
        self.weights, self.random_steps = weights, random_steps
        self.shift_steps = tuple(shift_steps)
        self.loop = _Loop()

    def parts(self) -> dict[str, Any]:
        """Loop state, model, trainer, fit RNG, both planners' state and ``D_real``."""
        return {
            "loop": self.loop,
            "model": self.model,
            "trainer": self.trainer,
            "fit_rng": self.fit_rng,
            "planner": self.policy.optimizer,
            "eval_planner": self.eval_planner.optimizer,
            "d_real": self.d_real,
        }

    def evaluation(self) -> Evaluation:
        """The evaluation planner, its episodes batched."""
        return Evaluation(self.eval_planner, batched=True)

    def fitted_model(self) -> GaussianEnsemble | None:
        """The planner's model once fitted."""
        return self.model if self.loop.fitted else None

    def held_out_real(self) -> TensorDictBase | None:
        """``D_real``'s fixed holdout once the model is fitted."""
        return held_out_real(self.d_real, self.trainer) if self.loop.fitted else None

    def observe(self, batch: TensorDictBase) -> dict[str, Any]:
        """Add the planner's (or the burn-in's) episode to ``D_real``; refit the model."""
        extend_real(self.d_real, batch, self.loop.step)
        self.loop.step += batch.numel()
        metrics: dict[str, Any] = {"agent/mode": "slow" if self.loop.fitted else "random"}
        if PlannerPolicy.RETURN in batch.keys(True):
            metrics["planner/return"] = float(batch[PlannerPolicy.RETURN].mean())
        if self.loop.fitted:  # how well M knew this episode, before it is refitted on it
            metrics["model/episode_error"] = episode_error(self.model, batch)
        # Retrain M on D_real (samples since a change weighted).
        with self.timer.timed("model_fit"):
            data = self.d_real[:]
            change = last_change(self.shift_steps, self.loop.step)
            weights = self.weights(data[keys.COLLECTED_AT], change)
            metrics.update(self.trainer.fit(data, weights, generator=self.fit_rng).metrics())
        self.loop.fitted = True
        return metrics
