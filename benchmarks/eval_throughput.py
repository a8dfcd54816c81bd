"""Env steps/s of the evaluator for BC and VINS against bare env stepping with random actions.

    python benchmarks/eval_throughput.py --bc <bc pretrained_model> --vins <vins pretrained_model> [--episodes 40]

All rows run in this process on one core, side by side, with the evaluator's batch of envs.
Targets: BC >= 0.7x and VINS >= 0.5x the bare env rate.
"""

import time
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.checkpoints import load_policy
from vins_lerobot.cli import ArgumentParser
from vins_lerobot.envs.fetch import get_task, make_env
from vins_lerobot.eval.evaluate import BATCH_ENVS
from vins_lerobot.eval.rollout import PolicyActor, run_episodes
from vins_lerobot.seeds import evaluation_seeds


def bare_rate(task, seeds) -> float:
    envs = [make_env(task) for _ in range(BATCH_ENVS)]
    rng = np.random.default_rng(0)
    steps = 0
    start = time.perf_counter()
    for i in range(0, len(seeds), BATCH_ENVS):
        for env, s in zip(envs, seeds[i:i + BATCH_ENVS], strict=False):
            env.reset(seed=s)
        for _ in range(50):
            for env in envs[: len(seeds[i:i + BATCH_ENVS])]:
                env.step(rng.uniform(-1, 1, 4))
                steps += 1
    return steps / (time.perf_counter() - start)


def policy_rate(path: Path, task, seeds) -> float:
    policy, pre, post = load_policy(path)
    envs = [make_env(task) for _ in range(BATCH_ENVS)]
    steps = 0
    start = time.perf_counter()
    for i in range(0, len(seeds), BATCH_ENVS):
        batch = seeds[i:i + BATCH_ENVS]
        run_episodes(PolicyActor(policy, pre, post), task, batch, envs=envs)
        steps += 50 * len(batch)
    return steps / (time.perf_counter() - start)


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--bc", type=Path, required=True)
    p.add_argument("--vins", type=Path, required=True)
    p.add_argument("--env", default="push")
    p.add_argument("--episodes", type=int, default=40)
    a = p.parse_args()
    torch.set_num_threads(1)
    task = get_task(a.env)
    seeds = evaluation_seeds(a.episodes, set())
    bare = bare_rate(task, seeds)
    bc = policy_rate(a.bc, task, seeds)
    vins = policy_rate(a.vins, task, seeds)
    print(f"{task.env_id}, {a.episodes} episodes, batches of {BATCH_ENVS} envs, one core:")
    print(f"  bare env, random actions  {bare:7.0f} steps/s")
    print(f"  evaluator, bc             {bc:7.0f} steps/s   {bc / bare:.2f}x bare (target >= 0.7)")
    print(f"  evaluator, vins           {vins:7.0f} steps/s   {vins / bare:.2f}x bare (target >= 0.5)")


if __name__ == "__main__":
    main()
