"""Real environments: ``make_env`` and dynamics shifts on a schedule."""

from fastslow.envs.make import dynamics_shift, make_env
from fastslow.envs.shifts import (
    PARAMETERS,
    BodyMassScale,
    DynamicsParameter,
    DynamicsShift,
    FrictionScale,
    Gravity,
    Shift,
)

__all__ = [
    "PARAMETERS",
    "BodyMassScale",
    "DynamicsParameter",
    "DynamicsShift",
    "FrictionScale",
    "Gravity",
    "Shift",
    "dynamics_shift",
    "make_env",
]
