"""VINS+RL: keep improving V and M of a vins checkpoint with environment interaction (Algorithm 3).

    python pipelines/train_rl.py --policy.path=<vins checkpoint> --env push --env_steps 100000 --output_dir outputs/rl_push

Rerun the same command to resume a killed run from its last checkpoint.
"""

import sys
from dataclasses import dataclass

from vins_lerobot.cli import parse_config, refused

# LeRobot's spelling of the config's fields
RL_FLAGS = {"policy.path": "policy_path", "env": "task", "eval.n_episodes": "eval_episodes", "dataset.root": "dataset_root"}


def main(argv=None) -> int:
    from vins_lerobot.rl.vins_rl import RLConfig, RLError, run_summary, train_rl, validate  # torch: under run_cli

    @dataclass
    class TrainRLCommand(RLConfig):
        progress: bool = True  # a progress bar (--no_progress: none)

    cfg = parse_config(TrainRLCommand, argv, __doc__, flags=RL_FLAGS)
    from vins_lerobot.locks import Busy, exclusive

    try:
        with exclusive(cfg.output_dir, "--output_dir"):  # one run a folder; a second is refused, naming the first
            validate(cfg)
            result = train_rl(cfg, progress=cfg.progress)
    except (RLError, Busy) as e:
        return refused(str(e))
    print(run_summary(result, cfg.output_dir))
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, "the newest checkpoint is kept; rerun the same command to resume from it"))
