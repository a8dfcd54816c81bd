"""A checkpoint's config is read back as LeRobot reads it, without LeRobot's seconds-long parse."""

from lerobot.configs.policies import PreTrainedConfig

from vins_lerobot.checkpoints import policy_config


def test_a_checkpoints_config_decodes_as_lerobots_from_pretrained(trained_checkpoints):
    for policy_type, path in trained_checkpoints.items():
        ours, lerobots = policy_config(path), PreTrainedConfig.from_pretrained(path)
        assert type(ours) is type(lerobots) and ours.type == policy_type
        assert ours == lerobots
    assert policy_config(trained_checkpoints["vins"], {"search_margin": 0.5}).search_margin == 0.5


def test_the_peers_configs_decode_as_lerobots_from_pretrained(tmp_path):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    from vins_lerobot.policies.iql.configuration_iql import IqlConfig

    features = {"observation.state": PolicyFeature(FeatureType.STATE, (25,))}
    action = {"action": PolicyFeature(FeatureType.ACTION, (4,))}
    for config in (DiffusionConfig(input_features=features, output_features=action, horizon=8, n_action_steps=4),
                   IqlConfig(input_features=features, output_features=action)):
        folder = tmp_path / config.type
        folder.mkdir()
        config._save_pretrained(folder)
        assert policy_config(folder) == PreTrainedConfig.from_pretrained(folder)
