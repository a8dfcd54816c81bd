"""Every seed stream in one place: which env.reset seeds each use draws, so no two uses share episodes.

Demonstrations draw their reset seeds from make_demos' `--seed`; evaluation, validation, VINS+RL's
collection and the perturbations' directions each have a stream of their own, and every stream skips the
seeds a dataset used (`data.demos.dataset_seeds`), so a policy is never scored on its own demonstrations.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

SEED_RANGE = 2**31 - 1  # env.reset seeds are drawn from [0, SEED_RANGE)
# The reporting episodes: the same list for every method evaluated on a task, so comparisons are paired.
EVAL_SEED_STREAM = 20_200_410
VALIDATION_SEED_STREAM = 7_777  # for the stopping rule, tuning and investigation: never tune on the evaluation seeds
RL_SEED_STREAM = 31_337  # VINS+RL's collected episodes (+ the run's seed); demo and evaluation seeds are excluded
DIRECTION_SEED_STREAM = 31_415  # the perturbations' directions, keyed by the episode seed


def reset_seeds(seed: int) -> Iterator[int]:
    """Distinct env.reset seeds drawn from `seed`: different seeds give different initial states."""
    rng = np.random.default_rng(seed)
    seen: set[int] = set()
    while True:
        s = int(rng.integers(SEED_RANGE))
        if s not in seen:
            seen.add(s)
            yield s


def evaluation_seeds(n: int, exclude: set[int], stream: int = EVAL_SEED_STREAM) -> list[int]:
    """The first n seeds of `stream` that are not in `exclude` (a dataset's seeds)."""
    seeds = []
    for s in reset_seeds(stream):
        if s not in exclude:
            seeds.append(s)
        if len(seeds) == n:
            return seeds
    return seeds
