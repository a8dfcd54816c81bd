import os

# Tests never reach the Hub: a missing file must fail, not download.
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def push_demos(tmp_path_factory):
    """A small real Push dataset made by the CLI's code path, shared by read-only tests."""
    from vins_lerobot.data.demos import DemoConfig, make_demos

    root = tmp_path_factory.mktemp("demos") / "fetch_push_6"
    report = make_demos(DemoConfig(task="push", n=6, seed=3, out=root), progress=False)
    return report


def small_train_config(policy_type, dataset_root, output_dir, steps=30, **policy_kwargs):
    """A few-step in-memory training run of small networks on a tiny real dataset."""
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    from vins_lerobot.policies.bc.configuration_bc import BcConfig
    from vins_lerobot.policies.iql.configuration_iql import IqlConfig
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig

    config_class = {"bc": BcConfig, "vins": VinsConfig, "iql": IqlConfig}[policy_type]
    return TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=f"local/{dataset_root.name}", root=str(dataset_root)),
        policy=config_class(hidden_dim=64, **policy_kwargs), output_dir=output_dir, steps=steps, batch_size=64,
        save_freq=max(steps // 2, 1), log_freq=10, num_workers=0, eval_freq=0, seed=7,
    )


@pytest.fixture
def train_config():
    return small_train_config


@pytest.fixture(scope="session")
def trained_checkpoints(push_demos, tmp_path_factory):
    """A bc and a vins checkpoint trained briefly on the shared Push dataset (the vins one always searches, so the
    tests of the search have one to look at)."""
    from vins_lerobot.training.in_memory import train

    root = tmp_path_factory.mktemp("ckpt")
    paths = {}
    for policy_type in ("bc", "vins"):
        fields = {"search": "on"} if policy_type == "vins" else {}
        result = train(small_train_config(policy_type, push_demos.out, root / policy_type, steps=200, **fields),
                       progress=False)
        paths[policy_type] = result.output_dir / "checkpoints" / "last" / "pretrained_model"
    return paths
