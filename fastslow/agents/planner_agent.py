"""The planner-only agent (paper Sec. IV-A, Fig. 5): CEM acts, the model learns.

Per episode: the planner acts on the real env through a TorchRL collector, every
transition goes into ``D_real``, and the model is refitted on ``D_real`` (early
stopping, up to ``model.max_epochs`` epochs). The first ``agent.random_steps`` steps
act at random so that the first fit has data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from fastslow import keys
from fastslow.agents.common import EpisodeLog, RealEnvs, extend_real, last_change, make_real_buffer
from fastslow.experiments.context import RunContext
from fastslow.factory import make_model, make_model_trainer, make_planner, make_sample_weights
from fastslow.models import episode_error
from fastslow.planners import PlannerPolicy

__all__ = ["run_planner"]


@dataclass
class _Loop:
    step: int = 0
    fitted: bool = False


def run_planner(ctx: RunContext) -> dict[str, Any]:
    """Run the planner-only agent for ``agent.total_steps`` real steps.

    Args:
        ctx: The run's config, directory, logger and progress bar.

    Returns:
        Summary metrics of the run (the last evaluation).
    """
    cfg, seed = ctx.cfg, ctx.cfg.run.seed
    envs = RealEnvs.make(cfg)
    low, high = envs.bounds
    obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
    model = make_model(cfg.model, obs_dim, low.numel())
    trainer = make_model_trainer(cfg.model, model, split_seed=seed)
    fit_rng = torch.Generator().manual_seed(seed)
    planner = make_planner(
        cfg.planner, model, low, high, generator=torch.Generator().manual_seed(seed + 1)
    )
    eval_planner = make_planner(
        cfg.planner, model, low, high, generator=torch.Generator().manual_seed(seed + 2)
    )
    d_real = make_real_buffer(cfg)
    log, loop = EpisodeLog(ctx, envs), _Loop()
    parts = {
        "envs": envs,
        "log": log,
        "loop": loop,
        "model": model,
        "trainer": trainer,
        "fit_rng": fit_rng,
        "planner": planner.optimizer,
        "eval_planner": eval_planner.optimizer,
        "d_real": d_real,
    }
    collector = ctx.checkpoints.start(parts, lambda: envs.collector(cfg, log.timed_policy(planner)))
    try:
        for batch in collector:
            # Act with the planner (random during burn-in); add the tuples to D_real.
            extend_real(d_real, batch, loop.step)
            loop.step += batch.numel()
            step = loop.step
            metrics = log.start(batch, "slow" if loop.fitted else "random")
            if PlannerPolicy.RETURN in batch.keys(True):
                metrics["planner/return"] = float(batch[PlannerPolicy.RETURN].mean())
            if loop.fitted:  # how well M knew this episode, before it is refitted on it
                metrics["model/episode_error"] = episode_error(model, batch)
            # Retrain M on D_real (samples since a change weighted by model.weighting).
            with log.timed("model_fit"):
                data = d_real[:]
                weights = make_sample_weights(
                    cfg.model, data[keys.COLLECTED_AT], last_change(cfg.env, step)
                )
                metrics.update(trainer.fit(data, weights, generator=fit_rng).metrics())
            loop.fitted = True
            log.finish(step, batch.numel(), metrics, eval_policy=eval_planner, eval_batched=True)
            ctx.checkpoints.after_batch(step, batch, parts, collector)
    finally:
        collector.shutdown()
    return log.last_eval
