"""Env steps/s and updates/s of VINS+RL (`pipelines/train_rl.py`'s loop), next to bare env stepping, the
SAC + HER baseline at the same update ratio and the RLPD-style peer (LeRobot's SAC, 10 critics, at its default
0.5 update steps an env step), and the projected time of 1e5 env steps.

    python benchmarks/rl_throughput.py --vins <vins pretrained_model> [--env_steps 5000] [--rlpd_steps 2000]

Every row runs in this process on one core, one after the other. Target: 1e5 env steps with the
default stages (N_inner 500 per 1,000 env steps) in under an hour.
"""

import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.cli import ArgumentParser
from vins_lerobot.envs.fetch import get_task, make_env
from vins_lerobot.rl.baselines import BaselineConfig, make_agent
from vins_lerobot.rl.vins_rl import RLConfig, train_rl
from vins_lerobot.study.rl import VINS_RL_OPTIONS, VINS_RL_VARIANTS


def bare_rate(task, steps: int) -> float:
    env, rng = make_env(task), np.random.default_rng(0)
    start = time.perf_counter()
    for i in range(steps):
        if i % 50 == 0:
            env.reset(seed=i)
        env.step(rng.uniform(-1, 1, 4))
    return steps / (time.perf_counter() - start)


def sac_rate(task, steps: int) -> float:
    """SAC + HER env steps/s once learning has started (its default 0.5 updates per env step)."""
    model = make_agent(task, BaselineConfig("sac_her", env_steps=steps + 1000, learning_starts=1000))
    model.learn(1000)  # the random-action warm-up, not timed
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def rlpd_rates(root: Path, out: Path, steps: int) -> tuple[float, float, float]:
    """The RLPD-style peer's env steps/s collecting, update steps/s, and env steps/s overall, once learning has
    started (the 1,000 random-action steps before it are not timed)."""
    from vins_lerobot.rl.rlpd import RLPDConfig, train_rlpd

    warm = RLPDConfig(root, out, env_steps=steps * math.ceil(1000 / steps), eval_freq=steps, eval_episodes=1)
    train_rlpd(warm, log=lambda *_: None)  # resumed below: the same options, more env steps
    start = time.perf_counter()
    r = train_rlpd(replace(warm, env_steps=warm.env_steps + steps), log=lambda *_: None)
    wall = time.perf_counter() - start
    return r["env_steps_this_run"] / r["collect_seconds"], r["updates_this_run"] / r["update_seconds"], steps / wall


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--vins", type=Path, required=True, help="a vins pretrained_model")
    p.add_argument("--env", default="push")
    p.add_argument("--env_steps", type=int, default=5000, help="VINS+RL env steps to time (a multiple of 1,000)")
    p.add_argument("--sac_steps", type=int, default=2000)
    p.add_argument("--rlpd_steps", type=int, default=1000, help="RLPD env steps to time (a multiple of 50)")
    a = p.parse_args()
    torch.set_num_threads(1)
    task = get_task(a.env)
    bare = bare_rate(task, 5000)
    with tempfile.TemporaryDirectory() as tmp:
        variants = (("paper (TD only, around 0)", {}), ("study (VINS_RL_OPTIONS)", VINS_RL_OPTIONS),
                    ("study + BC self-imitation", VINS_RL_VARIANTS["vins_rl_self_imitation"]),
                    ("V frozen (M learns)", VINS_RL_VARIANTS["vins_rl_model_only"]))
        overall_rates = {}
        for i, (name, options) in enumerate(variants):
            cfg = RLConfig(policy_path=a.vins, output_dir=Path(tmp) / str(i), task=a.env,
                           env_steps=a.env_steps, eval_freq=a.env_steps, eval_episodes=10, **options)
            start = time.perf_counter()
            r = train_rl(cfg, progress=False, log=lambda *_: None)
            wall = time.perf_counter() - start
            collect, update = r["env_steps_this_run"] / r["collect_seconds"], r["updates_this_run"] / r["update_seconds"]
            overall = overall_rates[name] = a.env_steps / wall
            print(f"VINS+RL {name}: {collect:.0f} env steps/s collecting ({collect / bare:.2f}x bare),"
                  f" {update:.0f} updates/s; overall {overall:.0f} env steps/s with updates and 2 evaluations of"
                  f" 10 episodes: 1e5 env steps in about {1e5 / overall / 60:.0f} min")
        from vins_lerobot.checkpoints import checkpoint_dataset_root

        rlpd_collect, rlpd_updates, rlpd = rlpd_rates(checkpoint_dataset_root(a.vins), Path(tmp) / "rlpd", a.rlpd_steps)
    sac = sac_rate(task, a.sac_steps)
    print(f"bare env, random actions: {bare:.0f} steps/s")
    study = overall_rates["study (VINS_RL_OPTIONS)"]
    print(f"SAC + HER (0.5 updates per env step): {sac:.0f} env steps/s overall, {study / sac:.1f}x fewer than"
          f" the study's VINS+RL; 1e5 env steps in about {1e5 / sac / 60:.0f} min")
    print(f"RLPD-style SAC (10 critics, batch 256, 0.5 update steps per env step): {rlpd_collect:.0f} env steps/s"
          f" collecting, {rlpd_updates:.1f} update steps/s; {rlpd:.1f} env steps/s overall, {study / rlpd:.1f}x fewer"
          f" than the study's VINS+RL; 1e5 env steps in about {1e5 / rlpd / 3600:.1f} h")


if __name__ == "__main__":
    main()
