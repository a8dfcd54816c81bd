"""Importing this registers the `bc`, `vins` and `iql` policy types with LeRobot (iql's networks need torchrl,
imported only when one is built)."""

from vins_lerobot.policies.bc.configuration_bc import BcConfig
from vins_lerobot.policies.iql.configuration_iql import IqlConfig
from vins_lerobot.policies.vins.configuration_vins import VinsConfig

__all__ = ["BcConfig", "IqlConfig", "VinsConfig"]
