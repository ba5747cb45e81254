"""Pure plant models at the network rate: operator arm and HSI, teleoperator and environment."""

from hapnet.plant.device import HsiArm, HsiParams, Teleoperator, TeleoperatorParams
from hapnet.plant.environment import ENVIRONMENTS, Environment, environment
from hapnet.plant.operator import SCENARIOS, ArmParams, Intent, make_intent

__all__ = [
    "ENVIRONMENTS",
    "SCENARIOS",
    "ArmParams",
    "Environment",
    "HsiArm",
    "HsiParams",
    "Intent",
    "Teleoperator",
    "TeleoperatorParams",
    "environment",
    "make_intent",
]
