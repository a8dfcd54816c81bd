"""The stable-baselines3 baselines run on our tasks and evaluation, with and without the demonstrations."""

import tempfile

import numpy as np
import pytest

from vins_lerobot.envs.fetch import get_task
from vins_lerobot.rl.baselines import BaselineConfig, bc_pretrain, make_agent, preload_demos, run_baseline


@pytest.mark.slow
def test_demos_preload_as_whole_her_episodes_and_bc_fits_them(push_demos):
    task = get_task("push")
    model = make_agent(task, BaselineConfig("sac_her_demos", env_steps=100))
    assert preload_demos(model, push_demos.out, task) == 6 * 49  # each episode's last frame has no successor
    assert model.replay_buffer.size() == 6 * 49
    first = bc_pretrain(model, push_demos.out, steps=1)
    assert bc_pretrain(model, push_demos.out, steps=300) < 0.5 * first


@pytest.mark.slow
def test_both_baselines_learn_and_are_evaluated_on_the_given_seeds(push_demos, tmp_path, monkeypatch):
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where SB3's default logger would make folders
    for kind in ("sac_her", "sac_her_demos"):
        cfg = BaselineConfig(kind, env_steps=200, eval_freq=100, eval_episodes=2, bc_steps=20, learning_starts=50)
        result = run_baseline(cfg, get_task("push"), push_demos.out, [101, 102])
        assert [c["env_steps"] for c in result["curve"]] == [0, 100, 200]
        assert all(0.0 <= c["success_rate"] <= 1.0 and np.isfinite(c["mean_return"]) for c in result["curve"])
    assert not list(tmp_path.glob("SB3-*"))  # learn() left no log folders behind
