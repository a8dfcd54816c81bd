import pytest

from vins_lerobot.training.in_memory import train


@pytest.fixture(scope="session")
def trained_checkpoints(push_demos, tmp_path_factory):
    """A bc and a vins checkpoint trained briefly on the shared Push dataset."""
    from tests.conftest import small_train_config

    root = tmp_path_factory.mktemp("ckpt")
    paths = {}
    for policy_type in ("bc", "vins"):
        result = train(small_train_config(policy_type, push_demos.out, root / policy_type, steps=200), progress=False)
        paths[policy_type] = result.output_dir / "checkpoints" / "last" / "pretrained_model"
    return paths
