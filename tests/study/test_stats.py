"""Paired differences: hand-computed means, intervals that shrink with data and contain the truth, verdicts."""

import numpy as np
import pytest

from vins_lerobot.study.stats import Difference, bootstrap_mean, difference, difference_of_drops, paired


def test_difference_is_the_mean_over_seeds_of_the_paired_episode_differences():
    a = {0: np.array([1, 1, 0, 0.]), 1: np.array([1, 0, 0, 0.])}
    b = {0: np.array([0, 0, 0, 0.]), 1: np.array([1, 0, 0, 0.])}
    d = difference(a, b)
    assert d.mean == pytest.approx(25.0)  # seed 0: +50 points, seed 1: 0
    assert d.low <= 25.0 <= d.high and d.n_seeds == 2 and d.n_episodes == 4


def test_wins_and_losses_that_cancel_give_zero_inside_an_interval_and_no_detectable_difference():
    a = {k: (np.arange(50) % 3 == 0).astype(float) for k in range(3)}
    b = {k: v.copy() for k, v in a.items()}
    for v in b.values():  # each seed: one episode won and one lost against a
        v[0], v[1] = 1 - v[0], 1 - v[1]
    d = difference(a, b)
    assert d.mean == pytest.approx(0.0) and d.low < 0 < d.high and d.verdict == "no detectable difference"
    level = difference(a, {k: v.copy() for k, v in a.items()})  # the same outcomes: no spread to resample
    assert (level.mean, level.low, level.high) == (0.0, 0.0, 0.0)


def test_verdicts_follow_the_interval_and_need_two_seeds():
    assert Difference(5.0, 1.0, 9.0, 1, 500).verdict == "no verdict: 1 training seed"
    assert Difference(5.0, 1.0, 9.0, 5, 500).verdict == "better"
    assert Difference(-5.0, -9.0, -1.0, 5, 500).verdict == "worse"
    assert Difference(1.0, -2.0, 4.0, 5, 500).verdict == "no detectable difference"


def test_the_interval_covers_the_true_gap_and_narrows_with_more_episodes():
    rng = np.random.default_rng(3)
    widths = []
    for n in (100, 1600):
        a = {k: (rng.random(n) < 0.7).astype(float) for k in range(5)}
        b = {k: (rng.random(n) < 0.6).astype(float) for k in range(5)}
        d = difference(a, b)
        assert d.low < 10.0 < d.high
        widths.append(d.high - d.low)
    assert widths[1] < widths[0] / 2


def test_spread_between_training_seeds_widens_the_interval():
    rng = np.random.default_rng(4)
    steady = {k: (rng.random(500) < 0.6).astype(float) for k in range(5)}
    base = {k: (rng.random(500) < 0.5).astype(float) for k in range(5)}
    erratic = {k: (rng.random(500) < p).astype(float) for k, p in enumerate([0.2, 0.9, 0.3, 0.95, 0.65])}
    assert (difference(erratic, base).high - difference(erratic, base).low
            > 2 * (difference(steady, base).high - difference(steady, base).low))


def test_pairs_are_cut_to_the_shared_seeds_and_episodes():
    a = {0: np.ones(10), 1: np.ones(10), 2: np.ones(10)}
    b = {1: np.zeros(4), 2: np.zeros(6)}
    x, y = paired(a, b)
    assert x.shape == y.shape == (2, 4)
    assert paired(a, {7: np.zeros(3)}) is None


def test_difference_of_drops_counts_what_each_method_loses():
    # A loses 1 episode in 4 to the perturbation, B loses 3 in 4: A loses 50 points less.
    a0, a = {0: np.ones(4), 1: np.ones(4)}, {0: np.array([1, 1, 1, 0.]), 1: np.array([0, 1, 1, 1.])}
    b0, b = {0: np.ones(4), 1: np.ones(4)}, {0: np.array([1, 0, 0, 0.]), 1: np.array([0, 0, 0, 1.])}
    assert difference_of_drops(a, a0, b, b0).mean == pytest.approx(50.0)


def test_the_bootstrap_interval_covers_a_known_mean_at_its_nominal_rate_and_is_seeded():
    # The study's shape: 5 training seeds x 100 episodes, success ~ 60% with a small spread between seeds.
    rng, hits, replications = np.random.default_rng(0), 0, 300
    for r in range(replications):
        p = np.clip(0.6 + 0.05 * rng.standard_normal(5), 0, 1)
        d = rng.random((5, 100)) < p[:, None]
        interval = bootstrap_mean(d, n_boot=1000, seed=r)
        hits += interval.low <= 60.0 <= interval.high
    assert 0.93 <= hits / replications <= 0.995  # 95% nominal; ~0.96 measured, +-3 binomial sds around it
    np.random.seed(1)  # the interval is the seed's alone, whatever the global RNG holds
    first = bootstrap_mean(d)
    np.random.seed(2)
    assert bootstrap_mean(d.copy()) == first != bootstrap_mean(d, seed=1)
