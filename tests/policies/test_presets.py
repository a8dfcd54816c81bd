"""Presets follow the dataset's feature names, not its robot_type label, and the checkpoint records which applied."""

import json

import pytest

from vins_lerobot.data.features import demo_features
from vins_lerobot.envs.tasks import get_task
from vins_lerobot.policies.presets import FETCH, METAWORLD, matching_preset


def test_a_preset_applies_where_the_dataset_has_its_feature_names():
    assert matching_preset(demo_features(get_task("push"))) == FETCH
    assert matching_preset(demo_features(get_task("reach"))) == FETCH  # no object: the gripper and goal suffice
    assert matching_preset(demo_features(get_task("metaworld/assembly-v3"))) == METAWORLD
    generic = {k: {**v, "names": [f"q{i}" for i in range(v["shape"][0])]} for k, v in
               demo_features(get_task("push")).items() if v.get("names")}
    assert matching_preset(generic) is None  # a real robot's dataset labelled "fetch" gets the generic defaults
    grouped = {"observation.state": {"names": {"motors": ["grip_pos_x", "grip_pos_y", "grip_pos_z", "gripper_state_r"]}},
               "observation.environment_state": {"names": ["goal_x", "goal_y", "goal_z"]}}
    assert matching_preset(grouped) == FETCH  # LeRobot's dict of name lists reads as its names


def test_the_checkpoint_records_its_preset(trained_checkpoints):
    config = json.loads((trained_checkpoints["vins"] / "config.json").read_text())
    assert config["preset"] == FETCH and config["goal_key"] == "observation.environment_state"


def test_an_unknown_preset_is_refused_naming_the_known_ones():
    from vins_lerobot.policies.bc.configuration_bc import BcConfig

    with pytest.raises(ValueError, match="preset must be one of"):
        BcConfig(preset="franka")
    assert BcConfig(preset="none").preset == "none"
