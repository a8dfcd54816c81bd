"""The iql policy's processors: LeRobot's standard normalisation pipeline (see policies/common.py)."""

from vins_lerobot.policies.common import make_state_goal_processors
from vins_lerobot.policies.iql.configuration_iql import IqlConfig


def make_iql_pre_post_processors(config: IqlConfig, dataset_stats=None):
    return make_state_goal_processors(config, dataset_stats)
