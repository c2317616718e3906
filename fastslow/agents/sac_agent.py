"""The SAC agent (paper Sec. IV-A): model-based SAC, MBPO-style, or model-free SAC.

Model-based, per episode of real steps (:meth:`SACAgent.observe`):

1. act with the current SAC policy on the real env; add the transitions to ``D_real``
   (the first ``random_steps`` steps act at random: the paper's burn-in);
2. retrain the model on ``D_real``;
3. branch rollouts from real start states into ``D_art``;
4. ``updates_per_step`` SAC updates per real step on batches from ``D_art``.

Model-free: steps 2-3 are skipped and SAC trains on ``D_real``.

For ``retrain_delay`` real steps after a scheduled change only step 2 runs: the model
adapts to the new dynamics before SAC trains on it again (the paper's Fig. 6).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from tensordict import TensorDictBase

from fastslow.agents.base import AgentBase, Steps, last_change
from fastslow.agents.mbpo_learner import MBPOLearner
from fastslow.models import GaussianEnsemble
from fastslow.timing import Stopwatch

__all__ = ["SACAgent"]


class SACAgent(AgentBase):
    """MBPO SAC (or model-free SAC) as an agent.

    Args:
        learner: SAC, ``D_real`` and (model-based) the model and ``D_art``.
        random_steps: Steps acted at random before SAC acts and trains.
        updates_per_step: SAC updates per real step.
        retrain_delay: Steps after a scheduled change in which only the model trains.
        shift_steps: The steps at which the env's dynamics change (the schedule).
        timer: Where the steps are timed.

    Examples:
        >>> import torch
        >>> from fastslow.agents.real_data import make_real_buffer
        >>> from fastslow.sac import SACUpdate, make_sac
        >>> sac = make_sac(3, -torch.ones(1), torch.ones(1), hidden_size=16)
        >>> agent = SACAgent(MBPOLearner(sac, SACUpdate(sac), make_real_buffer(100)),
        ...                  random_steps=0)
        >>> agent.step, agent.evaluation().policy is sac.fast_actor
        (0, True)
    """

    random_steps: int

    def __init__(
        self,
        learner: MBPOLearner,
        *,
        random_steps: int = 7_500,
        updates_per_step: int = 20,
        retrain_delay: int = 0,
        shift_steps: Sequence[int] = (),
        timer: Stopwatch | None = None,
    ) -> None:
        super().__init__(timer)
        self.learner = learner
        self.policy = learner.sac.fast_actor
        self.random_steps = random_steps
        self.updates_per_step, self.retrain_delay = updates_per_step, retrain_delay
        self.shift_steps = tuple(shift_steps)
        self.loop = Steps()

    def parts(self) -> dict[str, Any]:
        """The learner and the step count."""
        return {"learner": self.learner, "loop": self.loop}

    def fitted_model(self) -> GaussianEnsemble | None:
        """The MBPO model once fitted (None for model-free SAC)."""
        ok = self.learner.model_based and self.learner.fitted
        return self.learner.model if ok else None

    def held_out_real(self) -> TensorDictBase | None:
        """``D_real``'s fixed holdout once the model is fitted (None model-free)."""
        return self.learner.held_out_real()

    def observe(self, batch: TensorDictBase) -> dict[str, Any]:
        """Steps 1-4 on one collected episode."""
        learner, watch, n = self.learner, self.timer, batch.numel()
        learner.add_real(batch, self.loop.step)  # 1. real transitions into D_real
        self.loop.step += n
        step = self.loop.step
        metrics: dict[str, Any] = {"agent/mode": "fast" if step > self.random_steps else "random"}
        if (error := learner.episode_error(batch)) is not None:
            metrics["model/episode_error"] = error  # before M is refitted on it
        change = last_change(self.shift_steps, step)
        # after a change, retrain_delay steps refit only the model (Fig. 6)
        adapting = change is not None and step - change < self.retrain_delay
        if step >= self.random_steps:
            if learner.model_based:
                with watch.timed("model_fit"):  # 2. retrain the model on D_real
                    metrics.update(learner.fit_model(change))
            if not adapting:  # 3.-4. rollouts into D_art (model-based), SAC updates
                metrics.update(learner.sac_step(self.updates_per_step * n, watch))
        return metrics
