"""The fast-slow agent: the paper's Algorithm 1.

While the dynamics are stable the agent thinks fast: MBPO SAC (model fit, branch
rollouts into ``D_art``, SAC updates) acting on the real env. When the change detector
fires it thinks slow: the SAC-adjusted planner acts on the same model, every real
transition goes into ``D_real``, the model is refitted after every episode with the
samples since the change weighted higher, SAC training resumes after ``sac_burn_in``
steps, and the agent switches back to SAC once the switch-back rule holds. A later
change starts a new slow phase.

The agent decides at episode boundaries (one collector batch is one episode), so a
change detected mid-episode takes effect from the next episode. Algorithm 1 reads in
:meth:`FastSlowAgent.observe` (the learning step of each mode) and
:meth:`FastSlowAgent.end_batch` (the switch back, which reads the evaluation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from tensordict import TensorDictBase

from fastslow import keys
from fastslow.agents.base import AgentBase, Evaluation, Steps
from fastslow.agents.mbpo_learner import MBPOLearner
from fastslow.models import GaussianEnsemble
from fastslow.planners import PlannerPolicy
from fastslow.switching import FastSlowPolicy, OracleDetector, SlowPhase, SwitchBack
from fastslow.switching.detectors import DetectorTransform
from fastslow.timing import Stopwatch

__all__ = ["FastSlowAgent"]

Detector = DetectorTransform


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


@dataclass
class _Loop(Steps):
    """What Algorithm 1 carries from episode to episode (checkpointed)."""

    mode: str = "fast"
    change_step: int | None = None  # the last detected change
    phase: SlowPhase | None = None  # the current slow phase
    fast_return: float | None = None  # the last fast-mode eval return
    fast_errors: list[float] = field(default_factory=list)  # model error, last fast episodes


class FastSlowAgent(AgentBase):
    """Algorithm 1: MBPO SAC and the SAC-adjusted planner on one model, switched.

    Args:
        learner: SAC, the model, ``D_real`` and ``D_art`` (model-based).
        planner: The acting planner (the slow system) on ``learner.model``.
        eval_planner: The planner evaluated in slow mode (its own RNG).
        detector: The change detector, a transform on the training env's output (the
            caller appends it to the env); a learned one is given the model once fitted.
        switch_back: When the slow phase ends.
        random_steps: Steps acted at random before SAC acts and trains.
        updates_per_step: SAC updates per real step.
        sac_burn_in: Steps after a change before SAC training resumes.
        timer: Where the steps are timed.
    """

    loop: _Loop
    random_steps: int

    def __init__(
        self,
        learner: MBPOLearner,
        planner: PlannerPolicy,
        eval_planner: PlannerPolicy,
        detector: Detector,
        *,
        switch_back: Callable[[SlowPhase], bool] | None = None,
        random_steps: int = 7_500,
        updates_per_step: int = 20,
        sac_burn_in: int = 2_500,
        timer: Stopwatch | None = None,
    ) -> None:
        super().__init__(timer)
        self.learner, self.detector = learner, detector
        self.policy = FastSlowPolicy(learner.sac.fast_actor, planner, mode="fast")
        self.eval_planner = eval_planner
        self.switch_back = switch_back if switch_back is not None else SwitchBack()
        self.random_steps, self.updates_per_step = random_steps, updates_per_step
        self.sac_burn_in = sac_burn_in
        self.loop = _Loop()

    def parts(self) -> dict[str, Any]:
        """The learner, both planners' optimizer state and the loop state."""
        return {
            "learner": self.learner,
            "planner": self.policy.slow.optimizer,
            "eval_planner": self.eval_planner.optimizer,
            "loop": self.loop,
        }

    @property
    def mode(self) -> str:
        """``fast`` or ``slow``: the system acting now."""
        return self.policy.mode

    def begin(self) -> None:
        """Act in the restored mode; arm a learned detector if the model is fitted."""
        self.policy.mode = self.loop.mode  # fast, or where a restored run left off
        self._arm_detector()

    def fitted_model(self) -> GaussianEnsemble | None:
        """The shared model once fitted."""
        return self.learner.model if self.learner.fitted else None

    def held_out_real(self) -> TensorDictBase | None:
        """``D_real``'s fixed holdout once the shared model is fitted."""
        return self.learner.held_out_real()

    def _arm_detector(self) -> None:  # a learned detector needs a fitted model
        model = self.fitted_model()
        if not isinstance(self.detector, OracleDetector) and model is not None:
            self.detector.model = model

    def observe(self, batch: TensorDictBase) -> dict[str, Any]:
        """One episode of Algorithm 1: learn in the current mode; fast -> slow on a change."""
        s, learner, n = self.loop, self.learner, batch.numel()
        first = s.step
        learner.add_real(batch, first)  # every real tuple goes into D_real
        s.step += n
        step = s.step
        metrics: dict[str, Any] = {
            "agent/mode": self.mode if step > self.random_steps else "random"
        }
        error = learner.episode_error(batch)  # how well M knew this episode
        if error is not None:
            metrics["model/episode_error"] = error
        flags = batch[keys.NEXT, keys.CHANGE].reshape(-1)
        detected = bool(flags.any())
        if detected:  # the step after the first flagged transition
            s.change_step = first + int(flags.nonzero()[0]) + 1
            metrics["switch/change_detected_at"] = s.change_step

        if self.mode == "fast":
            # -- Thinking fast: retrain M, rollouts into D_art, train SAC. -------------
            if step >= self.random_steps:
                with self.timer.timed("model_fit"):
                    metrics.update(learner.fit_model(s.change_step))
                self._arm_detector()
                metrics.update(learner.sac_step(self.updates_per_step * n, self.timer))
            if detected:  # change in dynamics detected: think slow from now on
                assert s.change_step is not None  # set above when `detected`
                self.policy.mode = "slow"
                s.phase = SlowPhase(
                    change_step=s.change_step,
                    step=step,
                    pre_change_return=s.fast_return,
                    pre_change_error=_mean(s.fast_errors),
                )
                self.notes.append(
                    f"step {step}: change detected at {s.change_step}; switching to slow (planner)"
                )
            elif error is not None:
                s.fast_errors = [*s.fast_errors[-3:], error]  # the pre-change error level
        else:
            # -- Thinking slow: the planner acted; retrain M, new samples weighted. -----
            assert s.phase is not None and s.change_step is not None
            if detected:  # another change: a new slow phase
                s.phase = SlowPhase(
                    change_step=s.change_step,
                    step=step,
                    pre_change_return=s.phase.pre_change_return,
                    pre_change_error=s.phase.pre_change_error,
                )
            s.phase.step, s.phase.model_error = step, error
            with self.timer.timed("model_fit"):
                metrics.update(learner.fit_model(s.change_step))
            if step - s.change_step >= self.sac_burn_in:  # SAC training resumes
                metrics.update(learner.sac_step(self.updates_per_step * n, self.timer))
        return metrics

    def evaluation(self) -> Evaluation:
        """SAC in fast mode; the evaluation planner, batched, in slow mode."""
        slow = self.mode == "slow"
        policy = self.eval_planner if slow else self.learner.sac.fast_actor
        return Evaluation(policy, batched=slow, extra={"eval/mode": self.mode})

    def end_batch(self, evaluation: dict[str, Any] | None) -> dict[str, Any]:
        """Book the evaluation; slow -> fast once the switch-back rule holds."""
        s, out = self.loop, {}
        if evaluation is not None:
            if self.mode == "fast":
                s.fast_return = evaluation["eval/return_mean"]
            elif s.phase is not None:
                s.phase.planner_return = evaluation["eval/return_mean"]
        if self.mode == "slow" and s.phase is not None and self.switch_back(s.phase):
            self.policy.mode = "fast"  # sufficient performance reached: back to fast
            out = {"switch/back_to_fast_at": s.step}
            self.notes.append(f"step {s.step}: switch-back criteria hold; switching to fast (SAC)")
            s.phase = None
        s.mode = self.mode
        return out
