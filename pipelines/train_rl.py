"""VINS+RL: keep improving V and M of a vins checkpoint with environment interaction (Algorithm 3).

    python pipelines/train_rl.py --policy.path=<vins checkpoint> --env push --env_steps 100000 --output_dir outputs/rl_push

Rerun the same command to resume a killed run from its last checkpoint.
"""

import sys
from pathlib import Path

from vins_lerobot.cli import ArgumentParser
from vins_lerobot.envs.fetch import TASKS


def main(argv=None) -> int:
    from vins_lerobot.policies.vins.configuration_vins import NS_ANCHORS  # torch: under run_cli's signal handlers
    from vins_lerobot.rl.vins_rl import RLConfig, RLError, run_summary, train_rl, validate

    p = ArgumentParser(description=__doc__)
    p.add_argument("--policy.path", dest="policy_path", type=Path, required=True, help="a vins pretrained_model folder")
    p.add_argument("--output_dir", type=Path, required=True)
    p.add_argument("--env", default=None, metavar="TASK",
                   help=f"{', '.join(sorted(TASKS))} or metaworld/<task> (default: the task of the policy's dataset)")
    p.add_argument("--env_steps", type=int, default=100_000)
    p.add_argument("--around_bc", action="store_true", help="search around the BC action (default: around a = 0)")
    p.add_argument("--alpha", type=float, default=None, help="search radius (default: 1 around 0, the checkpoint's around BC)")
    p.add_argument("--n_collect", type=int, default=1000, help="n_t: env steps per stage (whole batches of episodes)")
    p.add_argument("--n_inner", type=int, default=500, help="N_inner: updates of V and M per stage")
    p.add_argument("--batch_size", type=int, default=256)
    p.add_argument("--eval_freq", type=int, default=5000, help="env steps between evaluations and checkpoints")
    p.add_argument("--eval.n_episodes", dest="eval_episodes", type=int, default=50, help="episodes per evaluation")
    p.add_argument("--n_envs", type=int, default=10, help="episodes collected in lockstep")
    p.add_argument("--gamma", type=float, default=None, help="TD discount in the RL phase (default: the checkpoint's)")
    p.add_argument("--bootstrap_time_limit", action="store_true",
                   help="treat the time limit as a cut, not a terminal state: bootstrap V past it (needs --gamma < 1)")
    p.add_argument("--ns_mu", type=float, default=0.0,
                   help="keep mu x L_ns on demonstration states during RL (default 0: the paper's TD only)")
    p.add_argument("--ns_anchor", choices=NS_ANCHORS, default="target",
                   help="anchor of L_ns during RL: V_target(s) (moves with TD) or the demonstration's discounted return")
    p.add_argument("--clip_targets", action="store_true",
                   help="clip TD targets and L_ns anchors to [-1 / (1 - gamma), 0], as HER does (needs --gamma < 1)")
    p.add_argument("--mc_mu", type=float, default=0.0,
                   help="keep mu x L_mc, V's regression on the demonstrations' discounted return (default 0)")
    p.add_argument("--freeze_value", action="store_true",
                   help="keep the offline V; only M (and pi_BC with --bc_on_successes) learns from interaction")
    p.add_argument("--bc_on_successes", action="store_true",
                   help="also fit the BC prior to the demonstrations and the agent's episodes that end at the goal"
                        " (self-imitation, not in the paper; needs --around_bc)")
    p.add_argument("--her_k", type=int, default=0,
                   help="goal relabelling (HER's future strategy, not in the paper): store each collected transition"
                        " this many more times with an achieved goal of a later step of its episode (Fetch; e.g. 4)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dataset.root", dest="dataset_root", type=Path, default=None,
                   help="the demonstrations (default: the checkpoint's training dataset)")
    p.add_argument("--no_progress", action="store_true")
    a = p.parse_args(argv)
    cfg = RLConfig(policy_path=a.policy_path, output_dir=a.output_dir, task=a.env, env_steps=a.env_steps,
                   around_bc=a.around_bc, alpha=a.alpha, n_collect=a.n_collect, n_inner=a.n_inner,
                   batch_size=a.batch_size, eval_freq=a.eval_freq, eval_episodes=a.eval_episodes, n_envs=a.n_envs,
                   gamma=a.gamma, bootstrap_time_limit=a.bootstrap_time_limit, ns_mu=a.ns_mu, ns_anchor=a.ns_anchor,
                   clip_targets=a.clip_targets, mc_mu=a.mc_mu, freeze_value=a.freeze_value,
                   bc_on_successes=a.bc_on_successes, her_k=a.her_k, seed=a.seed,
                   dataset_root=a.dataset_root)
    from vins_lerobot.atomic import Busy, exclusive

    try:
        with exclusive(cfg.output_dir, "--output_dir"):  # one run a folder; a second is refused, naming the first
            validate(cfg)
            result = train_rl(cfg, progress=not a.no_progress)
    except (RLError, Busy) as e:
        p.error(str(e))
    print(run_summary(result, cfg.output_dir))
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, "the newest checkpoint is kept; rerun the same command to resume from it"))
