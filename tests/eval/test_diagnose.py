"""Diagnostics on held-out expert transitions."""

import subprocess
import sys
from pathlib import Path

import pytest

from vins_lerobot.eval.diagnose import diagnose, dim_groups

ROOT = Path(__file__).resolve().parents[2]


def test_dim_groups():
    assert dim_groups(["grip_pos_x", "grip_pos_y", "gripper_state_r"]) == {"grip_pos": [0, 1], "gripper_state": [2]}


@pytest.mark.slow
def test_diagnose_reports_every_number(trained_checkpoints, tmp_path):
    from vins_lerobot.data.demos import DemoConfig, make_demos

    held_out = make_demos(DemoConfig(task="push", n=2, seed=999, out=tmp_path / "held_out"), progress=False).out
    report = diagnose(trained_checkpoints["vins"], held_out)
    assert report["frames"] == 100
    assert 0.0 <= report["ranking_accuracy"] <= 1.0
    assert set(report["model_one_step_error"]) >= {"grip_pos", "object_pos", "object_velp"}
    assert report["value_on_perturbed_vs_ns_target"]["mean_lambda_distance"] > 0
    with pytest.raises(ValueError, match="need a vins policy"):
        diagnose(trained_checkpoints["bc"], held_out)
    cli = subprocess.run([sys.executable, str(ROOT / "pipelines/diagnose.py"), f"--policy.path={trained_checkpoints['vins']}",
                          f"--dataset.root={held_out}"], capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr[-2000:]
    assert "ranking accuracy" in cli.stdout and "V's range" in cli.stdout and "every return lies in [-50, 0]" in cli.stdout
    assert report["value_vs_mc_return"]["v_min"] == -50.0
    bad = subprocess.run([sys.executable, str(ROOT / "pipelines/diagnose.py"), f"--policy.path={trained_checkpoints['vins']}",
                          f"--dataset.root={tmp_path / 'nope'}"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "not a LeRobot dataset" in bad.stderr


def test_the_ranking_accuracy_is_how_often_v_through_m_puts_the_given_action_above_bcs(push_demos, train_config,
                                                                                       tmp_path):
    # Known answers through a real (briefly trained) policy: the search's own choice is ranked at least as high as
    # a0 (candidate 0 of its argmax) and strictly higher wherever it moved; a0 against itself never is.
    import torch

    from vins_lerobot.training.in_memory import train

    policy = train(train_config("vins", push_demos.out, tmp_path / "run", steps=2, search="on"), progress=False).policy
    demos = policy.demos
    s, g = demos.state[:200], demos.goal[:200]
    a0 = policy.bc(s, g)
    chosen = policy.search_actions(s, g, torch.Generator().manual_seed(0))
    moved = (chosen != a0).any(dim=-1).float().mean().item()
    assert 0 < moved and policy.expert_ranking(s, g, chosen, a0) == pytest.approx(moved)
    assert policy.expert_ranking(s, g, a0) == 0.0
    assert policy.expert_ranking(s, g, chosen) == pytest.approx(moved)  # a0 defaults to pi_BC(s)
