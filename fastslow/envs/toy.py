"""A point mass on an incline: a cheap, known system for tests and first experiments.

``fastslow/PointMass-v0`` (registered with gymnasium when :mod:`fastslow.envs` is
imported): a unit mass on a 1-D incline of angle 0.1 rad between walls at ``x = ±3``.
Observation ``[x, v]``; action ``a`` in ``[-1, 1]`` pushes with force ``2 a``; gravity
pulls it down the slope with ``g sin(0.1)`` (0.98 m/s² at ``g = 9.81``) against a
damping of ``0.5 v``; a wall stops it. The reward ``-(x² + 0.01 a²)`` asks to hold the
mass at the origin; episodes start at ``x ~ U(-1, 1)``, ``v = 0`` and never terminate
(truncation is the env's ``max_episode_steps``, 50). The dynamics are linear away from
the walls, so a learned model fits them from a few hundred transitions, and ``gravity``
is an attribute, so :class:`~fastslow.envs.DynamicsShift` can change it: acting at
random lets the mass slide down to the wall, while holding it takes
``a ≈ g sin(0.1) / 2``.

Why our own: gymnasium's classic-control systems are either nonlinear with a hard
exploration problem (Pendulum swing-up, mountain car) or terminate early; a test that
"model-based SAC beats random on a learned simple system" wants a system that is
simple on purpose.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["PointMassEnv"]

ENV_ID = "fastslow/PointMass-v0"


class PointMassEnv(gym.Env):
    """A unit mass on an incline, pushed by the action, pulled by gravity.

    Args:
        gravity: Gravitational acceleration (m/s²).
        dt: Integration step (s).

    Examples:
        >>> env = PointMassEnv()
        >>> obs, _ = env.reset(seed=0)
        >>> obs.shape, env.action_space.shape
        ((2,), (1,))
        >>> _, reward, terminated, truncated, _ = env.step(np.array([0.49], dtype=np.float32))
        >>> bool(reward <= 0), terminated
        (True, False)
    """

    # gym.Env declares ``metadata`` an instance variable: a ClassVar here clashes with it.
    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012
    SLOPE = 0.1
    DAMPING = 0.5
    WALL = 3.0

    def __init__(self, gravity: float = 9.81, dt: float = 0.1) -> None:
        self.gravity, self.dt = gravity, dt
        high = np.array([np.inf, np.inf], dtype=np.float32)
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._state = np.zeros(2, dtype=np.float64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start at ``x ~ U(-1, 1)`` at rest."""
        super().reset(seed=seed)
        self._state = np.array([self.np_random.uniform(-1.0, 1.0), 0.0])
        return self._state.astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One semi-implicit Euler step."""
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        x: float
        v: float
        x, v = self._state
        v = v + self.dt * (2.0 * a - self.gravity * math.sin(self.SLOPE) - self.DAMPING * v)
        x = x + self.dt * v
        if abs(x) > self.WALL:  # the wall stops the mass
            x, v = math.copysign(self.WALL, x), 0.0
        self._state = np.array([x, v])
        reward = -(x**2 + 0.01 * a**2)
        return self._state.astype(np.float32), float(reward), False, False, {}


def register() -> None:
    """Register ``fastslow/PointMass-v0`` with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="fastslow.envs.toy:PointMassEnv", max_episode_steps=50)
