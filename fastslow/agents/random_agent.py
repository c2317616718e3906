"""The random-action agent: the floor baseline of every learning curve.

It acts uniformly at random on the real env through a TorchRL collector, crosses the
recipe's dynamics shifts like every other agent, and evaluates (random) episodes on an
eval env that mirrors the training env's physics. Its eval return is the level below
which a learning agent has learned nothing.
"""

from __future__ import annotations

from typing import Any

from torchrl.envs.utils import RandomPolicy

from fastslow.agents.common import EpisodeLog, RealEnvs, Steps
from fastslow.experiments.context import RunContext

__all__ = ["run_random"]


def run_random(ctx: RunContext) -> dict[str, Any]:
    """Run the random agent for ``agent.total_steps`` real steps.

    Args:
        ctx: The run's config, directory, logger and progress bar.

    Returns:
        Summary metrics of the run (the last evaluation).
    """
    cfg = ctx.cfg
    envs = RealEnvs.make(cfg)
    policy = RandomPolicy(envs.env.action_spec)
    log, loop = EpisodeLog(ctx, envs), Steps()
    parts = {"envs": envs, "log": log, "loop": loop}
    if not ctx.checkpoints.resuming:
        log.last_eval = envs.evaluate(ctx, policy, 0)
        log.next_eval = cfg.agent.eval_every
    collector = ctx.checkpoints.start(parts, lambda: envs.collector(cfg, policy, burn_in=False))
    try:
        for batch in collector:
            loop.step += batch.numel()
            log.finish(loop.step, batch.numel(), log.start(batch, "random"), eval_policy=policy)
            ctx.checkpoints.after_batch(loop.step, batch, parts, collector)
    finally:
        collector.shutdown()
    return log.last_eval
