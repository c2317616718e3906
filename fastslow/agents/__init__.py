"""Agents: objects built from the library's components, one per ``agent.kind``.

Each agent has the policy it acts with, :meth:`~fastslow.agents.base.Agent.observe` (learn
from one collected batch, return metrics), the policy to evaluate, and
``state_dict``/``load_state_dict`` (:class:`~fastslow.agents.base.Agent`). Nothing here
reads a recipe or knows of run directories: the runner
(:func:`fastslow.experiments.loop.run_agent`) or a user's own TorchRL loop drives them,
and :mod:`fastslow.experiments.build` builds them from a recipe.
"""

from __future__ import annotations

from fastslow.agents.base import Agent, AgentBase, Evaluation, Steps, last_change
from fastslow.agents.evaluate import evaluate, evaluate_batch
from fastslow.agents.fast_slow import FastSlowAgent
from fastslow.agents.mbpo_learner import MBPOLearner, MBPOModel, MBPOSchedule
from fastslow.agents.model_error_agent import ModelErrorProbe
from fastslow.agents.planner_agent import PlannerAgent
from fastslow.agents.random_agent import RandomAgent
from fastslow.agents.real_data import extend_real, make_real_buffer
from fastslow.agents.sac_agent import SACAgent

__all__ = [
    "Agent",
    "AgentBase",
    "Evaluation",
    "FastSlowAgent",
    "MBPOLearner",
    "MBPOModel",
    "MBPOSchedule",
    "ModelErrorProbe",
    "PlannerAgent",
    "RandomAgent",
    "SACAgent",
    "Steps",
    "evaluate",
    "evaluate_batch",
    "extend_real",
    "last_change",
    "make_real_buffer",
]
