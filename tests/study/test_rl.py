"""The RL study: its plan, its command end to end, and a table with both success measures per method."""

import json

import pytest

from tests.study.markdown_rows import has_row, rows
from vins_lerobot.study.rl import write_rl_results


def point(steps, reached, held):
    return {"env_steps": steps, "success_rate": reached, "final_success_rate": held}


def test_the_table_has_any_step_and_last_step_success_with_the_spread_over_seeds(tmp_path):
    for seed, (reached, held) in enumerate([(0.6, 0.2), (0.8, 0.4)]):
        path = tmp_path / "rl/raw/push/vins_rl" / f"seed{seed}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        curve = [point(s, reached, held) for s in (0, 20_000, 50_000, 100_000)]
        path.write_text(json.dumps({"job": {"task": "push", "method": "vins_rl", "seed": seed}, "curve": curve}))
    short = tmp_path / "rl/raw/push/sac_her/seed0.json"  # stopped at 2e4: later cells stay empty
    short.parent.mkdir(parents=True)
    short.write_text(json.dumps({"job": {"task": "push", "method": "sac_her", "seed": 0},
                                 "curve": [point(0, 0.1, 0.0), point(20_000, 0.3, 0.1)]}))
    table, png = write_rl_results(tmp_path, tmp_path / "out", "test")
    text = table.read_text()
    reached, held = text.split("### goal held at the last step")
    # start, 1e4, 2e4, 3e4, 5e4, 1e5: the columns some run reached
    assert has_row(reached, "VINS+RL", "2", *["70.0 ± 14.1"] * 6)
    assert has_row(held, "VINS+RL", "2", *["30.0 ± 14.1"] * 6)
    assert has_row(reached, "SAC + HER", "1", "10.0", "10.0", "30.0", "-", "-", "-")  # 1e4: the last point before it
    assert has_row(held, "SAC + HER", "1", "0.0", "0.0", "10.0", "-", "-", "-")
    assert "## pick" not in text and png.is_file() and "300,000 env steps" not in text
    # A SAC row run on to 3e5 adds that column; the rows that stopped at 1e5 show none there.
    long = tmp_path / "rl/raw/push/sac_her/seed1.json"
    long.write_text(json.dumps({"job": {"task": "push", "method": "sac_her", "seed": 1},
                                "curve": [point(s, 0.5, 0.5) for s in (0, 100_000, 300_000)]}))
    reached = write_rl_results(tmp_path, tmp_path / "out", "test")[0].read_text().split("### goal held")[0]
    assert rows(reached)[0][-1] == "300,000 env steps" and has_row(reached, "VINS+RL", "2", *["70.0 ± 14.1"] * 6, "-")


def with_episodes(steps: int, success: str, held: str) -> dict:
    return {**point(steps, success.count("1") / len(success), held.count("1") / len(held)),
            "episodes": {"first_seed": 0, "success": success, "final_success": held}}


def test_each_row_s_change_from_its_start_is_paired_by_seed_and_episode(tmp_path):
    for method, later in (("vins_rl_model_only", "1111111111"), ("rlpd", "0000011111")):
        for seed in range(3):
            path = tmp_path / "rl/raw/metaworld_reach-v3" / method / f"seed{seed}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            curve = [with_episodes(0, "0000011111", "0000000000"), with_episodes(10_000, later, "0000000000")]
            path.write_text(json.dumps({"job": {"task": "metaworld/reach-v3", "method": method, "seed": seed},
                                        "curve": curve}))
    text = write_rl_results(tmp_path, tmp_path / "out", "test")[0].read_text()
    assert "## metaworld/reach-v3" in text and "20,000 env steps" not in text  # only the columns some run reached
    reached, held = text.split("### goal held at the last step")
    # +50 points on every seed and episode pair that changed: an interval above 0; RLPD-style peer held its start.
    assert has_row(reached, "VINS+RL, V frozen (M learns)", "3 x 10", "10,000", "50.0", "100.0", "+50.0 [+33.3, +70.0]",
                   "better", "+50.0 [+33.3, +70.0]", "better")
    assert has_row(reached, "RLPD-style SAC (LeRobot)", "3 x 10", "10,000", "50.0", "50.0", "+0.0 [+0.0, +0.0]",
                   "no detectable difference", "", "")
    assert has_row(held, "VINS+RL, V frozen (M learns)", "3 x 10", "10,000", "0.0", "0.0", "+0.0 [+0.0, +0.0]",
                   "no detectable difference", "+0.0 [+0.0, +0.0]", "no detectable difference")


METHODS = ["vins_rl", "vins_rl_self_imitation", "vins_rl_model_only", "vins_rl_paper", "vins_rl_own_successes", "rlpd"]


