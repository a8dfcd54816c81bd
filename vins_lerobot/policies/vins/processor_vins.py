"""The vins policy's processors: LeRobot's standard normalisation pipeline (see policies/common.py)."""

from vins_lerobot.policies.common import make_state_goal_processors
from vins_lerobot.policies.vins.configuration_vins import VinsConfig


def make_vins_pre_post_processors(config: VinsConfig, dataset_stats=None):
    return make_state_goal_processors(config, dataset_stats)
