"""Frames/s of the bare expert rollout loop against make_demos writing the dataset, side by side.

Target: writing costs at most 25% on top of simulation, i.e. ratio >= 0.8.
Usage: python benchmarks/make_demos.py [--env push] [--n 200] [--repeats 2]
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from vins_lerobot.cli import ArgumentParser
from vins_lerobot.data.demos import DemoConfig, make_demos
from vins_lerobot.data.rollout import rollout
from vins_lerobot.envs.fetch import get_task, make_env
from vins_lerobot.experts import make_expert
from vins_lerobot.seeds import reset_seeds


def bare_rollouts(task: str, n: int, seed: int) -> tuple[int, float]:
    """The same env, expert and seeds as make_demos, with nothing written."""
    env, expert = make_env(task), make_expert(task)
    frames, kept = 0, 0
    start = time.perf_counter()
    for s in reset_seeds(seed):
        if kept == n:
            break
        episode = rollout(env, get_task(task), expert, s, 0.0, np.random.default_rng([s, 1]))
        kept += episode.success
        frames += episode.length * episode.success
    return frames, time.perf_counter() - start


def written_rollouts(task: str, n: int, seed: int, root: Path) -> tuple[int, float]:
    out = root / f"bench_{task}"
    start = time.perf_counter()
    report = make_demos(DemoConfig(task=task, n=n, seed=seed, out=out, overwrite=True), progress=False)
    return report.frames, time.perf_counter() - start


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--env", default="push")
    p.add_argument("--n", type=int, default=200)
    p.add_argument("--repeats", type=int, default=2)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        written_rollouts(a.env, 5, 99, Path(tmp))  # warm-up: imports, first env construction
        bare, written = [], []
        for r in range(a.repeats):  # interleaved so machine load affects both alike
            f, t = bare_rollouts(a.env, a.n, r)
            bare.append(f / t)
            f, t = written_rollouts(a.env, a.n, r, Path(tmp))
            written.append(f / t)
        shutil.rmtree(tmp, ignore_errors=True)
    b, w = max(bare), max(written)
    print(f"{a.env}, {a.n} episodes, best of {a.repeats}:")
    print(f"  bare expert rollouts      {b:8.0f} frames/s")
    print(f"  make_demos (with writing) {w:8.0f} frames/s")
    print(f"  ratio written/bare        {w / b:8.2f}   (target >= 0.80)")


if __name__ == "__main__":
    main()