@pytest.mark.slow
def test_reproduce_rl_runs_its_methods_and_writes_the_table_and_curves(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    args = [sys.executable, str(root / "pipelines/reproduce.py"), "rl", "--out", str(tmp_path), "--seeds", "1", "--rl_demos", "3",
            "--rl_env_steps", "100", "--rl_eval_freq", "100", "--rl_eval_episodes", "2", "--workers", "1",
            "--rl_set", "n_collect=100", "--rl_set", "n_inner=5", "--rl_set", "n_envs=2", "--rl_set", "bc_steps=5",
            "--rl_set", "learning_starts=50", "--rl_set", "offline_steps=20", "--rl_set", "batch_size=32",
            "--rl_tasks", "push", "--rl_methods", *METHODS]  # one of each kind of row: the others are train_rl's tests
    result = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "6 RL jobs, 0 already done" in result.stdout
    table = (tmp_path / "rl_table.md").read_text()
    for method in ("VINS+RL", "VINS+RL + BC self-imitation", "VINS+RL, V frozen (M learns)",
                   "VINS+RL, the paper's Algorithm 3", "RLPD-style SAC (LeRobot)",
                   "VINS+RL, self-imitation of BC's own successes"):
        assert has_row(table, method, "1")
    assert not any(r[0] == "SAC + HER" for r in rows(table))  # a method not asked for gets no row
    assert (tmp_path / "rl_curves.png").is_file()
    import json

    si = json.loads((tmp_path / "rl/raw/push/vins_rl_self_imitation/seed0.json").read_text())["options"]
    assert si["bc_on_successes"] is True and {**si, "bc_on_successes": False} != si
    assert json.loads((tmp_path / "rl/raw/push/vins_rl_paper/seed0.json").read_text())["options"] == {}
    frozen = json.loads((tmp_path / "rl/raw/push/vins_rl_model_only/seed0.json").read_text())["options"]
    assert frozen == {"around_bc": True, "freeze_value": True}
    # The VINS+RL rows of a seed start from one offline vins run, trained once and marked finished.
    start = json.loads((tmp_path / "rl/runs/push/offline_vins/seed0.finished.json").read_text())
    assert start["steps"] == 20 and start["checkpoint"] == "last"
    again = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0 and "6 RL jobs, 6 already done" in again.stdout
    # A VINS+RL result of another variant is refused, not mixed into the table, and nothing is touched.
    path = tmp_path / "rl/raw/push/vins_rl/seed0.json"
    r = json.loads(path.read_text())
    path.write_text(json.dumps({**r, "options": {**r["options"], "ns_mu": 0.0}}))
    before = table
    mixed = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert mixed.returncode == 2, mixed.stderr[-2000:]
    assert "holds VINS+RL results made with other options" in mixed.stderr.strip().splitlines()[-1]
    assert (tmp_path / "rl_table.md").read_text() == before
    # So is one from another offline start (an older study's quick-profile vins): it records none or another.
    path.write_text(json.dumps({k: v for k, v in r.items() if k != "start"}))
    other_start = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert other_start.returncode == 2 and "from another offline start" in other_start.stderr.strip().splitlines()[-1]


def test_the_plan_goes_seed_by_seed_slow_baselines_first_with_their_own_seed_count(tmp_path):
    from vins_lerobot.study.rl import plan_rl

    jobs = plan_rl(tmp_path, seeds=3, env_steps=100, eval_freq=100, eval_episodes=2, baseline_seeds=2)
    seed_method = [(j.seed, j.method) for j in jobs]
    variants = ("vins_rl", "vins_rl_self_imitation", "vins_rl_her", "vins_rl_model_only", "vins_rl_paper",
                "vins_rl_own_successes", "vins_rl_own_successes_no_noise", "vins_rl_bc_on_demos", "vins_rl_default_frozen",
                "vins_rl_value_aware_model")
    vins = tuple(m for m in variants for _ in range(2))
    each_seed = [("sac_her",) * 2 + ("sac_her_demos",) * 2 + ("rlpd",) * 2 + vins] * 2 + [vins]
    assert seed_method == [(s, m) for s, methods in enumerate(each_seed) for m in methods]
    assert {(j.task, j.method, j.seed) for j in jobs} == (
        {(t, m, s) for t in ("push", "pick") for m in ("sac_her", "sac_her_demos", "rlpd") for s in range(2)}
        | {(t, m, s) for t in ("push", "pick") for s in range(3) for m in variants})
    long = plan_rl(tmp_path, seeds=1, env_steps=100, eval_freq=100, eval_episodes=2, baseline_env_steps=300)
    assert {(j.method in ("sac_her", "sac_her_demos", "rlpd"), j.env_steps) for j in long} == {(True, 300), (False, 100)}
    only = plan_rl(tmp_path, seeds=2, env_steps=100, eval_freq=100, eval_episodes=2, methods=["vins_rl"])
    assert len(only) == 4 and {j.method for j in only} == {"vins_rl"}


def test_a_meta_world_task_starts_from_its_study_and_has_no_goal_relabelling_rows(tmp_path):
    from vins_lerobot.study.rl import offline_job, plan_rl, rl_tasks, stages, start_data

    jobs = plan_rl(tmp_path, seeds=1, env_steps=100, eval_freq=100, eval_episodes=2,
                   tasks=rl_tasks(["push", "metaworld/reach-v3"]))
    reach = [j for j in jobs if j.task == "metaworld/reach-v3"]
    assert {j.method for j in reach} == {j.method for j in jobs} - {"sac_her", "sac_her_demos"}  # no goals to relabel
    job = next(j for j in reach if j.method == "vins_rl")
    assert job.n_demos == 10 and start_data(job) == tmp_path / "metaworld/datasets/metaworld_reach-v3_10_clean"
    assert offline_job(job).result_path == tmp_path / "metaworld/raw/metaworld_reach-v3_10_clean/vins/seed0.json"
    assert job.result_path == tmp_path / "rl/raw/metaworld_reach-v3/vins_rl/seed0.json"
    assert stages(job) == {"n_envs": 10, "n_collect": 5000, "n_inner": 2500}  # whole 500-step episodes
    push = next(j for j in jobs if j.task == "push" and j.method == "vins_rl")
    assert push.n_demos == 100 and stages(push) == {} and start_data(push) == tmp_path / "datasets/fetch_push_100_clean"
    with pytest.raises(ValueError, match="unknown --rl_tasks 'metaworld/pushh-v3'"):
        rl_tasks(["metaworld/pushh-v3"])


@pytest.mark.slow
def test_reproduce_rl_rejects_an_unknown_method_before_any_work(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    result = subprocess.run([sys.executable, str(root / "pipelines/reproduce.py"), "rl", "--out", str(tmp_path / "o"),
                             "--rl_methods", "ppo"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 2 and "unknown --rl_methods ['ppo']" in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "o").exists()


def test_vins_rl_starts_from_the_tables_study_s_checkpoint_when_it_was_trained_alike(trained_checkpoints, tmp_path):
    import json
    from dataclasses import asdict, replace

    from vins_lerobot.study.rl import RLJob, vins_checkpoint
    from vins_lerobot.study.settings import QUICK, STANDARD

    result = tmp_path / "raw/push_100_clean/vins/seed0.json"
    result.parent.mkdir(parents=True)
    checkpoint = str(trained_checkpoints["vins"])
    result.write_text(json.dumps({"job": {"profile": asdict(STANDARD)}, "methods": {"VINS": {"policy_path": checkpoint}}}))
    job = RLJob("push", "vins_rl", 0, str(tmp_path), 100, 100, 2)
    assert vins_checkpoint(job) == trained_checkpoints["vins"]
    # One trained otherwise is not today's VINS: VINS+RL would train its own (here it finds it already finished).
    result.write_text(json.dumps({"job": {"profile": asdict(replace(QUICK, steps=20))},
                                  "methods": {"VINS": {"policy_path": checkpoint}}}))
    done = tmp_path / "rl/runs/push/offline_vins/seed0.finished.json"
    done.parent.mkdir(parents=True)
    done.write_text(json.dumps({"checkpoint": "best"}))
    assert vins_checkpoint(job) == tmp_path / "rl/runs/push/offline_vins/seed0/checkpoints/best/pretrained_model"


def test_the_budget_study_plans_its_rows_and_rewrites_its_table_from_what_finished(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    done = tmp_path / "rl/raw/metaworld_reach-v3/vins_rl_own_successes/seed0.json"
    done.parent.mkdir(parents=True)
    from vins_lerobot.study.rl import VINS_RL_VARIANTS, plan_rl, rl_tasks, start_fields

    job = next(j for j in plan_rl(tmp_path, 1, 30_000, 10_000, 200, tasks=rl_tasks(["metaworld/reach-v3"]))
               if j.method == "vins_rl_own_successes")
    done.write_text(json.dumps({"job": {"task": job.task, "method": job.method, "seed": 0},
                                "options": VINS_RL_VARIANTS[job.method], "start": start_fields(job),
                                "curve": [point(0, 0.5, 0.1), point(10_000, 0.7, 0.3)]}))
    result = subprocess.run([sys.executable, str(root / "pipelines/reproduce.py"), "rl", "--rl_budget", "--tables_only",
                             "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "42 RL jobs, 1 already done; writing the tables only" in result.stdout  # 7 rows x 3 seeds x 2 tasks
    table = (tmp_path / "rl_table.md").read_text()
    assert has_row(table, "VINS+RL, self-imitation of BC's own successes", "1", "50.0", "70.0")
    assert ("- VINS+RL, self-imitation of BC's own successes: --around_bc --search checkpoint --freeze_value"
            " --bc_on_successes --explore_std 0.1 --collect_with bc") in table  # what the row ran, as flags
