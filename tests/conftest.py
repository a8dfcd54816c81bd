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
