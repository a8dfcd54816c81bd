"""A checkpoint's config is read back as LeRobot reads it, without LeRobot's seconds-long parse."""

from lerobot.configs.policies import PreTrainedConfig

from vins_lerobot.checkpoints import policy_config


def test_a_checkpoints_config_decodes_as_lerobots_from_pretrained(trained_checkpoints):
    for policy_type, path in trained_checkpoints.items():
        ours, lerobots = policy_config(path), PreTrainedConfig.from_pretrained(path)
        assert type(ours) is type(lerobots) and ours.type == policy_type
        assert ours == lerobots
    assert policy_config(trained_checkpoints["vins"], {"search_margin": 0.5}).search_margin == 0.5
