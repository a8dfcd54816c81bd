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


@pytest.mark.slow
def test_a_killed_baseline_resumes_from_its_last_evaluation(push_demos, tmp_path, monkeypatch):
    import json

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    run_dir = tmp_path / "run"
    cfg = BaselineConfig("sac_her_demos", env_steps=100, eval_freq=100, eval_episodes=2, bc_steps=20, learning_starts=50)
    first = run_baseline(cfg, get_task("push"), push_demos.out, [101, 102], run_dir)
    saved = json.loads((run_dir / "checkpoint/curve.json").read_text())
    assert saved == first["curve"] and [c["env_steps"] for c in saved] == [0, 100]
    # Run on to 200 env steps (as after a kill at 100): it goes on from the checkpoint, not from the start (a
    # restart would evaluate step 100 again and lose this mark).
    (run_dir / "checkpoint/curve.json").write_text(json.dumps([*saved[:1], {**saved[1], "mark": True}]))
    more = run_baseline(BaselineConfig(**{**cfg.__dict__, "env_steps": 200}), get_task("push"), push_demos.out,
                        [101, 102], run_dir)
    assert more["curve"][1].get("mark") and [c["env_steps"] for c in more["curve"]] == [0, 100, 200]
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, variables = load_from_zip_file(run_dir / "checkpoint/model.zip", device="cpu")
    assert data["num_timesteps"] == 200 and "log_ent_coef" in variables and not list(tmp_path.glob("SB3-*"))
