"""pipelines/train.py as a user runs it: resume, bad input, non-finite losses."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from tests.pipeline_modules import pipeline
from vins_lerobot.training.in_memory import episode_offsets, train

ROOT = Path(__file__).resolve().parents[2]
TRAIN = [sys.executable, str(ROOT / "pipelines" / "train.py")]


def run(args, cwd):
    return subprocess.run(TRAIN + args, capture_output=True, text=True, cwd=cwd, timeout=600,
                          env={**os.environ, "HF_HUB_OFFLINE": "1"})


def test_episode_offsets_clamp_to_the_episode_and_mark_padding():
    episode = torch.tensor([0, 0, 0, 1, 1])
    rows, pad = episode_offsets(episode, [0, 1])
    assert rows.tolist() == [[0, 1], [1, 2], [2, 2], [3, 4], [4, 4]]
    assert pad[:, 1].tolist() == [False, False, True, False, True]


@pytest.mark.slow
def test_resume_continues_exactly_where_an_uninterrupted_run_goes(push_demos, train_config, tmp_path):
    straight = train(train_config("vins", push_demos.out, tmp_path / "straight", steps=20), progress=False)
    first = train(train_config("vins", push_demos.out, tmp_path / "resumed", steps=10), progress=False)
    assert first.steps == 10
    flags = ["--resume=true", f"--output_dir={tmp_path / 'resumed'}", "--steps=20", "--save_freq=10"]
    result = run(flags, tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    resumed = load_file(tmp_path / "resumed/checkpoints/last/pretrained_model/model.safetensors")
    expected = straight.policy.state_dict()
    assert all(torch.equal(resumed[k], expected[k]) for k in resumed)
    steps = json.loads((tmp_path / "resumed/checkpoints/last/training_state/training_step.json").read_text())
    assert steps["step"] == 20


@pytest.mark.slow
def test_missing_dataset_root_is_one_clear_error(tmp_path):
    result = run(["--policy.type=vins", f"--dataset.root={tmp_path / 'nope'}", f"--output_dir={tmp_path / 'o'}"],
                 tmp_path)
    assert result.returncode == 2
    assert "is not a LeRobot dataset" in result.stderr and "make_demos" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_existing_output_dir_is_refused(push_demos, tmp_path):
    (tmp_path / "o").mkdir()
    result = run(["--policy.type=bc", f"--dataset.root={push_demos.out}", f"--output_dir={tmp_path / 'o'}"], tmp_path)
    assert result.returncode == 2 and "already exists" in result.stderr


@pytest.mark.slow
def test_a_non_finite_loss_never_leaves_checkpoints_last_on_bad_weights(push_demos, tmp_path):
    # lr 1e10: the first update blows the weights up (finite, ~1e10) and the next loss is non-finite, so the
    # checkpoint saved after that update is not a good one and --resume must not start from it.
    out = tmp_path / "o"
    result = run(["--policy.type=vins", f"--dataset.root={push_demos.out}", f"--output_dir={out}", "--steps=200",
                  "--save_freq=1", "--batch_size=32", "--policy.hidden_dim=32", "--policy.value_lr=1e10",
                  "--policy.model_lr=1e10", "--eval_freq=0"], tmp_path)
    assert result.returncode == 1, result.stderr[-2000:]
    assert "non-finite loss at step 2" in result.stderr and "no good checkpoint was written" in result.stderr
    assert (out / "checkpoints/000001").is_dir() and not (out / "checkpoints/last").exists()
    resumed = run(["--resume=true", f"--output_dir={out}"], tmp_path)
    assert resumed.returncode != 0 and "no checkpoint" in resumed.stderr and "Traceback" not in resumed.stderr


def test_the_last_good_checkpoint_is_named_and_linked(push_demos, train_config, tmp_path):
    # A run that goes bad after good steps: the last checkpoint whose weights gave a finite loss is kept as last.
    from vins_lerobot.training.in_memory import TrainingError

    cfg = train_config("vins", push_demos.out, tmp_path / "o", steps=6)
    cfg.save_freq = 1
    calls = {"n": 0}
    import vins_lerobot.policies.vins.modeling_vins as modeling

    forward = modeling.VinsPolicy.forward

    def forward_that_fails_at_step_5(self, batch):
        calls["n"] += 1
        loss, logs = forward(self, batch)
        return (loss * float("nan"), logs) if calls["n"] == 5 else (loss, logs)

    modeling.VinsPolicy.forward = forward_that_fails_at_step_5
    try:
        with pytest.raises(TrainingError, match="the last good checkpoint is .*000003"):
            train(cfg, progress=False)
    finally:
        modeling.VinsPolicy.forward = forward
    assert (tmp_path / "o/checkpoints/last").resolve().name == "000003"


def test_a_resume_refuses_another_dataset_naming_both_and_takes_a_copy_of_its_own(push_demos, train_config, tmp_path):
    import shutil

    from vins_lerobot.checkpoints import CheckpointError
    from vins_lerobot.data.demos import DemoConfig, make_demos

    cli = pipeline("train")
    train(train_config("bc", push_demos.out, tmp_path / "run", steps=2), progress=False)
    other = make_demos(DemoConfig(task="push", n=2, seed=11, out=tmp_path / "other"), progress=False).out
    copy = shutil.copytree(push_demos.out, tmp_path / "copy")
    resume = ["--resume=true", f"--output_dir={tmp_path / 'run'}"]
    with pytest.raises(CheckpointError, match=f"trained on {push_demos.out}; --dataset.root={other} is another dataset"):
        cli.with_defaults([*resume, f"--dataset.root={other}"])
    for root in (push_demos.out, copy):  # its own, or a copy of it elsewhere
        assert any(a.startswith("--config_path=") for a in cli.with_defaults([*resume, f"--dataset.root={root}"]))
    # The run's dataset moved away: the checkpoint's record of its demonstrations decides.
    config = tmp_path / "run/checkpoints/last/pretrained_model/train_config.json"
    config.write_text(json.dumps({**json.loads(config.read_text()), "dataset": {"root": str(tmp_path / "gone")}}))
    cli.with_defaults([*resume, f"--dataset.root={copy}"])
    with pytest.raises(CheckpointError, match="is another dataset"):
        cli.with_defaults([*resume, f"--dataset.root={other}"])


def test_a_resume_names_a_missing_output_dir_and_another_policy_type(push_demos, train_config, tmp_path):

    from vins_lerobot.checkpoints import CheckpointError

    cli = pipeline("train")
    with pytest.raises(CheckpointError, match="^--resume=true continues the run in --output_dir: pass --output_dir="):
        cli.with_defaults(["--resume=true", f"--dataset.root={push_demos.out}"])
    train(train_config("vins", push_demos.out, tmp_path / "run", steps=2), progress=False)
    with pytest.raises(CheckpointError, match="^--policy.type=bc: the run being resumed trains vins"):
        cli.with_defaults(["--resume=true", f"--output_dir={tmp_path / 'run'}", "--policy.type=bc"])
    cli.with_defaults(["--resume=true", f"--output_dir={tmp_path / 'run'}", "--policy.type=vins"])


def test_a_run_interrupted_before_its_first_write_leaves_no_dead_end(push_demos, train_config, tmp_path):
    out = tmp_path / "run"
    (out / "checkpoints" / ".000000.partial").mkdir(parents=True)  # folders only: no checkpoint was written
    result = train(train_config("bc", push_demos.out, out, steps=2), progress=False)
    assert (result.output_dir / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
    with pytest.raises(Exception, match="holds an earlier run's checkpoints; pass --resume=true"):
        train(train_config("bc", push_demos.out, out, steps=2), progress=False)  # a real checkpoint is kept
