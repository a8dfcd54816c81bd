"""The study runs through the local pool and through Ray with identical results, resumes, reports crashes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vins_lerobot.study.executor import run_jobs
from vins_lerobot.study.offline import Profile, make_study_datasets, plan, run_job

ROOT = Path(__file__).resolve().parents[2]
TINY = Profile(seeds=1, trials=3, oracle_trials=1, k_oracle=2, steps=10, batch_size=32)


def comparable(root: Path) -> dict:
    """Every job's evaluation records and rates, without wall-clock fields."""
    out = {}
    for path in sorted((root / "raw").glob("*/*/seed*.json")):
        result = json.loads(path.read_text())
        methods = {m: {k: v for k, v in s.items() if k not in ("episodes_per_s", "policy_path", "dataset_root")}
                   for m, s in result["methods"].items()}
        out[str(path.relative_to(root))] = (methods, result["train_losses"])
    for path in sorted((root / "runs").glob("**/records.jsonl")):
        out[str(path.relative_to(root))] = path.read_text()
    return out


def fail_on_vins(job):
    if job.variant == "vins":
        raise RuntimeError("boom")
    return job.variant


@pytest.fixture(scope="module")
def tiny_jobs(tmp_path_factory):
    local, remote = tmp_path_factory.mktemp("local"), tmp_path_factory.mktemp("ray")
    for root in (local, remote):
        make_study_datasets(root, [("push", 3)], ["clean"])
    return plan(local, [("push", 3)], ["clean"], TINY), plan(remote, [("push", 3)], ["clean"], TINY)


def test_local_pool_and_ray_give_identical_results(tiny_jobs):
    import ray  # a dev dependency
    local_jobs, ray_jobs = tiny_jobs
    assert [e for _, _, e in run_jobs(run_job, local_jobs, workers=2)] == [None] * 3
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert [e for _, _, e in run_jobs(run_job, ray_jobs, ray_address="auto")] == [None] * 3
    finally:
        ray.shutdown()
    a, b = comparable(Path(local_jobs[0].root)), comparable(Path(ray_jobs[0].root))
    assert len(a) == 3 + 6  # three job results, six evaluations
    assert a == b


def test_crashed_jobs_are_reported_not_dropped(tiny_jobs):
    outcomes = {job.variant: (result, error) for job, result, error in run_jobs(fail_on_vins, tiny_jobs[0], workers=2)}
    assert set(outcomes) == {"bc", "vins", "vins_no_ns"}
    assert isinstance(outcomes["vins"][1], RuntimeError) and outcomes["bc"] == ("bc", None)


def test_cli_resumes_without_redoing_jobs_and_writes_tables(tmp_path):
    args = [sys.executable, str(ROOT / "pipelines/reproduce.py"), "--out", str(tmp_path), "--datasets", "push:3",
            "--regimes", "clean", "--seeds", "1", "--trials", "3", "--oracle-trials", "1", "--k-oracle", "2",
            "--steps", "10", "--workers", "1"]
    first = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "3 jobs, 0 already done" in first.stdout
    stamp = (tmp_path / "raw/push_3_clean/vins/seed0.json").stat().st_mtime_ns
    again = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0 and "3 jobs, 3 already done" in again.stdout
    assert (tmp_path / "raw/push_3_clean/vins/seed0.json").stat().st_mtime_ns == stamp
    for name in ("table1.md", "table2.md", "outcomes.md", "results.json", "table1.png", "table2.png"):
        assert (tmp_path / name).is_file(), name
    table1 = (tmp_path / "table1.md").read_text()
    assert "| BC |" in table1 and "| VINS |" in table1 and "Push 3" in table1
    # A crashed job is reported and fails the run; the finished ones stay.
    (tmp_path / "raw/push_3_clean/bc/seed0.json").unlink()
    (tmp_path / "datasets/fetch_push_3_clean/data/chunk-000/file-000.parquet").unlink()
    crashed = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert crashed.returncode == 1
    assert "FAILED push_3_clean bc seed 0" in crashed.stdout and "1 job(s) failed" in crashed.stderr
    assert (tmp_path / "raw/push_3_clean/vins/seed0.json").is_file()


def test_a_job_without_its_dataset_fails_cleanly_instead_of_asking_the_hub(tmp_path):
    from vins_lerobot.study.offline import QUICK, train_policy

    run_dir = tmp_path / "runs" / "vins" / "seed0"
    with pytest.raises(FileNotFoundError, match="no LeRobot dataset at .*missing.*make_demos.py"):
        train_policy(tmp_path / "missing", run_dir, "vins", {}, QUICK, 0)
    assert not run_dir.exists()
