"""Reading a checkpoint's config.json: vins_lerobot.checkpoints.policy_config against LeRobot's
PreTrainedConfig.from_pretrained, on the same file, side by side in one process on one core.

    python benchmarks/config_load.py [--loads 5]

An evaluation reads a checkpoint's config three times (the checkpoint check, the options check, the load), the study
once more per evaluated method. Target: policy_config under 50 ms a load, and the same config object.
"""

import tempfile
import time
from pathlib import Path

import torch

from vins_lerobot.cli import ArgumentParser


def ms_per_load(load, folder: Path, loads: int) -> float:
    start = time.perf_counter()
    for _ in range(loads):
        load(folder)
    return 1000 * (time.perf_counter() - start) / loads


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--loads", type=int, default=5, help="loads timed each way")
    a = p.parse_args()
    if a.loads < 1:
        p.error(f"--loads must be >= 1, got {a.loads}")
    torch.set_num_threads(1)
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.configs.types import FeatureType, PolicyFeature

    from vins_lerobot.checkpoints import policy_config
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig

    config = VinsConfig(input_features={"observation.state": PolicyFeature(FeatureType.STATE, (39,))},
                        output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))})
    with tempfile.TemporaryDirectory() as tmp:
        config._save_pretrained(Path(tmp))
        assert policy_config(tmp) == PreTrainedConfig.from_pretrained(tmp) == config
        ours = ms_per_load(policy_config, Path(tmp), a.loads)
        lerobots = ms_per_load(PreTrainedConfig.from_pretrained, Path(tmp), a.loads)
    print(f"vins config.json, {a.loads} loads each: policy_config {ours:.1f} ms a load,"
          f" PreTrainedConfig.from_pretrained {lerobots:.0f} ms a load ({lerobots / ours:.0f}x);"
          f" target under 50 ms: {'met' if ours < 50 else 'NOT met'}")


if __name__ == "__main__":
    main()
