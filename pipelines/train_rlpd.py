"""The RLPD-style peer: LeRobot's SAC with RLPD's critics, learning from the demonstrations and its own env steps.

    python pipelines/train_rlpd.py --dataset.root=datasets/fetch_push_100 --env_steps 100000 --output_dir outputs/rlpd_push

Rerun the same command to resume a killed run from its last checkpoint.
"""

import sys
from pathlib import Path

from vins_lerobot.cli import ArgumentParser
from vins_lerobot.envs.fetch import TASKS


def main(argv=None) -> int:
    from vins_lerobot.rl.rlpd import RLPDConfig  # torch: under run_cli's signal handlers

    defaults = RLPDConfig(Path(), Path())
    p = ArgumentParser(description=__doc__)
    p.add_argument("--dataset.root", dest="dataset_root", type=Path, required=True, help="the demonstrations")
    p.add_argument("--output_dir", type=Path, required=True)
    p.add_argument("--env", default=None, metavar="TASK",
                   help=f"{', '.join(sorted(TASKS))} or metaworld/<task> (default: the dataset's task)")
    p.add_argument("--env_steps", type=int, default=defaults.env_steps)
    p.add_argument("--eval_freq", type=int, default=defaults.eval_freq, help="env steps between evaluations and checkpoints")
    p.add_argument("--eval.n_episodes", dest="eval_episodes", type=int, default=defaults.eval_episodes)
    p.add_argument("--num_critics", type=int, default=defaults.num_critics)
    p.add_argument("--num_subsample_critics", type=int, default=defaults.num_subsample_critics,
                   help="the TD target's min is over this many critics, drawn afresh each update")
    p.add_argument("--utd_ratio", type=int, default=defaults.utd_ratio, help="critic updates per update step")
    p.add_argument("--update_every", type=int, default=defaults.update_every, help="env steps per update step")
    p.add_argument("--batch_size", type=int, default=defaults.batch_size,
                   help="per critic update: half demonstrations, half the agent's own transitions")
    p.add_argument("--learning_starts", type=int, default=defaults.learning_starts,
                   help="env steps of uniform random actions before the first update")
    p.add_argument("--discount", type=float, default=defaults.discount)
    p.add_argument("--n_envs", type=int, default=defaults.n_envs, help="episodes collected in lockstep")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    cfg = RLPDConfig(a.dataset_root, a.output_dir, task=a.env, env_steps=a.env_steps, eval_freq=a.eval_freq,
                     eval_episodes=a.eval_episodes, seed=a.seed, num_critics=a.num_critics,
                     num_subsample_critics=a.num_subsample_critics, utd_ratio=a.utd_ratio, update_every=a.update_every,
                     batch_size=a.batch_size, learning_starts=a.learning_starts, discount=a.discount, n_envs=a.n_envs)
    from vins_lerobot.atomic import Busy, exclusive
    from vins_lerobot.rl.rlpd import RLError, train_rlpd, validate
    from vins_lerobot.rl.vins_rl import run_summary

    try:
        with exclusive(cfg.output_dir, "--output_dir"):  # one run a folder; a second is refused, naming the first
            validate(cfg)
            result = train_rlpd(cfg)
    except (RLError, Busy) as e:
        p.error(str(e))
    print(run_summary(result, cfg.output_dir, "update steps", 1))
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, "the newest checkpoint is kept; rerun the same command to resume from it"))
