"""The fast-slow agent: the paper's Algorithm 1.

While the dynamics are stable the agent thinks fast: MBPO SAC (model fit, branch
rollouts into ``D_art``, SAC updates) acting on the real env. When the change detector
fires it thinks slow: the SAC-adjusted planner acts on the same model, every real
transition goes into ``D_real``, the model is refitted after every episode with the
samples since the change weighted higher, SAC training resumes after
``switching.sac_burn_in`` steps, and the agent switches back to SAC once the
switch-back criteria hold. A later change starts a new slow phase.

The loop decides at episode boundaries (one collector batch is one episode), so a change
detected mid-episode takes effect from the next episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from fastslow import keys
from fastslow.agents.common import EpisodeLog, RealEnvs
from fastslow.agents.mbpo_learner import MBPOLearner
from fastslow.experiments.context import RunContext
from fastslow.factory import make_planner
from fastslow.switching import (
    EpisodeErrorDetector,
    FastSlowPolicy,
    MBCDDetector,
    OracleDetector,
    SlowPhase,
    should_switch_back,
)

__all__ = ["run_fast_slow"]


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


@dataclass
class _Loop:
    """What Algorithm 1 carries from episode to episode (checkpointed)."""

    step: int = 0
    mode: str = "fast"
    change_step: int | None = None  # the last detected change
    phase: SlowPhase | None = None  # the current slow phase
    fast_return: float | None = None  # the last fast-mode eval return
    fast_errors: list[float] = field(default_factory=list)  # model error, last fast episodes


def run_fast_slow(ctx: RunContext) -> dict[str, Any]:
    """Run Algorithm 1 for ``agent.total_steps`` real steps.

    Args:
        ctx: The run's config, directory, logger and progress bar.

    Returns:
        Summary metrics of the run (the last evaluation).
    """
    cfg, seed, sw = ctx.cfg, ctx.cfg.run.seed, ctx.cfg.switching
    envs = RealEnvs.make(cfg)
    # The change detector, a transform on the real env's output: the oracle reads the
    # shift schedule; the learned one watches the model's surprise once M is fitted.
    detector: OracleDetector | EpisodeErrorDetector | MBCDDetector
    if sw.detector == "oracle":
        detector = OracleDetector()
    elif sw.detector == "mbcd":
        m = sw.mbcd
        detector = MBCDDetector(
            threshold=m.threshold, num_stds=m.num_stds, max_std=m.max_std, min_steps=m.min_steps
        )
    else:
        detector = EpisodeErrorDetector(calibration_episodes=sw.calibration_episodes)
    envs.env.append_transform(detector)
    low, high = envs.bounds
    obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]

    # Initialize the dynamics model M, D_art and D_real; SAC is the fast system, the
    # SAC-adjusted planner on the same M the slow one.
    learner = MBPOLearner(cfg, obs_dim, low, high, model_based=True)
    sac = learner.sac

    def planner(offset: int) -> Any:
        return make_planner(
            cfg.planner,
            learner.model,
            low,
            high,
            act=sac.act,
            sample=sac.sample,
            generator=torch.Generator().manual_seed(seed + offset),
        )

    policy = FastSlowPolicy(sac.fast_actor, planner(1), mode="fast")
    eval_slow = planner(2)
    log, s = EpisodeLog(ctx, envs), _Loop()
    parts = {
        "envs": envs,
        "log": log,
        "learner": learner,
        "planner": policy.slow.optimizer,
        "eval_planner": eval_slow.optimizer,
        "loop": s,
    }
    collector = ctx.checkpoints.start(parts, lambda: envs.collector(cfg, log.timed_policy(policy)))
    policy.mode = s.mode  # fast, or where a resumed run left off

    def arm_detector() -> None:  # the learned detector needs a fitted model
        if isinstance(detector, (EpisodeErrorDetector, MBCDDetector)) and learner.fitted:
            detector.model = learner.model

    arm_detector()
    try:
        for batch in collector:
            first = s.step
            learner.add_real(batch, first)  # every real tuple goes into D_real
            s.step += batch.numel()
            step = s.step
            acted = policy.mode if step > cfg.agent.random_steps else "random"
            metrics = log.start(batch, acted)
            error = learner.episode_error(batch)  # how well M knew this episode
            if error is not None:
                metrics["model/episode_error"] = error
            flags = batch[keys.NEXT, keys.CHANGE].reshape(-1)
            detected = bool(flags.any())
            if detected:  # the step after the first flagged transition
                s.change_step = first + int(flags.nonzero()[0]) + 1
                metrics["switch/change_detected_at"] = s.change_step

            if policy.mode == "fast":
                # -- Thinking fast: retrain M, rollouts into D_art, train SAC. ---------
                if step >= cfg.agent.random_steps:
                    with log.timed("model_fit"):
                        metrics.update(learner.fit_model(s.change_step))
                    arm_detector()
                    with log.timed("rollout"):
                        metrics.update(learner.rollout())
                    with log.timed("sac_update"):
                        metrics.update(learner.train_sac(cfg.sac.updates_per_step * batch.numel()))
                if detected:  # change in dynamics detected: think slow from now on
                    assert s.change_step is not None  # set above when `detected`
                    policy.mode = "slow"
                    s.phase = SlowPhase(
                        change_step=s.change_step,
                        step=step,
                        pre_change_return=s.fast_return,
                        pre_change_error=_mean(s.fast_errors),
                    )
                    ctx.progress.write(
                        f"step {step}: change detected at {s.change_step}; "
                        "switching to slow (planner)"
                    )
                elif error is not None:
                    s.fast_errors = [*s.fast_errors[-3:], error]  # the pre-change error level
            else:
                # -- Thinking slow: the planner acted; retrain M, new samples weighted. -
                assert s.phase is not None and s.change_step is not None
                if detected:  # another change: a new slow phase
                    s.phase = SlowPhase(
                        change_step=s.change_step,
                        step=step,
                        pre_change_return=s.phase.pre_change_return,
                        pre_change_error=s.phase.pre_change_error,
                    )
                s.phase.step, s.phase.model_error = step, error
                with log.timed("model_fit"):
                    metrics.update(learner.fit_model(s.change_step))
                if step - s.change_step >= sw.sac_burn_in:  # SAC training resumes
                    with log.timed("rollout"):
                        metrics.update(learner.rollout())
                    with log.timed("sac_update"):
                        metrics.update(learner.train_sac(cfg.sac.updates_per_step * batch.numel()))

            evaluated = log.finish(
                step,
                batch.numel(),
                metrics,
                eval_policy=sac.fast_actor if policy.mode == "fast" else eval_slow,
                eval_extra={"eval/mode": policy.mode},
                eval_batched=policy.mode == "slow",
            )
            if evaluated is not None:
                if policy.mode == "fast":
                    s.fast_return = evaluated["eval/return_mean"]
                elif s.phase is not None:
                    s.phase.planner_return = evaluated["eval/return_mean"]
            if (
                policy.mode == "slow"
                and s.phase is not None
                and should_switch_back(
                    s.phase,
                    sw.switch_back,
                    combine=sw.combine,
                    planner_steps=sw.planner_steps,
                    return_fraction=sw.return_fraction,
                    error_tolerance=sw.error_tolerance,
                )
            ):  # sufficient performance reached: back to fast
                policy.mode = "fast"
                ctx.logger.log(step, {"switch/back_to_fast_at": step})
                ctx.progress.write(
                    f"step {step}: switch-back criteria hold; switching to fast (SAC)"
                )
                s.phase = None
            s.mode = policy.mode
            ctx.checkpoints.after_batch(step, batch, parts, collector)
    finally:
        collector.shutdown()
    return log.last_eval
