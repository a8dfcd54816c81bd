"""The bc policy's processors: LeRobot's standard normalisation pipeline (see policies/common.py)."""

from vins_lerobot.policies.bc.configuration_bc import BcConfig
from vins_lerobot.policies.common import make_state_goal_processors


def make_bc_pre_post_processors(config: BcConfig, dataset_stats=None):
    return make_state_goal_processors(config, dataset_stats)
