"""Importing this registers the `bc` and `vins` policy types with LeRobot."""

from vins_lerobot.policies.bc.configuration_bc import BcConfig
from vins_lerobot.policies.vins.configuration_vins import VinsConfig

__all__ = ["BcConfig", "VinsConfig"]
