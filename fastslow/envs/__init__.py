"""Real environments: ``make_env``, dynamics shifts on a schedule, a toy system.

Importing this package registers ``fastslow/PointMass-v0`` (:mod:`fastslow.envs.toy`)
with gymnasium.
"""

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
from fastslow.envs.toy import PointMassEnv, register

register()

__all__ = [
    "PARAMETERS",
    "BodyMassScale",
    "DynamicsParameter",
    "DynamicsShift",
    "FrictionScale",
    "Gravity",
    "PointMassEnv",
    "Shift",
    "dynamics_shift",
    "make_env",
]
