"""Learning curves during training, and a value function that stays in the range of returns."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from vins_lerobot.eval.learning_curve import dataset_validation
from vins_lerobot.policies.transitions import DatasetTransitions
from vins_lerobot.policies.vins.value_report import ValueReport, value_report
from vins_lerobot.training.in_memory import best_curve_step, train

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def noisy_push(tmp_path_factory):
    """Noisy demonstrations (sigma 0.2 on the executed actions): the regime where the paper's V drifted."""
    from vins_lerobot.data.demos import DemoConfig, make_demos

    root = tmp_path_factory.mktemp("noisy") / "fetch_push_10_noisy"
    return make_demos(DemoConfig(task="push", n=10, seed=5, noise=0.2, out=root), progress=False).out


def value_on_demonstrations(result, root):
    c = result.policy.config
    demos = DatasetTransitions(root, c.state_keys, c.goal_key, result.preprocessor, c.gamma, c.reward)
    return value_report(result.policy, demos.state, demos.goal, demos.mc_return)


@pytest.mark.slow
def test_the_default_value_function_stays_in_the_range_of_returns_where_the_paper_s_drifts(noisy_push, train_config,
                                                                                            tmp_path):
    # 3,000 steps on 10 noisy episodes is long enough for the paper's target-network anchor to sink below -50.
    paper = train(train_config("vins", noisy_push, tmp_path / "paper", steps=3000, ns_anchor="target",
                               clip_targets=False, mc_value_weight=0.0), progress=False)
    drifted = value_on_demonstrations(paper, noisy_push)
    assert drifted.bias < -10 and drifted.min_v < drifted.v_min and drifted.out_of_bounds(), drifted

    default = train(train_config("vins", noisy_push, tmp_path / "default", steps=3000), progress=False)
    report = value_on_demonstrations(default, noisy_push)
    assert report.v_min - 1 <= report.min_v and report.max_v <= 1, report  # inside [-50, 0], up to fitting noise
    assert abs(report.bias) < 5, report  # within 5 steps of the Monte-Carlo return on average
    assert report.out_of_bounds() is None


def test_the_bounds_warning_names_the_problem_and_ignores_a_few_extreme_states():
    healthy = ValueReport(mean_v=-12.4, mean_return=-11.3, bias=-1.1, min_v=-54.8, max_v=4.6, v_min=-50.0, q01=-48.9,
                          q99=1.9, clipped=True)
    assert healthy.out_of_bounds() is None
    diverged = ValueReport(mean_v=-72.5, mean_return=-11.3, bias=-61.2, min_v=-140.0, max_v=-20.0, v_min=-50.0,
                           q01=-130.0, q99=-25.0, clipped=False)
    warning = diverged.out_of_bounds()
    assert "outside [-50, 0]" in warning and "diverging" in warning and "clip_targets=true" in warning


@pytest.mark.slow
def test_a_learning_curve_records_validation_success_and_v_s_bias_without_changing_training(push_demos, train_config,
                                                                                          tmp_path):
    from lerobot.configs.default import EvalConfig

    with_curve = train_config("vins", push_demos.out, tmp_path / "curve", steps=40)
    with_curve.eval_freq, with_curve.eval = 20, EvalConfig(n_episodes=3, batch_size=3)
    curved = train(with_curve, progress=False, validation=dataset_validation(push_demos.out))
    # search_holdout=0: V and M see every episode, as where validation episodes choose the search
    plain = train(train_config("vins", push_demos.out, tmp_path / "plain", steps=40, search_holdout=0.0), progress=False)
    a, b = curved.policy.state_dict(), plain.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)  # evaluating leaves the training RNG streams untouched

    with (tmp_path / "curve" / "learning_curve.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(float(r["step"])) for r in rows] == [20, 40]
    for r in rows:
        assert 0 <= float(r["success_rate"]) <= 1 and 0 <= float(r["final_success_rate"]) <= 1
        assert float(r["value_min"]) <= float(r["value_mean"]) <= float(r["value_max"])
        assert "value_bias" in r and "td_loss" in r
    assert (tmp_path / "curve" / "learning_curve.png").stat().st_size > 0
    # The stopping rule: checkpoints/best is the evaluated step with the highest validation success.
    best = (tmp_path / "curve" / "checkpoints" / "best").resolve()
    assert curved.best_step == best_curve_step([{k: float(v) for k, v in r.items()} for r in rows])
    assert best.name == f"{curved.best_step:06d}" and (best / "pretrained_model" / "model.safetensors").is_file()


def test_the_stopping_rule_keeps_the_highest_validation_success_and_the_earliest_on_a_tie():
    rows = [{"step": 5000.0, "success_rate": 0.6}, {"step": 10000.0, "success_rate": 0.8},
            {"step": 15000.0, "success_rate": 0.8}, {"step": 20000.0, "success_rate": 0.7}]
    assert best_curve_step(rows) == 10000 and best_curve_step([]) is None


@pytest.mark.slow
def test_stopping_at_a_perfect_validation_keeps_the_checkpoint_the_full_run_keeps(train_config, tmp_path):
    from lerobot.configs.default import EvalConfig
    from safetensors.torch import load_file

    from vins_lerobot.data.demos import DemoConfig, make_demos

    reach = make_demos(DemoConfig(task="reach", n=10, seed=3, out=tmp_path / "reach"), progress=False).out
    runs = {}
    for stop in (True, False):
        cfg = train_config("bc", reach, tmp_path / f"stop_{stop}", steps=600)
        cfg.eval_freq, cfg.eval = 150, EvalConfig(n_episodes=5, batch_size=5)
        runs[stop] = train(cfg, progress=False, stop_at_ceiling=stop, validation=dataset_validation(reach))
    stopped, full = runs[True], runs[False]
    assert full.steps == 600 and stopped.best_step == full.best_step  # this Reach run reaches 100% before 600
    assert stopped.steps == stopped.best_step < 600
    best = [load_file(r.output_dir / "checkpoints" / "best" / "pretrained_model" / "model.safetensors") for r in runs.values()]
    assert best[0].keys() == best[1].keys() and all(torch.equal(best[0][k], best[1][k]) for k in best[0])


@pytest.mark.slow
@pytest.mark.parametrize("flags, message", [(["--eval_freq=-5"], "--eval_freq must be >= 0"),
                                            (["--eval_freq=10", "--eval.n_episodes=0"], "--eval.n_episodes must be >= 1")])
def test_a_learning_curve_that_cannot_be_evaluated_is_one_clear_error(flags, message, push_demos, tmp_path):
    out = tmp_path / "o"
    result = subprocess.run([sys.executable, str(ROOT / "pipelines/train.py"), "--policy.type=bc",
                             f"--dataset.root={push_demos.out}", f"--output_dir={out}", *flags],
                            capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert result.returncode == 2 and message in result.stderr, result.stderr[-2000:]
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_a_resumed_run_continues_its_learning_curve(push_demos, tmp_path):
    out = tmp_path / "o"
    base = [sys.executable, str(ROOT / "pipelines/train.py")]
    # The dashed spellings the README promises (--output-dir, --eval-freq) are the same flags.
    first = subprocess.run(base + ["--policy.type=bc", f"--dataset.root={push_demos.out}", f"--output-dir={out}",
                                   "--steps=20", "--save-freq", "10", "--eval-freq=10", "--eval.n-episodes=2"],
                           capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    resumed = subprocess.run(base + ["--resume=true", f"--output_dir={out}", "--steps=30"],
                             capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    with (out / "learning_curve.csv").open() as f:
        assert [r["step"] for r in csv.DictReader(f)] == ["10", "20", "30"]  # whole steps, before the resume too
