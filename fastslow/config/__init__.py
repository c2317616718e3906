"""Typed recipes: YAML files that map onto dataclasses, with dotted overrides.

A recipe has one section per part of the system (``env``, ``agent``, ``model``,
``planner``, ``sac``, ``switching``, ``logging``, ``run``, ``checkpoint``). Every key has
a type, a default, a one-line meaning and, where the paper fixes it, the paper's value
and section. Loading is strict: unknown keys (with the closest valid key suggested), wrong
types and impossible values raise :class:`ConfigError` naming the file and the key.

Why not Hydra/OmegaConf: the recipes are small and flat, and we want each error to name
one file and one key with no interpolation chains to trace (DESIGN.md, principle 5).

Examples:
    >>> from fastslow.config import Config, apply_overrides, from_dict
    >>> cfg = from_dict(apply_overrides({}, ["agent.total_steps=500"]), source="<doc>")
    >>> cfg.agent.total_steps, cfg.env.name, cfg.env.max_episode_steps
    (500, 'HalfCheetah-v5', 250)
"""

from __future__ import annotations

from fastslow.config.detectors import (
    BiasDetectorConfig,
    LearnedDetectorConfig,
    MBCDConfig,
    PersistenceDetectorConfig,
    RescoredDetectorConfig,
    SwitchingConfig,
)
from fastslow.config.env import AgentConfig, EnvConfig, ShiftConfig
from fastslow.config.fields import ConfigError
from fastslow.config.files import load_config, read_recipe
from fastslow.config.learning import REFIT_STEPS, ModelConfig, PlannerConfig, SACConfig
from fastslow.config.parse import apply_overrides, from_dict, to_dict, to_yaml
from fastslow.config.recipe import Config
from fastslow.config.reference import reference_markdown
from fastslow.config.run import CheckpointConfig, LoggingConfig, RunConfig, WandbConfig

__all__ = [
    "REFIT_STEPS",
    "AgentConfig",
    "BiasDetectorConfig",
    "CheckpointConfig",
    "Config",
    "ConfigError",
    "EnvConfig",
    "LearnedDetectorConfig",
    "LoggingConfig",
    "MBCDConfig",
    "ModelConfig",
    "PersistenceDetectorConfig",
    "PlannerConfig",
    "RescoredDetectorConfig",
    "RunConfig",
    "SACConfig",
    "ShiftConfig",
    "SwitchingConfig",
    "WandbConfig",
    "apply_overrides",
    "from_dict",
    "load_config",
    "read_recipe",
    "reference_markdown",
    "to_dict",
    "to_yaml",
]
