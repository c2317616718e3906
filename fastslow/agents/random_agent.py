"""The random-action agent: the floor baseline of every learning curve.

It acts uniformly at random on the real env, crosses the recipe's dynamics shifts like
every other agent, and is evaluated with (random) episodes too. Its eval return is the
level below which a learning agent has learned nothing.
"""

from __future__ import annotations

from typing import Any

from tensordict import TensorDictBase
from torchrl.data import TensorSpec
from torchrl.envs.utils import RandomPolicy

from fastslow.agents.base import AgentBase, Steps
from fastslow.timing import Stopwatch

__all__ = ["RandomAgent"]


class RandomAgent(AgentBase):
    """Acts at random; learns nothing; evaluated from step 0.

    Args:
        action_spec: The env's action spec (TorchRL).
        timer: Unused; for the common constructor shape.

    Examples:
        >>> from torchrl.envs import GymEnv
        >>> agent = RandomAgent(GymEnv("Pendulum-v1").action_spec)
        >>> agent.observe(GymEnv("Pendulum-v1").rollout(5, agent.policy)), agent.step
        ({'agent/mode': 'random'}, 5)
    """

    evaluate_first = True

    def __init__(self, action_spec: TensorSpec, timer: Stopwatch | None = None) -> None:
        super().__init__(timer)
        self.policy = RandomPolicy(action_spec)
        self.random_steps = None
        self.loop = Steps()

    def parts(self) -> dict[str, Any]:
        """The step count."""
        return {"loop": self.loop}

    def observe(self, batch: TensorDictBase) -> dict[str, Any]:
        """Count the steps."""
        self.loop.step += batch.numel()
        return {"agent/mode": "random"}
