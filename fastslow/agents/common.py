"""Pieces every agent loop uses: the real envs, D_real, evaluation, the last change."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv

from fastslow import keys
from fastslow.agents.evaluate import evaluate
from fastslow.config import Config, EnvConfig
from fastslow.envs import DynamicsShift, make_env
from fastslow.experiments.context import RunContext
from fastslow.seeding import EVAL_SEED_OFFSET

__all__ = ["RealEnvs", "extend_real", "last_change", "make_real_buffer"]

#: The keys of a real transition that D_real keeps.
TRANSITION_KEYS = (
    keys.OBSERVATION,
    keys.ACTION,
    (keys.NEXT, keys.OBSERVATION),
    (keys.NEXT, keys.REWARD),
    (keys.NEXT, keys.DONE),
    (keys.NEXT, keys.TERMINATED),
    keys.COLLECTED_AT,
)


@dataclass
class RealEnvs:
    """The training env, an evaluation env that mirrors its physics, and their shifts."""

    env: TransformedEnv
    eval_env: TransformedEnv
    shift: DynamicsShift
    eval_shift: DynamicsShift

    @classmethod
    def make(cls, cfg: Config) -> RealEnvs:
        """Both envs of a recipe, seeded from ``run.seed``."""
        env = make_env(cfg.env, seed=cfg.run.seed)
        eval_env = make_env(cfg.env, seed=cfg.run.seed + EVAL_SEED_OFFSET, schedule=False)
        return cls(env, eval_env, env.transform[-1], eval_env.transform[-1])

    @property
    def bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Action bounds ``(low, high)``."""
        space = self.env.action_spec.space
        return space.low.float(), space.high.float()

    def evaluate(self, ctx: RunContext, policy: Any, step: int) -> dict[str, float]:
        """Evaluate under the training env's current physics and log ``eval/…``."""
        self.eval_shift.set_values(self.shift.values)
        out = evaluate(
            self.eval_env,
            policy,
            episodes=ctx.cfg.agent.eval_episodes,
            max_steps=ctx.cfg.env.max_episode_steps,
        )
        metrics = {f"eval/{k}": v for k, v in out.items()}
        metrics.update({f"eval/{k}": v for k, v in self.eval_shift.values.items()})
        ctx.logger.log(step, metrics)
        return metrics


def make_real_buffer(cfg: Config) -> TensorDictReplayBuffer:
    """``D_real``: a TorchRL replay buffer of real transitions."""
    return TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.agent.buffer_size))


def extend_real(buffer: TensorDictReplayBuffer, batch: TensorDictBase, first_step: int) -> None:
    """Add a collector batch to ``D_real``, stamping each transition's global step."""
    flat = batch.reshape(-1)
    flat.set(
        keys.COLLECTED_AT, torch.arange(first_step, first_step + flat.shape[0], dtype=torch.int64)
    )
    buffer.extend(flat.select(*TRANSITION_KEYS))


def last_change(cfg: EnvConfig, step: int) -> int | None:
    """Global step of the last scheduled shift at or before ``step`` (oracle knowledge)."""
    done = [s.at_step for s in cfg.shifts if s.at_step <= step and s.at_step > 0]
    return max(done) if done else None
