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
"""

from __future__ import annotations

import time
from typing import Any

import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from fastslow import keys
from fastslow.agents.common import RealEnvs, extend_real, last_change, make_real_buffer
from fastslow.experiments.context import RunContext
from fastslow.factory import make_model, make_model_trainer, make_sample_weights
from fastslow.sac import SACUpdate, branch_rollouts, done_fn_for, make_sac

__all__ = ["run_sac"]

SAC_KEYS = (
    keys.OBSERVATION,
    keys.ACTION,
    (keys.NEXT, keys.OBSERVATION),
    (keys.NEXT, keys.REWARD),
    (keys.NEXT, keys.DONE),
    (keys.NEXT, keys.TERMINATED),
)


def run_sac(ctx: RunContext) -> dict[str, Any]:
    """Run the SAC agent for ``agent.total_steps`` real steps.

    Args:
        ctx: The run's config, directory, logger and progress bar.

    Returns:
        Summary metrics of the run (the last evaluation).
    """
    cfg, seed = ctx.cfg, ctx.cfg.run.seed
    envs = RealEnvs.make(cfg)
    low, high = envs.bounds
    obs_dim = envs.env.observation_spec[keys.OBSERVATION].shape[-1]
    sac = make_sac(
        obs_dim,
        low,
        high,
        hidden_size=cfg.sac.hidden_size,
        hidden_layers=cfg.sac.hidden_layers,
        gamma=cfg.sac.gamma,
        tau=cfg.sac.tau,
        alpha_init=cfg.sac.alpha_init,
    )
    update = SACUpdate(
        sac, learning_rate=cfg.sac.learning_rate, fused=cfg.sac.fused, compile=cfg.sac.compile
    )
    d_real = make_real_buffer(cfg)
    based = cfg.sac.model_based
    if based:
        model = make_model(cfg.model, obs_dim, low.numel())
        trainer = make_model_trainer(cfg.model, model)
        done_fn = done_fn_for(cfg.env.name)
        d_art = TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.sac.art_capacity))
    rng = torch.Generator().manual_seed(seed)
    bs = cfg.sac.batch_size
    n_real = round(bs * cfg.sac.real_ratio) if based else bs

    def sac_batch() -> Any:
        if not based:
            return d_real.sample(bs).select(*SAC_KEYS)
        parts = [d_art.sample(bs - n_real).select(*SAC_KEYS)]
        if n_real:
            parts.append(d_real.sample(n_real).select(*SAC_KEYS))
        return torch.cat(parts) if len(parts) > 1 else parts[0]

    episode = cfg.env.max_episode_steps
    collector = Collector(
        envs.env,
        sac.actor,
        frames_per_batch=min(episode, cfg.agent.total_steps),
        total_frames=cfg.agent.total_steps,
        init_random_frames=cfg.agent.random_steps,
    )
    step, next_eval, rolled = 0, 0, False
    last_eval: dict[str, Any] = {}
    timing = {
        "time/collect_s": 0.0,
        "time/model_fit_s": 0.0,
        "time/rollout_s": 0.0,
        "time/sac_update_s": 0.0,
        "time/eval_s": 0.0,
    }
    tick = time.perf_counter()
    try:
        for batch in collector:
            timing["time/collect_s"] += time.perf_counter() - tick
            # 1. real transitions into D_real
            extend_real(d_real, batch, step)
            step += batch.numel()
            metrics: dict[str, Any] = {
                "agent/mode": "fast" if step > cfg.agent.random_steps else "random"
            }
            done = batch[keys.NEXT, keys.DONE].squeeze(-1)
            if done.any():
                metrics["train/episode_return"] = float(
                    batch[keys.NEXT, keys.EPISODE_RETURN][done].mean()
                )
            if step >= cfg.agent.random_steps:
                if based:
                    # 2. retrain the model on D_real
                    tick = time.perf_counter()
                    data = d_real[:]
                    fit = trainer.fit(
                        data,
                        make_sample_weights(
                            cfg.model, data[keys.COLLECTED_AT], last_change(cfg.env, step)
                        ),
                        generator=rng,
                    )
                    metrics.update(fit.metrics())
                    timing["time/model_fit_s"] += time.perf_counter() - tick
                    # 3. branch rollouts from real start states into D_art
                    tick = time.perf_counter()
                    count = cfg.sac.rollouts_per_epoch if rolled else cfg.sac.rollouts_initial
                    starts = max(1, count // cfg.sac.rollout_length)
                    idx = torch.randint(len(d_real), (starts,), generator=rng)
                    art = branch_rollouts(
                        model,
                        sac.sample,
                        data[keys.OBSERVATION][idx],
                        cfg.sac.rollout_length,
                        done_fn=done_fn,
                        mode=cfg.model.propagation,
                        generator=rng,
                    )
                    d_art.extend(art)
                    rolled = True
                    metrics["mbpo/rollout_transitions"] = art.shape[0]
                    metrics["mbpo/rollout_reward"] = float(art[keys.NEXT, keys.REWARD].mean())
                    timing["time/rollout_s"] += time.perf_counter() - tick
                # 4. SAC updates
                tick = time.perf_counter()
                for _ in range(cfg.sac.updates_per_step * batch.numel()):
                    sac_metrics = update(sac_batch())
                metrics.update(sac_metrics)
                timing["time/sac_update_s"] += time.perf_counter() - tick
            metrics.update({f"env/{k}": v for k, v in envs.shift.values.items()})
            tick = time.perf_counter()
            if step >= next_eval or step >= cfg.agent.total_steps:
                last_eval = envs.evaluate(ctx, sac.actor, step)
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
