"""The planner-only agent (paper Sec. IV-A, Fig. 5): CEM acts, the model learns.

Per episode: the planner acts on the real env through a TorchRL collector, every
transition goes into ``D_real``, and the model is refitted on ``D_real`` (early
stopping, up to ``model.max_epochs`` epochs). The first ``agent.random_steps`` steps
act at random so that the first fit has data.
"""

from __future__ import annotations

import time
from typing import Any

import torch
from torchrl.collectors import Collector

from fastslow import keys
from fastslow.agents.common import RealEnvs, extend_real, last_change, make_real_buffer
from fastslow.experiments.context import RunContext
from fastslow.factory import make_model, make_model_trainer, make_planner, make_sample_weights
from fastslow.planners import PlannerPolicy

__all__ = ["run_planner"]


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
    trainer = make_model_trainer(cfg.model, model)
    fit_rng = torch.Generator().manual_seed(seed)
    planner = make_planner(
        cfg.planner, model, low, high, generator=torch.Generator().manual_seed(seed + 1)
    )
    eval_planner = make_planner(
        cfg.planner, model, low, high, generator=torch.Generator().manual_seed(seed + 2)
    )
    d_real = make_real_buffer(cfg)
    episode = cfg.env.max_episode_steps

    # -- Algorithm: act with the planner, add to D_real, refit the model, repeat. -----
    collector = Collector(
        envs.env,
        planner,
        frames_per_batch=min(episode, cfg.agent.total_steps),
        total_frames=cfg.agent.total_steps,
        init_random_frames=cfg.agent.random_steps,
    )
    step, next_eval, fitted = 0, 0, False
    last_eval: dict[str, Any] = {}
    timing = {"time/collect_s": 0.0, "time/model_fit_s": 0.0, "time/eval_s": 0.0}
    tick = time.perf_counter()
    try:
        for batch in collector:
            timing["time/collect_s"] += time.perf_counter() - tick
            extend_real(d_real, batch, step)
            step += batch.numel()
            metrics: dict[str, Any] = {"agent/mode": "slow" if fitted else "random"}
            done = batch[keys.NEXT, keys.DONE].squeeze(-1)
            if done.any():
                metrics["train/episode_return"] = float(
                    batch[keys.NEXT, keys.EPISODE_RETURN][done].mean()
                )
            if PlannerPolicy.RETURN in batch.keys(True):
                metrics["planner/return"] = float(batch[PlannerPolicy.RETURN].mean())

            # Retrain M on D_real (new samples weighted by model.weighting).
            tick = time.perf_counter()
            data = d_real[:]
            weights = make_sample_weights(
                cfg.model, data[keys.COLLECTED_AT], last_change(cfg.env, step)
            )
            fit = trainer.fit(data, weights, generator=fit_rng)
            fitted = True
            timing["time/model_fit_s"] += time.perf_counter() - tick
            metrics.update(fit.metrics())
            metrics.update({f"env/{k}": v for k, v in envs.shift.values.items()})

            tick = time.perf_counter()
            if step >= next_eval or step >= cfg.agent.total_steps:
                last_eval = envs.evaluate(ctx, eval_planner, step)
                while next_eval <= step:
                    next_eval += cfg.agent.eval_every
            timing["time/eval_s"] += time.perf_counter() - tick
            ctx.logger.log(step, {**metrics, **timing})
            ctx.progress.advance(
                batch.numel(),
                eval=last_eval.get("eval/return_mean"),
                mode=metrics["agent/mode"],
                g=envs.shift.values.get("gravity"),
            )
            tick = time.perf_counter()
    finally:
        collector.shutdown()
    return last_eval
