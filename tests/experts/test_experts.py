"""The scripted experts succeed on fresh seeds (the 1,000-seed rates are in docs/data.md)."""

import numpy as np
import pytest

from vins_lerobot.data.rollout import rollout
from vins_lerobot.envs.fetch import get_task, make_env
from vins_lerobot.experts import make_expert
from vins_lerobot.seeds import reset_seeds


@pytest.mark.slow
@pytest.mark.parametrize("task", ["reach", "push", "pick"])
def test_expert_succeeds_on_fresh_seeds(task):
    env, expert = make_env(task), make_expert(task)
    seeds = reset_seeds(777)
    episodes = [rollout(env, get_task(task), expert, next(seeds)) for _ in range(30)]
    assert sum(e.success for e in episodes) >= 29
    assert all(e.length == 50 for e in episodes)


def test_expert_is_a_function_of_the_observation():
    """Stateless: the same observation gets the same action, whatever came before."""
    env, expert = make_env("push"), make_expert("push")
    obs, _ = env.reset(seed=5)
    first = expert(obs)
    for _ in range(10):
        expert(env.step(env.action_space.sample())[0])
    np.testing.assert_array_equal(expert(obs), first)
