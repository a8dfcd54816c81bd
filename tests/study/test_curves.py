"""The learning-curve study: jobs through the CLI, and the table written from raw results."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.study.markdown_rows import has_row
from vins_lerobot.study.curves import write_curves

ROOT = Path(__file__).resolve().parents[2]


def fake_result(root: Path, method: str, seed: int, successes: list[float], bias: float | None = None) -> None:
    rows = [{"step": 5000.0 * (i + 1), "success_rate": s, "final_success_rate": s / 2,
             **({"value_bias": bias} if bias is not None else {})} for i, s in enumerate(successes)]
    job = {"task": "push", "n_demos": 100, "regime": "noisy", "method": method, "seed": seed, "steps": 5000 * len(rows),
           "eval_freq": 5000, "episodes": 100}
    path = root / "raw" / "push_100_noisy" / method / f"seed{seed}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"job": job, "config": {}, "curve": rows}))


def test_the_curves_table_averages_seeds_and_checks_flatness_from_the_rule_s_length(tmp_path):
    successes = [0.5, 0.6, 0.7, 0.7, 0.8, 0.7, 0.7, 0.7, 0.7, 0.7]  # 5k ... 50k
    fake_result(tmp_path, "bc", 0, successes)
    fake_result(tmp_path, "bc", 1, [s - 0.1 for s in successes])
    fake_result(tmp_path, "vins", 0, [0.9] * 10, bias=-2.0)
    md, png = write_curves(tmp_path, tmp_path / "out", "# header")
    text = md.read_text()
    # bc: mean over seeds 0.45 / 0.55 / 0.65 / 0.65 at 5k / 10k / 20k / 50k; from 20k on (0.65 + 0.75 + 6 x 0.65) / 8
    assert has_row(text, "Push 100, noisy", "bc", "45", "55", "65", "65", "66", "")
    assert has_row(text, "Push 100, noisy", "vins", "90", "90", "90", "90", "90", "2.0")
    assert "bc (2 seeds)" in text and "vins (1 seed)" in text and "V - return -2" in text
    assert png.stat().st_size > 0


@pytest.mark.slow
def test_curves_run_end_to_end_and_refuse_an_unknown_method(tmp_path):
    cli = [sys.executable, str(ROOT / "pipelines/reproduce.py"), "curves", "--out", str(tmp_path)]
    bad = subprocess.run(cli + ["--curve_methods", "dqn"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "unknown --curve_methods ['dqn']" in bad.stderr
    assert not (tmp_path / "curves").exists()
    ok = subprocess.run(cli + ["--datasets", "push:2", "--regimes", "clean", "--curve_methods", "vins", "--seeds", "1",
                               "--steps", "20", "--eval_freq", "10", "--eval_episodes", "2", "--workers", "1"],
                        capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stderr[-2000:]
    result = json.loads((tmp_path / "curves/raw/push_2_clean/vins/seed0.json").read_text())
    assert [r["step"] for r in result["curve"]] == [10.0, 20.0] and "value_bias" in result["curve"][0]
    assert result["resolved_config"]["clip_targets"] is True
    assert "## Push 2, clean" in (tmp_path / "curves/learning_curves.md").read_text()


@pytest.mark.slow
def test_a_diffusion_curve_trains_the_peers_configuration_at_its_own_batch(tmp_path):
    from vins_lerobot.study.curves import plan_curves, run_curve_job
    from vins_lerobot.study.jobs import make_study_datasets

    make_study_datasets(tmp_path, [("push", 2)], ["clean"])
    jobs = plan_curves(tmp_path, ["diffusion", "vins"], 1, [("push", 2)], ["clean"], steps=2, eval_freq=2, episodes=1)
    assert [(j.method, j.batch_size) for j in jobs] == [("diffusion", 64), ("vins", 256)]
    result = run_curve_job(jobs[0])
    assert [r["step"] for r in result["curve"]] == [2.0]
    checkpoint = jobs[0].run_dir / "checkpoints/last/pretrained_model"
    trained = json.loads((checkpoint / "train_config.json").read_text())
    config = json.loads((checkpoint / "config.json").read_text())
    assert trained["batch_size"] == 64 and config["type"] == "diffusion"
    assert config["down_dims"] == [64, 128] and config["num_inference_steps"] == 10
    assert config["normalization_mapping"]["ENV"] == "MIN_MAX"
