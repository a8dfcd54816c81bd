"""The stable-baselines3 baselines run on our tasks and evaluation, with and without the demonstrations."""

import tempfile

import numpy as np
import pytest

from vins_lerobot.envs.fetch import get_task
from vins_lerobot.rl.baselines import BaselineConfig, bc_pretrain, make_agent, preload_demos, run_baseline


def test_demos_preload_as_whole_her_episodes_and_bc_fits_them(push_demos):
    task = get_task("push")
    model = make_agent(task, BaselineConfig("sac_her_demos", env_steps=100))
    assert preload_demos(model, push_demos.out, task) == 6 * 49  # each episode's last frame has no successor
    assert model.replay_buffer.size() == 6 * 49
    first = bc_pretrain(model, push_demos.out, steps=1)
    assert bc_pretrain(model, push_demos.out, steps=300) < 0.5 * first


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
def test_reproduce_rl_runs_every_method_and_writes_the_table_and_curves(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    args = [sys.executable, str(root / "pipelines/reproduce.py"), "--rl", "--out", str(tmp_path), "--seeds", "1", "--rl-demos", "3",
            "--rl-env-steps", "100", "--rl-eval-freq", "100", "--rl-eval-episodes", "2", "--workers", "1",
            "--rl-set", "n_collect=100", "--rl-set", "n_inner=5", "--rl-set", "n_envs=2", "--rl-set", "bc_steps=5",
            "--rl-set", "learning_starts=50", "--rl-set", "offline_steps=20", "--rl-set", "batch_size=32"]
    result = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "8 RL jobs, 0 already done" in result.stdout
    table = (tmp_path / "rl_table.md").read_text()
    for method in ("VINS+RL", "VINS+RL + BC self-imitation", "SAC + HER", "SAC + HER + demos + BC"):
        assert f"| {method} | 1 |" in table
    assert (tmp_path / "rl_curves.png").is_file()
    import json

    si = json.loads((tmp_path / "rl/raw/push/vins_rl_si/seed0.json").read_text())["options"]
    assert si["bc_on_successes"] is True and {**si, "bc_on_successes": False} != si
    again = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0 and "8 RL jobs, 8 already done" in again.stdout
    # A VINS+RL result of another variant is refused, not mixed into the table, and nothing is touched.
    path = tmp_path / "rl/raw/push/vins_rl/seed0.json"
    r = json.loads(path.read_text())
    path.write_text(json.dumps({**r, "options": {**r["options"], "ns_mu": 0.0}}))
    before = table
    mixed = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert mixed.returncode == 2, mixed.stderr[-2000:]
    assert "holds VINS+RL results made with other options" in mixed.stderr.strip().splitlines()[-1]
    assert (tmp_path / "rl_table.md").read_text() == before


def test_the_plan_goes_seed_by_seed_slow_baselines_first_with_their_own_seed_count(tmp_path):
    from vins_lerobot.study.rl import plan_rl

    jobs = plan_rl(tmp_path, seeds=3, env_steps=100, eval_freq=100, eval_episodes=2, baseline_seeds=2)
    seed_method = [(j.seed, j.method) for j in jobs]
    vins = ("vins_rl",) * 2 + ("vins_rl_si",) * 2
    each_seed = [("sac_her",) * 2 + ("sac_her_demos",) * 2 + vins] * 2 + [vins]
    assert seed_method == [(s, m) for s, methods in enumerate(each_seed) for m in methods]
    assert {(j.task, j.method, j.seed) for j in jobs} == (
        {(t, m, s) for t in ("push", "pick") for m in ("sac_her", "sac_her_demos") for s in range(2)}
        | {(t, m, s) for t in ("push", "pick") for m in ("vins_rl", "vins_rl_si") for s in range(3)})
    only = plan_rl(tmp_path, seeds=2, env_steps=100, eval_freq=100, eval_episodes=2, methods=["vins_rl"])
    assert len(only) == 4 and {j.method for j in only} == {"vins_rl"}


def test_reproduce_rl_rejects_an_unknown_method_before_any_work(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    result = subprocess.run([sys.executable, str(root / "pipelines/reproduce.py"), "--rl", "--out", str(tmp_path / "o"),
                             "--rl-methods", "ppo"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 2 and "unknown --rl-methods ['ppo']" in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "o").exists()
