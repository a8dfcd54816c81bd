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


def test_the_agent_s_own_transitions_get_m_s_error_and_v_s_gap_and_a_bad_buffer_is_refused(trained_checkpoints,
                                                                                           push_demos, tmp_path):
    import torch

    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.eval.diagnose import value_gap
    from vins_lerobot.rl.buffer import ReplayBuffer
    from vins_lerobot.rl.vins_rl import demo_transitions

    demos = push_demos.out
    policy, pre, _ = load_policy(trained_checkpoints["vins"])
    t = demo_transitions(policy, pre, demos)
    buffer = ReplayBuffer(len(t["s"]), t["s"].shape[1], t["g"].shape[1], t["a"].shape[1])
    buffer.add(**t)
    buffer.save(tmp_path / "replay_buffer.safetensors")
    report = diagnose(trained_checkpoints["vins"], demos, transitions=tmp_path / "replay_buffer.safetensors",
                      transitions_last=30)
    agent = report["agent_transitions"]
    with torch.no_grad():
        expected = value_gap(policy, policy.model(t["s"][-30:], t["a"][-30:]), t["s_next"][-30:], t["g"][-30:])
    assert agent["frames"] == 30 and agent["value_gap"] == pytest.approx(expected)
    assert set(agent["model_one_step_error"]) == set(report["model_one_step_error"])
    assert diagnose(trained_checkpoints["vins"], demos)["agent_transitions"] is None
    other = ReplayBuffer(4, 3, 0, 1)
    other.add(s=torch.zeros(4, 3), s_next=torch.zeros(4, 3), g=torch.zeros(4, 0), a=torch.zeros(4, 1), r=torch.zeros(4),
              terminal=torch.zeros(4, dtype=torch.bool))
    other.save(tmp_path / "other.safetensors")
    (tmp_path / "pickle.safetensors").write_bytes(b"\x80\x04\x95 not a safetensors file")
    for path, message in ((tmp_path / "other.safetensors", "is not a replay buffer of this policy's states"),
                          (tmp_path / "pickle.safetensors", "cannot be read as a replay buffer"),
                          (tmp_path / "nope.safetensors", "is not a file")):
        with pytest.raises(ValueError, match=message):
            diagnose(trained_checkpoints["vins"], demos, transitions=path)
    cli = subprocess.run([sys.executable, str(ROOT / "pipelines/diagnose.py"), f"--policy.path={trained_checkpoints['vins']}",
                          f"--dataset.root={demos}", f"--transitions={tmp_path / 'other.safetensors'}"],
                         capture_output=True, text=True, timeout=300)
    assert cli.returncode == 2 and len(cli.stderr.strip().splitlines()) == 1, cli.stderr
    assert "is not a replay buffer of this policy's states" in cli.stderr
