"""The SAC agent (paper Sec. IV-A): model-based SAC, MBPO-style, or model-free SAC.

Model-based (``sac.model_based: true``), per episode of real steps:

1. act with the current SAC policy on the real env; add the transitions to ``D_real``
   (the first ``agent.random_steps`` steps act at random: the paper's burn-in);
2. retrain the model on ``D_real``;
3. branch rollouts of length ``sac.rollout_length`` from real start states into
   ``D_art`` (``sac.rollouts_initial`` transitions the first time, then
   ``sac.rollouts_per_epoch``);
4. ``sac.updates_per_step`` SAC updates per real step on batches from ``D_art`` (a
   ``sac.real_ratio`` share from ``D_real``).

Model-free: steps 2-3 are skipped and SAC trains on ``D_real``.

For ``sac.retrain_delay`` real steps after a scheduled change only step 2 runs: the
model adapts to the new dynamics before SAC trains on it again (the paper's Fig. 6).
"""

from __future__ import annotations

from typing import Any

from fastslow import keys
from fastslow.agents.common import EpisodeLog, RealEnvs, Steps, last_change
from fastslow.agents.mbpo_learner import MBPOLearner
from fastslow.experiments.context import RunContext

__all__ = ["run_sac"]


def run_sac(ctx: RunContext) -> dict[str, Any]:
    """Run the SAC agent for ``agent.total_steps`` real steps.

    Args:
        ctx: The run's config, directory, logger and progress bar.

    Returns:
        Summary metrics of the run (the last evaluation).
    """
    cfg = ctx.cfg
    envs = RealEnvs.make(cfg)
    low, high = envs.bounds
    obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
    learner = MBPOLearner(cfg, obs_dim, low, high, model_based=cfg.sac.model_based)
    log, loop = EpisodeLog(ctx, envs), Steps()
    parts = {"envs": envs, "log": log, "learner": learner, "loop": loop}
    collector = ctx.checkpoints.start(
        parts, lambda: envs.collector(cfg, log.timed_policy(learner.sac.fast_actor))
    )
    try:
        for batch in collector:
            # 1. real transitions into D_real
            learner.add_real(batch, loop.step)
            loop.step += batch.numel()
            step = loop.step
            mode = "fast" if step > cfg.agent.random_steps else "random"
            metrics = log.start(batch, mode)
            if learner.model_based and (error := learner.episode_error(batch)) is not None:
                metrics["model/episode_error"] = error  # before M is refitted on it
            change = last_change(cfg.env, step)
            # after a change, sac.retrain_delay steps refit only the model (Fig. 6)
            adapting = change is not None and step - change < cfg.sac.retrain_delay
            if step >= cfg.agent.random_steps:
                if learner.model_based:
                    with log.timed("model_fit"):  # 2. retrain the model on D_real
                        metrics.update(learner.fit_model(change))
                    if not adapting:
                        with log.timed("rollout"):  # 3. branch rollouts into D_art
                            metrics.update(learner.rollout())
                if not adapting:
                    with log.timed("sac_update"):  # 4. SAC updates
                        metrics.update(learner.train_sac(cfg.sac.updates_per_step * batch.numel()))
            log.finish(step, batch.numel(), metrics, eval_policy=learner.sac.fast_actor)
            ctx.checkpoints.after_batch(step, batch, parts, collector)
    finally:
        collector.shutdown()
    return log.last_eval
