"""Agent loops, one per ``agent.kind``.

Each loop takes a :class:`~fastslow.experiments.context.RunContext` and returns summary
metrics. The loops are built from the library's components and read top to bottom.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastslow.agents.evaluate import evaluate
from fastslow.agents.fast_slow import run_fast_slow
from fastslow.agents.model_error_agent import run_model_error
from fastslow.agents.planner_agent import run_planner
from fastslow.agents.random_agent import run_random
from fastslow.agents.sac_agent import run_sac

__all__ = [
    "AGENTS",
    "evaluate",
    "run_fast_slow",
    "run_model_error",
    "run_planner",
    "run_random",
    "run_sac",
]

#: ``agent.kind`` -> loop.
AGENTS: dict[str, Callable[..., dict[str, Any]]] = {
    "random": run_random,
    "planner": run_planner,
    "sac": run_sac,
    "fast_slow": run_fast_slow,
    "model_error": run_model_error,
}
