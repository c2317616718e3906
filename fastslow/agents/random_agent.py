"""The random-action agent: the floor baseline of every learning curve.

It acts uniformly at random on the real env through a TorchRL collector, crosses the
recipe's dynamics shifts like every other agent, and evaluates (random) episodes on an
eval env that mirrors the training env's physics. Its eval return is the level below
which a learning agent has learned nothing.
"""

from __future__ import annotations

from typing import Any

from torchrl.collectors import Collector
from torchrl.envs.utils import RandomPolicy

from fastslow import keys
from fastslow.agents.evaluate import evaluate
from fastslow.envs import DynamicsShift, make_env
from fastslow.experiments.context import RunContext
from fastslow.seeding import EVAL_SEED_OFFSET

__all__ = ["run_random"]


def run_random(ctx: RunContext) -> dict[str, Any]:
    """Run the random agent for ``agent.total_steps`` real steps.

    Args:
        ctx: The run's config, directory, logger and progress bar.

    Returns:
        Summary metrics of the run (the last evaluation).
    """
    cfg = ctx.cfg
    seed = cfg.run.seed
    env = make_env(cfg.env, seed=seed)
    eval_env = make_env(cfg.env, seed=seed + EVAL_SEED_OFFSET, schedule=False)
    shift: DynamicsShift = env.transform[-1]
    eval_shift: DynamicsShift = eval_env.transform[-1]
    policy = RandomPolicy(env.action_spec)
    episode_len = cfg.env.max_episode_steps

    def run_eval(step: int) -> dict[str, float]:
        eval_shift.set_values(shift.values)
        out = evaluate(eval_env, policy, episodes=cfg.agent.eval_episodes, max_steps=episode_len)
        metrics = {f"eval/{k}": v for k, v in out.items()}
        metrics.update({f"eval/{k}": v for k, v in eval_shift.values.items()})
        ctx.logger.log(step, metrics)
        return metrics

    last_eval = run_eval(0)
    next_eval = cfg.agent.eval_every
    collector = Collector(
        env,
        policy,
        frames_per_batch=min(episode_len, cfg.agent.total_steps),
        total_frames=cfg.agent.total_steps,
    )
    step = 0
    try:
        for batch in collector:
            step += batch.numel()
            done = batch[keys.NEXT, keys.DONE].squeeze(-1)
            metrics: dict[str, Any] = {"agent/mode": "random"}
            if done.any():
                returns = batch[keys.NEXT, keys.EPISODE_RETURN][done]
                metrics["train/episode_return"] = float(returns.mean())
            metrics.update({f"env/{k}": v for k, v in shift.values.items()})
            ctx.logger.log(step, metrics)
            if step >= next_eval or step >= cfg.agent.total_steps:
                last_eval = run_eval(step)
                while next_eval <= step:
                    next_eval += cfg.agent.eval_every
            ctx.progress.advance(
                batch.numel(),
                eval=last_eval["eval/return_mean"],
                mode="random",
                g=shift.values.get("gravity"),
            )
    finally:
        collector.shutdown()
    return last_eval
