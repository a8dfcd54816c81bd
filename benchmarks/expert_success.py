"""Success of the scripted experts over fresh seeds (the numbers in the README).

Usage: python benchmarks/expert_success.py [--env push] [--episodes 1000] [--noise 0.0] [--seed 1000]
"""

from __future__ import annotations

import time

import numpy as np

from vins_lerobot.cli import ArgumentParser
from vins_lerobot.data.rollout import rollout
from vins_lerobot.envs.fetch import TASKS, get_task, make_env
from vins_lerobot.experts import make_expert
from vins_lerobot.seeds import reset_seeds


def measure(task: str, episodes: int, noise: float, seed: int) -> dict:
    env, expert = make_env(task), make_expert(task)
    final = any_step = 0
    failed = []
    seeds = reset_seeds(seed)
    start = time.perf_counter()
    for _ in range(episodes):
        s = next(seeds)
        ep = rollout(env, get_task(task), expert, s, noise, np.random.default_rng([s, 1]))
        final += ep.success
        any_step += ep.success_any
        if not ep.success:
            failed.append(s)
    return {"final": final / episodes, "any": any_step / episodes, "failed_seeds": failed,
            "seconds": time.perf_counter() - start}


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--env", default="all", choices=["all", *TASKS])
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--noise", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=1000, help="seed of the reset-seed stream (demos use 0)")
    a = p.parse_args()
    for name in TASKS if a.env == "all" else [a.env]:
        r = measure(name, a.episodes, a.noise, a.seed)
        print(f"{get_task(name).env_id:22s} noise {a.noise:g}: success {r['final']:.1%} at the last step,"
              f" {r['any']:.1%} at any step, over {a.episodes} seeds ({r['seconds']:.0f} s);"
              f" failed seeds {r['failed_seeds'][:10]}")


if __name__ == "__main__":
    main()
