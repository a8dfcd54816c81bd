"""The RLPD-style peer on LeRobot's SAC: half-and-half minibatches, LeRobot's learner's update step, a real run on
Push that checkpoints and resumes to the same weights, and bad input refused before any work."""

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from vins_lerobot.rl.buffer import ReplayBuffer
from vins_lerobot.rl.rlpd import (
    RLError,
    RLPDConfig,
    demo_transitions,
    make_optimizers,
    minibatch,
    sac_policy,
    train_rlpd,
    update_step,
    validate,
)

TINY = dict(eval_episodes=2, learning_starts=50, batch_size=32, num_critics=4)


def buffers(push_demos, cfg):
    policy, pre, _ = sac_policy(cfg, push_demos.out)
    demos = demo_transitions(policy, pre, push_demos.out)
    offline = ReplayBuffer(len(demos["s"]), demos["s"].shape[1], 0, demos["a"].shape[1])
    offline.add(**demos)
    online = ReplayBuffer(64, demos["s"].shape[1], 0, demos["a"].shape[1])
    online.add(s=torch.randn(64, demos["s"].shape[1]), s_next=torch.randn(64, demos["s"].shape[1]),
               g=torch.zeros(64, 0), a=torch.rand(64, 4) * 2 - 1, r=torch.full((64,), 7.0),
               terminal=torch.zeros(64, dtype=torch.bool))
    return policy, online, offline, demos


def test_a_minibatch_is_half_demonstrations_half_the_agent_s_own(push_demos, tmp_path):
    cfg = RLPDConfig(push_demos.out, tmp_path / "o", **TINY)
    policy, online, offline, demos = buffers(push_demos, cfg)
    # 6 episodes of 50 frames: 49 transitions each have a next frame; r is -1 until success, then 0
    assert len(demos["s"]) == 6 * 49 and set(demos["r"].tolist()) <= {-1.0, 0.0} and not demos["terminal"].any()
    batch = minibatch(policy, online, offline, 32)
    assert (batch["reward"] == 7.0).sum() == 16 and (batch["reward"] <= 0).sum() == 16
    assert batch["state"]["observation.state"].shape == (32, 25)
    assert batch["next_state"]["observation.environment_state"].shape == (32, 3)


def test_an_update_step_is_lerobot_s_learner_step(push_demos, tmp_path):
    cfg = RLPDConfig(push_demos.out, tmp_path / "o", utd_ratio=3, **TINY)
    policy, online, offline, _ = buffers(push_demos, cfg)
    optimizers = make_optimizers(policy)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    logs = update_step(policy, optimizers, online, offline, cfg.batch_size)
    steps = {name: next(iter(o.state.values()))["step"].item() for name, o in optimizers.items()}
    assert steps == {"critic": 3, "actor": 1, "temperature": 1}  # utd_ratio critic updates, one actor update
    after = policy.state_dict()
    assert not torch.equal(before["log_alpha"], after["log_alpha"]) and set(logs) == {"critic_loss", "actor_loss",
                                                                                     "temperature"}
    target = [k for k in after if k.startswith("critic_target.")]
    assert target and all(not torch.equal(before[k], after[k]) for k in target if k.endswith("weight"))
    assert len(policy.critic_ensemble.critics) == 4 and policy.config.num_subsample_critics == 2


@pytest.mark.slow
def test_a_run_checkpoints_and_a_resumed_run_ends_with_the_same_weights(push_demos, tmp_path):
    straight = train_rlpd(RLPDConfig(push_demos.out, tmp_path / "a", env_steps=200, eval_freq=100, **TINY),
                          log=lambda *_: None)
    assert [r["env_steps"] for r in straight["curve"]] == [0, 100, 200]
    assert straight["updates_this_run"] == straight["curve"][-1]["updates"] == 76  # from step 50, every 2 env steps
    train_rlpd(RLPDConfig(push_demos.out, tmp_path / "b", env_steps=100, eval_freq=100, **TINY), log=lambda *_: None)
    resumed = train_rlpd(RLPDConfig(push_demos.out, tmp_path / "b", env_steps=200, eval_freq=100, **TINY),
                         log=lambda *_: None)
    assert resumed["env_steps_this_run"] == 100 and resumed["curve"] == straight["curve"]
    a, b = (load_file(str(tmp_path / d / "checkpoints/last/pretrained_model/model.safetensors")) for d in "ab")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(RLError, match=r"other options \(--utd_ratio 1 -> 2\)"):
        train_rlpd(RLPDConfig(push_demos.out, tmp_path / "b", env_steps=300, eval_freq=100, utd_ratio=2, **TINY))


@pytest.mark.parametrize("change, words", [
    ({"num_subsample_critics": 5}, "must be at most --num_critics"),
    ({"batch_size": 33}, "--batch_size must be even"),
    ({"eval_freq": 75}, "--eval_freq must be a multiple of n_envs x 50"),
    ({"env_steps": 150, "eval_freq": 100}, "--env_steps must be a multiple of --eval_freq"),
    ({"discount": 1.0}, r"--discount must be in \[0, 1\)"),
    ({"utd_ratio": 0}, "--utd_ratio must be positive"),
    ({"task": "pick"}, "are of FetchPush-v4, not FetchPickAndPlace-v4"),
])
def test_bad_input_is_refused_before_any_work(push_demos, tmp_path, change, words):
    with pytest.raises(RLError, match=words):
        validate(RLPDConfig(push_demos.out, tmp_path / "o", **{**TINY, **change}))
    assert not (tmp_path / "o").exists()


def test_a_missing_dataset_is_refused(tmp_path):
    with pytest.raises(RLError, match="LeRobot dataset"):
        validate(RLPDConfig(Path(tmp_path / "nope"), tmp_path / "o"))


@pytest.mark.slow
def test_the_cli_trains_checkpoints_and_reports_its_rates(push_demos, tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "run"
    args = [sys.executable, str(root / "pipelines/train_rlpd.py"), f"--dataset.root={push_demos.out}", "--output_dir",
            str(out), "--env_steps", "100", "--eval_freq", "100", "--eval.n_episodes", "2", "--learning_starts", "50",
            "--batch_size", "32", "--num_critics", "4"]
    run = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "update steps/s" in run.stdout and (out / "checkpoints/last/pretrained_model/model.safetensors").is_file()
    again = subprocess.run(args[:-2] + ["--num_critics", "2"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 2 and "other options (--num_critics 4 -> 2)" in again.stderr.strip().splitlines()[-1]
