"""Evaluation: paired seeds disjoint from the demos, records and summary, oracle model, bad input."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.pipeline_modules import pipeline
from vins_lerobot.data.demos import dataset_seeds
from vins_lerobot.envs.fetch import make_env
from vins_lerobot.envs.tasks import get_task
from vins_lerobot.eval.evaluate import EvalError, EvalRequest, evaluate, resolve, wilson_interval
from vins_lerobot.eval.rollout import classify
from vins_lerobot.seeds import evaluation_seeds

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_evaluation_seeds_avoid_the_demonstrations_and_are_shared(push_demos, trained_checkpoints):
    demo = dataset_seeds(push_demos.out)
    _, seeds_bc, _ = resolve(EvalRequest(trained_checkpoints["bc"], n_episodes=30))
    _, seeds_vins, _ = resolve(EvalRequest(trained_checkpoints["vins"], n_episodes=30))
    assert seeds_bc == seeds_vins and len(set(seeds_bc)) == 30
    assert not set(seeds_bc) & demo
    # A seed a dataset used is skipped, the rest of the list stays.
    first = evaluation_seeds(5, set())
    assert evaluation_seeds(4, {first[1]}) == [first[0]] + first[2:5]


@pytest.mark.slow
def test_evaluate_writes_records_and_summary_independent_of_workers(trained_checkpoints, tmp_path):
    one = evaluate(EvalRequest(trained_checkpoints["vins"], n_episodes=12, workers=1, out_dir=tmp_path / "a"),
                   progress=False)
    two = evaluate(EvalRequest(trained_checkpoints["vins"], n_episodes=12, workers=2, out_dir=tmp_path / "b"),
                   progress=False)
    records = [json.loads(line) for line in (tmp_path / "a/records.jsonl").read_text().splitlines()]
    assert len(records) == 12
    assert {"seed", "success", "final_success", "steps_to_success", "episode_return", "outcome"} <= records[0].keys()
    assert (tmp_path / "a/records.jsonl").read_text() == (tmp_path / "b/records.jsonl").read_text()
    summary = json.loads((tmp_path / "a/summary.json").read_text())
    assert summary["success_rate"] == one["success_rate"] == two["success_rate"]
    assert sum(summary["outcomes"].values()) == 12
    assert summary["outcomes"]["success"] == sum(r["final_success"] for r in records)
    lo, hi = summary["success_ci95"]
    assert lo <= summary["success_rate"] <= hi


def test_oracle_candidates_match_env_step_and_leave_the_state_alone():
    env = make_env("push")
    env.reset(seed=11)
    for _ in range(3):
        env.step(np.array([0.2, 0.1, 0.3, 0.0]))
    actions = np.array([[0.5, -0.5, 0.0, 0.0], [0.0, 0.3, -0.2, 1.0]])
    predicted = get_task("push").simulate(env, actions)
    real = env.step(actions[1])[0]["observation"]
    np.testing.assert_allclose(predicted[1]["observation"], real, atol=1e-9)


def test_the_oracle_takes_the_candidate_whose_simulated_next_state_v_ranks_highest(trained_checkpoints):
    import torch

    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.data.features import observation_batch
    from vins_lerobot.eval.oracle import oracle_induced_action

    policy, preprocessor, _ = load_policy(trained_checkpoints["vins"], {"n_candidates": 8, "search_margin": 0.0})
    task, envs, observations = get_task("push"), [make_env("push") for _ in range(3)], []
    for seed, env in enumerate(envs):
        env.reset(seed=seed)
        observations.append(env.step(np.array([0.3, -0.2, 0.1, 0.0]))[0])
    drawn = []
    candidates = policy.candidates
    policy.candidates = lambda s, g: drawn.append(candidates(s, g)) or drawn[-1]
    chosen = oracle_induced_action(policy, preprocessor, task, envs,
                                   preprocessor(observation_batch(task, observations)))
    firsts = []
    for i, env in enumerate(envs):
        nexts = task.simulate(env, drawn[0][i].numpy())
        batch = preprocessor(observation_batch(task, nexts))  # V of each simulated next state, scored one by one
        values = torch.stack([policy.value(policy.state(batch)[j:j + 1], policy.goal(batch)[j:j + 1])[0]
                              for j in range(len(nexts))])
        torch.testing.assert_close(chosen[i], drawn[0][i][values.argmax()])
        firsts.append(int(values.argmax()) == 0)
    assert not all(firsts), "every argmax is the BC action itself: the test cannot tell argmax from a0"


def test_outcome_classes():
    still = np.tile([1.3, 0.7, 0.425], (5, 1))
    assert classify(3, True, still) == "success"
    assert classify(3, False, still) == "reached_goal_then_left"
    assert classify(None, False, still) == "never_moved_object"
    assert classify(None, False, np.vstack([still, [1.3, 0.8, 0.425]])) == "moved_not_to_goal"
    assert classify(None, False, np.vstack([still, [1.3, 0.9, 0.1]])) == "knocked_off_table"


def test_wilson_interval():
    lo, hi = wilson_interval(50, 100)
    assert lo == pytest.approx(0.4038, abs=1e-3) and hi == pytest.approx(0.5962, abs=1e-3)


def run_cli(args):
    return subprocess.run([sys.executable, str(ROOT / "pipelines/evaluate.py"), "--no_progress", *args],
                          capture_output=True, text=True, timeout=600, env={**os.environ, "HF_HUB_OFFLINE": "1"})


@pytest.mark.slow
def test_cli_prints_rates_and_writes_files(trained_checkpoints, tmp_path):
    result = run_cli([f"--policy.path={trained_checkpoints['bc']}", "--eval.n_episodes", "4", "--output_dir", str(tmp_path / "e")])
    assert result.returncode == 0, result.stderr[-2000:]
    assert "95% CI" in result.stdout and "episodes/s" in result.stdout and "outcomes:" in result.stdout
    assert (tmp_path / "e/summary.json").is_file() and (tmp_path / "e/records.jsonl").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("args, message", [
    (["--policy.path=/nonexistent"], "not a policy checkpoint"),
    (["--eval.n_episodes", "0"], "--eval.n_episodes must be positive"),
    (["--oracle_model"], "needs a vins policy"),
])
def test_cli_bad_input_is_one_clear_error(trained_checkpoints, tmp_path, args, message):
    base = [] if any(a.startswith("--policy.path") for a in args) else [f"--policy.path={trained_checkpoints['bc']}"]
    result = run_cli(base + args + ["--output_dir", str(tmp_path / "e")])
    assert result.returncode == 2
    assert message in result.stderr.strip().splitlines()[-1]
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "e").exists()


@pytest.mark.slow
def test_cli_overwrite_replaces_an_earlier_result(trained_checkpoints, tmp_path):
    # Without --overwrite the earlier result is kept (tests/test_hostile.py: evaluate-earlier-result).
    out = tmp_path / "e"
    assert run_cli([f"--policy.path={trained_checkpoints['bc']}", "--eval.n_episodes", "3", "--output_dir", str(out)]).returncode == 0
    replaced = run_cli([f"--policy.path={trained_checkpoints['bc']}", "--eval.n_episodes", "1", "--output_dir", str(out),
                        "--overwrite"])
    assert replaced.returncode == 0 and json.loads((out / "summary.json").read_text())["n_episodes"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e"]  # nothing left aside


@pytest.mark.slow
def test_cli_refuses_an_unwritable_out_before_any_episode(trained_checkpoints, tmp_path):
    (tmp_path / "file").write_text("x")
    result = run_cli([f"--policy.path={trained_checkpoints['bc']}", "--eval.n_episodes", "500", "--output_dir",
                      str(tmp_path / "file" / "e")])
    assert result.returncode == 2 and "is not writable" in result.stderr.strip().splitlines()[-1]


def test_evaluate_refuses_a_policy_of_another_task_before_any_episode(trained_checkpoints):
    with pytest.raises(EvalError, match="another task"):
        resolve(EvalRequest(trained_checkpoints["vins"], task="reach"))


@pytest.mark.slow
def test_stock_lerobot_eval_runs_our_env(trained_checkpoints, tmp_path):
    result = subprocess.run(
        [str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={trained_checkpoints['vins']}",
         "--env.type=fetch", "--env.task=FetchPush-v4", "--eval.n_episodes=2", "--eval.batch_size=2",
         f"--output_dir={tmp_path / 'le'}"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
        env={**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"})
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads((tmp_path / "le/eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2


def test_policy_field_flags_read_json_values_and_lists_of_bare_words_and_set_is_their_old_spelling(capsys):
    cli = pipeline("evaluate")
    overrides = {}
    take = cli.policy_override(overrides)
    assert take("policy.alpha", "1") and take("policy.search_action_names", '["dx","dy"]')
    assert take("policy.ns_anchor", "target") and take("set", "use_bc_prior=false")
    assert overrides == {"alpha": 1, "search_action_names": ["dx", "dy"], "ns_anchor": "target", "use_bc_prior": False}
    assert "spell it --policy.use_bc_prior=false" in capsys.readouterr().err
    take("policy.search_action_names", "[dx, dy,dz]")
    assert overrides["search_action_names"] == ["dx", "dy", "dz"]
    assert not take("policy.path", "ckpt") and not take("workers", "2")  # the config's own flags, not the policy's


def test_the_evaluation_stream_leaves_out_the_checkpoints_own_demonstrations_whatever_dataset_is_named(
        push_demos, train_config, tmp_path):
    from vins_lerobot.data.demos import DemoConfig, dataset_seeds, make_demos
    from vins_lerobot.eval.evaluate import EvalRequest, resolve
    from vins_lerobot.seeds import EVAL_SEED_STREAM
    from vins_lerobot.training.in_memory import train

    # demonstrations on the evaluation stream's own first seeds, then a policy trained on them
    on_stream = make_demos(DemoConfig(task="push", n=3, seed=EVAL_SEED_STREAM, out=tmp_path / "on_stream"),
                           progress=False).out
    result = train(train_config("bc", on_stream, tmp_path / "run", steps=2), progress=False)
    policy_path = result.output_dir / "checkpoints" / "last" / "pretrained_model"
    trained_on = dataset_seeds(on_stream)
    for dataset_root in (None, push_demos.out):  # its own record, or another dataset named on the command line
        _, seeds, _ = resolve(EvalRequest(policy_path, n_episodes=20, dataset_root=dataset_root))
        assert len(seeds) == 20 and not set(seeds) & trained_on, dataset_root
    _, seeds, _ = resolve(EvalRequest(policy_path, n_episodes=20, dataset_root=push_demos.out))
    assert not set(seeds) & dataset_seeds(push_demos.out)


def test_a_checkpoint_records_its_env_once_and_older_ones_are_still_read(push_demos, train_config, tmp_path):
    import json
    import shutil

    from vins_lerobot.checkpoints import DEMONSTRATION_SEEDS, recorded_seeds, trained_env
    from vins_lerobot.data.demos import dataset_seeds
    from vins_lerobot.envs.lerobot_config import FetchEnvConfig
    from vins_lerobot.training.in_memory import TrainingError, train

    result = train(train_config("bc", push_demos.out, tmp_path / "run", steps=2), progress=False)
    policy_path = result.output_dir / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((policy_path / DEMONSTRATION_SEEDS).read_text()) == {"seeds": sorted(dataset_seeds(push_demos.out))}
    assert json.loads((policy_path / "train_config.json").read_text())["env"]["task"] == "FetchPush-v4"
    moved = tmp_path / "moved"  # the dataset gone: the checkpoint's one record names the env
    shutil.copytree(policy_path, moved)
    config = json.loads((moved / "train_config.json").read_text())
    config["dataset"]["root"] = str(tmp_path / "gone")
    (moved / "train_config.json").write_text(json.dumps(config))
    assert trained_env(moved) == ("FetchPush-v4", "its train_config.json")
    assert recorded_seeds(moved) == dataset_seeds(push_demos.out)
    config["env"] = None  # written before train_config named the env: the seeds' record did
    (moved / "train_config.json").write_text(json.dumps(config))
    (moved / DEMONSTRATION_SEEDS).write_text(json.dumps({"env_id": "FetchPickAndPlace-v4", "seeds": [1, 2]}))
    assert trained_env(moved) == ("FetchPickAndPlace-v4", f"its {DEMONSTRATION_SEEDS}")
    assert recorded_seeds(moved) == {1, 2}
    other = train_config("bc", push_demos.out, tmp_path / "other", steps=2)
    other.env = FetchEnvConfig(task="FetchReach-v4")
    with pytest.raises(TrainingError, match="^--env names FetchReach-v4, but the dataset's demonstrations are Fetch"):
        train(other, progress=False)
    assert not (tmp_path / "other").exists()
