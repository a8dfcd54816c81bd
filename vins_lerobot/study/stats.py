"""Paired differences between methods with 95% intervals, by a two-level bootstrap.

Every method of a setting is evaluated on the same evaluation seeds, and method A's training seed k is paired
with method B's seed k. The estimate is the mean over training seeds of the per-seed mean episode difference;
its interval resamples training seeds, then episodes within each (the same episodes for A and B), so it
counts both the spread between trainings and the finite number of episodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0
VERDICTS = ("better", "worse", "no detectable difference", "no verdict: 1 training seed")


@dataclass(frozen=True)
class Difference:
    mean: float  # percentage points
    low: float
    high: float
    n_seeds: int
    n_episodes: int  # per seed

    @property
    def verdict(self) -> str:
        if self.n_seeds < 2:  # the interval would miss the spread between trainings
            return "no verdict: 1 training seed"
        if self.low > 0:
            return "better"
        if self.high < 0:
            return "worse"
        return "no detectable difference"

    def cell(self) -> str:
        return f"{self.mean:+.1f} [{self.low:+.1f}, {self.high:+.1f}]"


def bootstrap_mean(d: np.ndarray, n_boot: int = N_BOOTSTRAP, seed: int = BOOTSTRAP_SEED) -> Difference:
    """Mean of per-episode values d (seeds, episodes) with its 95% two-level bootstrap interval, in points."""
    d = 100 * np.asarray(d, dtype=float)
    k, n = d.shape
    if k < 1 or n < 1:
        raise ValueError("no episodes to compare")
    rng = np.random.default_rng(seed)
    seeds = rng.integers(k, size=(n_boot, k))
    episodes = rng.integers(n, size=(n_boot, k, n))
    means = d[seeds[:, :, None], episodes].mean(axis=(1, 2))
    low, high = np.percentile(means, [2.5, 97.5])
    return Difference(float(d.mean()), float(low), float(high), k, n)


def paired(a: dict[int, np.ndarray], b: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-episode outcomes of A and B on the seeds both have, cut to the episodes both ran (a shared prefix of
    the same evaluation seeds): two (seeds, episodes) arrays, or None when they share no seed."""
    common = sorted(set(a) & set(b))
    if not common:
        return None
    n = min(min(len(a[s]) for s in common), min(len(b[s]) for s in common))
    return np.stack([a[s][:n] for s in common]), np.stack([b[s][:n] for s in common])


def difference(a: dict[int, np.ndarray], b: dict[int, np.ndarray]) -> Difference | None:
    """A - B, paired by training seed and evaluation episode."""
    pair = paired(a, b)
    return None if pair is None else bootstrap_mean(pair[0] - pair[1])


def difference_of_drops(a: dict[int, np.ndarray], a0: dict[int, np.ndarray], b: dict[int, np.ndarray],
                        b0: dict[int, np.ndarray]) -> Difference | None:
    """(A - A0) - (B - B0): how much less success A loses to a perturbation than B (positive: A loses less)."""
    common = sorted(set(a) & set(a0) & set(b) & set(b0))
    if not common:
        return None
    n = min(len(x[s]) for x in (a, a0, b, b0) for s in common)
    cut = [np.stack([x[s][:n] for s in common]) for x in (a, a0, b, b0)]
    return bootstrap_mean((cut[0] - cut[1]) - (cut[2] - cut[3]))


def mean_of_differences(diffs: list[np.ndarray], n_boot: int = N_BOOTSTRAP, seed: int = BOOTSTRAP_SEED) -> Difference:
    """The mean over settings (tasks) of each setting's paired difference (seeds, episodes), with a 95% interval
    that resamples seeds then episodes within every setting (the settings are fixed: the study's chosen tasks)."""
    rng = np.random.default_rng(seed)
    totals = np.zeros(n_boot)
    for d in diffs:
        d = 100 * np.asarray(d, dtype=float)
        k, n = d.shape
        seeds = rng.integers(k, size=(n_boot, k))
        episodes = rng.integers(n, size=(n_boot, k, n))
        totals += d[seeds[:, :, None], episodes].mean(axis=(1, 2))
    means = totals / len(diffs)
    low, high = np.percentile(means, [2.5, 97.5])
    return Difference(float(np.mean([100 * np.mean(d) for d in diffs])), float(low), float(high),
                      min(d.shape[0] for d in diffs), min(d.shape[1] for d in diffs))
