"""The peers: stock LeRobot Diffusion Policy on our datasets (lerobot-train, our evaluator, lerobot-eval), and
`reproduce.py --peers`, which trains it and IQL (torchrl) by the study's stopping rule beside the study's BC and
VINS jobs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.study.markdown_rows import has_cell, has_row
from vins_lerobot.study.settings import DIFFUSION_FIELDS

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}


def diffusion_flags() -> list[str]:
    """The study's CPU-sized Diffusion configuration as lerobot-train flags."""
    flags = []
    for key, value in DIFFUSION_FIELDS.items():
        value = json.dumps(list(value) if isinstance(value, tuple) else value)
        flags.append(f"--policy.{key}={value.strip(chr(34)) if value.startswith(chr(34)) else value}")
    return flags


@pytest.mark.slow
def test_stock_lerobot_train_diffusion_on_our_dataset_then_both_evaluators(push_demos, tmp_path):
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate

    out = tmp_path / "diffusion"
    train = subprocess.run(
        [str(Path(sys.executable).with_name("lerobot-train")), "--policy.type=diffusion",
         f"--dataset.repo_id=local/{push_demos.out.name}", f"--dataset.root={push_demos.out}", f"--output_dir={out}",
         "--steps=2", "--batch_size=8", "--save_freq=2", "--num_workers=0", "--eval_freq=0", "--wandb.enable=false",
         *diffusion_flags()], capture_output=True, text=True, cwd=tmp_path, timeout=600, env=ENV)
    assert train.returncode == 0, train.stderr[-3000:]
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    config = json.loads((checkpoint / "config.json").read_text())
    # The goal reaches the policy as its environment state, normalised like the robot's state.
    assert config["input_features"]["observation.environment_state"]["type"] == "ENV"
    assert config["normalization_mapping"]["ENV"] == "MIN_MAX" and config["down_dims"] == [64, 128]
    summary = evaluate(EvalRequest(checkpoint, n_episodes=3, workers=1), progress=False)
    assert summary["n_episodes"] == 3 and 0.0 <= summary["success_rate"] <= 1.0
    stock = subprocess.run(
        [str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={checkpoint}", "--env.type=fetch",
         "--env.task=FetchPush-v4", "--eval.n_episodes=2", "--eval.batch_size=2", f"--output_dir={tmp_path / 'le'}"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path, env=ENV)
    assert stock.returncode == 0, stock.stderr[-3000:]
    assert json.loads((tmp_path / "le/eval_info.json").read_text())["overall"]["n_episodes"] == 2


PEERS_ARGS = ["peers", "--quick", "--datasets", "push:3", "--regimes", "clean", "--seeds", "2", "--trials", "3",
              "--oracle_trials", "1", "--k_oracle", "2", "--steps", "10", "--eval_freq", "5", "--eval_episodes", "2",
              "--perturb_demos", "3", "--perturb_trials", "2", "--workers", "2"]


@pytest.mark.slow
def test_reproduce_peers_trains_by_the_stopping_rule_and_writes_the_paired_table(tmp_path):
    args = [sys.executable, str(ROOT / "pipelines/reproduce.py"), "--out", str(tmp_path), *PEERS_ARGS]
    first = subprocess.run(args, capture_output=True, text=True, timeout=1200, env=ENV)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "8 jobs (the peers' and the BC and VINS ones they are compared with), 0 already done" in first.stdout
    result = json.loads((tmp_path / "raw/push_3_clean/diffusion/seed0.json").read_text())
    assert result["job"]["part"] == "peers" and result["best_step"] in (5, 10)
    assert "checkpoints/best" in result["methods"]["Diffusion Policy"]["policy_path"]
    assert len(result["methods"]["Diffusion Policy"]["episodes"]["success"]) == 3
    assert {(s["perturbation"]["kind"], s["perturbation"]["magnitude"])
            for s in result["perturbed"]["Diffusion Policy"]} == {("gripper", 0.05), ("gripper", 0.1),
                                                                  ("gripper", 0.2), ("object", 0.03),
                                                                  ("object", 0.06), ("object", 0.12)}
    peers = (tmp_path / "peers.md").read_text()
    assert has_row(peers, "Push 3, clean", "Diffusion Policy", "2 x 3", "goal reached at any step")
    assert "goal held at the last step" in peers and "VINS - peer [95% CI]" in peers
    assert has_cell(peers, "better", "worse", "no detectable difference")
    assert has_row(peers, "Push 3, clean", "object 0.06 m", "Diffusion Policy")
    iql = json.loads((tmp_path / "raw/push_3_clean/iql/seed1.json").read_text())
    assert len(iql["methods"]["IQL (torchrl)"]["episodes"]["success"]) == 3 and len(iql["perturbed"]["IQL (torchrl)"]) == 6
    assert has_row(peers, "Push 3, clean", "IQL (torchrl)", "2 x 3", "goal held at the last step")
    assert (tmp_path / "peers.png").is_file()
    again = subprocess.run(args, capture_output=True, text=True, timeout=600, env=ENV)
    assert again.returncode == 0 and "8 jobs (the peers' and the BC and VINS ones they are compared with), 8 already" \
        " done" in again.stdout
    # The table alone, from the finished jobs, when one is missing: nothing is trained.
    (tmp_path / "raw/push_3_clean/diffusion/seed1.json").unlink()
    table_only = subprocess.run(args + ["--tables_only"], capture_output=True, text=True, timeout=600, env=ENV)
    assert table_only.returncode == 0 and "7 already done" in table_only.stdout
    assert not (tmp_path / "raw/push_3_clean/diffusion/seed1.json").exists()
    assert has_row((tmp_path / "peers.md").read_text(), "Push 3, clean", "Diffusion Policy", "1 x 3")


@pytest.mark.slow
def test_peers_with_a_peer_that_is_not_installed_exit_2_naming_it_and_the_install(tmp_path):
    # The CLI itself, with the diffusion peer's package pointed at one that no environment has.
    out = tmp_path / "out"
    code = ("import runpy, sys; import vins_lerobot.study.settings as o;"
            " o.PEER_PACKAGES['diffusion'] = ('no_such_package_xyz', 'pip install no-such-package-xyz');"
            f" sys.argv = ['reproduce.py', 'peers', '--out', {str(out)!r}];"
            f" runpy.run_path({str(ROOT / 'pipelines/reproduce.py')!r}, run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=ENV)
    assert proc.returncode == 2
    assert ("the diffusion peer needs the package 'no_such_package_xyz', which is not installed: pip install"
            " no-such-package-xyz") in proc.stderr.strip().splitlines()[-1]
    assert not out.exists()
