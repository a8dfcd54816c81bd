"""The RLPD-style peer: LeRobot's SAC with RLPD's critics, learning from the demonstrations and its own env steps.

    python pipelines/train_rlpd.py --dataset.root=datasets/fetch_push_100 --env_steps 100000 --output_dir outputs/rlpd_push

Rerun the same command to resume a killed run from its last checkpoint.
"""

import sys

from vins_lerobot.cli import parse_config, refused


def main(argv=None) -> int:
    from vins_lerobot.rl.rlpd import RLPDConfig  # torch: under run_cli's signal handlers

    cfg = parse_config(RLPDConfig, argv, __doc__, flags={"dataset.root": "dataset_root", "env": "task",
                                                          "eval.n_episodes": "eval_episodes"})
    from vins_lerobot.locks import Busy, exclusive
    from vins_lerobot.rl.rlpd import RLError, train_rlpd, validate
    from vins_lerobot.rl.vins_rl import run_summary

    try:
        with exclusive(cfg.output_dir, "--output_dir"):  # one run a folder; a second is refused, naming the first
            validate(cfg)
            result = train_rlpd(cfg)
    except (RLError, Busy) as e:
        return refused(str(e))
    print(run_summary(result, cfg.output_dir, "update steps", 1))
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, "the newest checkpoint is kept; rerun the same command to resume from it"))
