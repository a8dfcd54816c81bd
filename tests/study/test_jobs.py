"""The study runs through the local pool and through Ray with identical results, resumes, reports crashes."""

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from tests.study.markdown_rows import has_cell, has_row, rows
from vins_lerobot.study.executor import run_jobs
from vins_lerobot.study.jobs import make_study_datasets, plan, plan_peers, run_job, stale_results
from vins_lerobot.study.settings import PAPER_DATASETS, Profile

ROOT = Path(__file__).resolve().parents[2]
TINY = Profile(seeds=2, trials=3, oracle_trials=1, k_oracle=2, steps=10, batch_size=32, eval_freq=0, perturb_seeds=0,
               demo_counts=())
TINY_ARGS = ["--regimes", "clean", "--seeds", "2", "--trials", "3", "--oracle_trials", "1", "--k_oracle", "2",
             "--steps", "10", "--eval_freq", "5", "--eval_episodes", "2", "--perturb_demos", "3", "--perturb_seeds",
             "2", "--perturb_trials", "2", "--demo_counts", "2", "--demo_seeds", "2", "--demo_trials", "2",
             "--workers", "1"]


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
    one_seed = replace(TINY, seeds=1)
    return plan(local, [("push", 3)], ["clean"], one_seed), plan(remote, [("push", 3)], ["clean"], one_seed)


@pytest.mark.slow
def test_plan_runs_each_seed_of_the_tables_then_of_the_curves_so_a_partial_run_covers_every_point(tmp_path):
    profile = replace(TINY, seeds=3, perturb_seeds=2, perturb_demos=100, demo_counts=(10, 25), demo_seeds=2)
    jobs = plan(tmp_path, [("push", 100), ("pick", 100)], ["clean", "noisy"], profile)
    blocks = [(job.part, job.seed) for job in jobs if job.variant != "expert"]
    order = list(dict.fromkeys(blocks))  # each block's first appearance, in run order
    assert order == [("tables", 0), ("demos", 0), ("tables", 1), ("demos", 1), ("tables", 2)]
    assert blocks == sorted(blocks, key=order.index)  # every block contiguous
    assert [job.variant for job in jobs[:4]] == ["expert"] * 4  # the cheap reference rows first
    assert len(set(jobs)) == len(jobs) == 4 + 3 * 2 * 2 * 3 + 2 * 2 * 2 * 2 * 3
    assert {(job.task, job.n_demos) for job in jobs if job.part == "demos"} == {
        ("push", 10), ("push", 25), ("pick", 10), ("pick", 25)}


def test_peers_on_a_demo_count_point_share_its_jobs_and_its_episodes(tmp_path):
    profile = replace(TINY, demo_counts=(10, 25), demo_seeds=2, demo_trials=7)
    study = plan(tmp_path, PAPER_DATASETS, ["clean"], profile)
    peers = plan_peers(tmp_path, [("pick", 25), ("pick", 100)], ["clean"], profile, 2, ["iql"])
    ours = [job for job in peers if job.part != "peers"]
    assert set(ours) <= set(study)  # BC and VINS at Pick 25 are the curve's own jobs, not new ones
    assert {job.part for job in ours if job.n_demos == 25} == {"demos"}
    assert {(job.n_demos, job.trials) for job in peers} == {(25, 7), (100, 3)}  # paired on the same episodes


def test_a_result_is_stale_only_when_a_field_it_depends_on_differs(tmp_path):
    job = plan(tmp_path, [("push", 100)], ["clean"], replace(TINY, demo_counts=(10, 25, 50)))[0]
    job.result_path.parent.mkdir(parents=True)
    for changed, stale in [({"demo_counts": (25,), "seeds": 9, "demo_seeds": 7}, False), ({"trials": 4}, True)]:
        job.result_path.write_text(json.dumps({"job": {"profile": {**job.profile, **changed}}}))
        assert stale_results([job]) == ([job.result_path] if stale else []), changed


@pytest.mark.slow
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
    assert len(a) == 3 + 8  # three job results, eight evaluations (BC; six on vins; w/o NS)
    assert a == b


def test_crashed_jobs_are_reported_not_dropped(tiny_jobs):
    outcomes = {job.variant: (result, error) for job, result, error in run_jobs(fail_on_vins, tiny_jobs[0], workers=2)}
    assert set(outcomes) == {"bc", "vins", "vins_no_ns"}
    assert isinstance(outcomes["vins"][1], RuntimeError) and outcomes["bc"] == ("bc", None)


@pytest.mark.slow
def test_cli_resumes_without_redoing_jobs_and_writes_every_table(tmp_path):
    args = [sys.executable, str(ROOT / "pipelines/reproduce.py"), "--out", str(tmp_path), "--datasets", "push:3",
            *TINY_ARGS]
    first = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-3000:]
    # 2 seeds x 3 variants, the expert's reference job, 2 seeds x 3 variants at the extra demo count
    assert "13 jobs, 0 already done" in first.stdout
    assert "work by part, one core each: training" in first.stdout
    stamp = (tmp_path / "raw/push_3_clean/vins/seed0.json").stat().st_mtime_ns
    again = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0 and "13 jobs, 13 already done" in again.stdout
    assert (tmp_path / "raw/push_3_clean/vins/seed0.json").stat().st_mtime_ns == stamp
    for name in ("table1.md", "table2.md", "outcomes.md", "results.json", "table1.png", "table2.png",
                 "demos_curve.md", "demos_curve.png", "perturbation.md", "perturbation.png"):
        assert (tmp_path / name).is_file(), name
    table1 = (tmp_path / "table1.md").read_text()
    assert has_row(table1, "Push 3", "2 x 3", "goal reached at any step") and "goal held at the last step" in table1
    assert "VINS - BC [95% CI]" in table1 and has_cell(table1, "better", "worse", "no detectable difference")
    demos = (tmp_path / "demos_curve.md").read_text()
    assert has_row(demos, "Push", "2", "clean", "2 x 2") and has_row(demos, "Push", "3", "clean", "2 x 3")
    assert rows(demos)[0][-5:] == ["VINS, search margin 0.1", "VINS - BC [95% CI]", "verdict", "margin - BC [95% CI]", "verdict"]
    curve_vins = json.loads((tmp_path / "raw/push_2_clean/vins/seed0.json").read_text())
    assert sorted(curve_vins["methods"]) == ["VINS", "VINS, search margin 0.1"]
    perturbation = (tmp_path / "perturbation.md").read_text()
    assert has_row(perturbation, "Push 3, clean", "object 0.06 m", "goal reached at any step")
    assert has_row(perturbation, "Push 3, clean", "none")
    # The stopping rule chose a checkpoint, and its choice is recorded.
    result = json.loads((tmp_path / "raw/push_3_clean/vins/seed0.json").read_text())
    assert result["best_step"] in (5, 10) and "checkpoints/best" in result["methods"]["VINS"]["policy_path"]
    assert len(result["methods"]["VINS"]["episodes"]["success"]) == 3
    assert [s["perturbation"]["kind"] for s in result["perturbed"]["VINS"]].count("object") == 3
    # A method added to the study since a job finished is evaluated alone, on the job's own checkpoint.
    path = tmp_path / "raw/push_3_clean/vins/seed1.json"
    before = json.loads(path.read_text())
    dropped = dict(before, methods={m: v for m, v in before["methods"].items() if m != "VINS w/o BC (a0 = 0)"})
    path.write_text(json.dumps(dropped))
    added = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert added.returncode == 0 and "13 jobs, 12 already done" in added.stdout, added.stderr[-2000:]
    after = json.loads(path.read_text())
    assert after["methods"]["VINS w/o BC (a0 = 0)"]["episodes"] == before["methods"]["VINS w/o BC (a0 = 0)"]["episodes"]
    assert after["methods"]["VINS"] == before["methods"]["VINS"] and list(after["added_methods"]) == ["VINS w/o BC (a0 = 0)"]
    # With its checkpoint gone, the job is trained again (the same weights: the same losses and chosen step), and
    # still only the added method is evaluated.
    path.write_text(json.dumps(dropped))
    shutil.rmtree(tmp_path / "runs/push_3_clean/vins/seed1")
    retrained = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert retrained.returncode == 0 and "13 jobs, 12 already done" in retrained.stdout, retrained.stderr[-2000:]
    again = json.loads(path.read_text())
    assert again["methods"]["VINS w/o BC (a0 = 0)"]["episodes"] == before["methods"]["VINS w/o BC (a0 = 0)"]["episodes"]
    assert again["methods"]["VINS"] == before["methods"]["VINS"] and again["git_commit"] == before["git_commit"]
    assert list(again["added_methods"]) == ["VINS w/o BC (a0 = 0)"]  # merged into the result, not a new one
    assert again["seconds"]["training"] > before["seconds"]["training"]  # the retraining is counted
    # A run of a part (here: without the curves) shares the whole profile's finished jobs.
    part = subprocess.run([*args, "--demo_counts"], capture_output=True, text=True, timeout=300)
    assert part.returncode == 0 and "7 jobs, 7 already done" in part.stdout, part.stderr[-2000:]
    # A rerun with another profile is refused before any work: the two would be mixed.
    other = subprocess.run([*args[:-2], "--trials", "4", "--workers", "1"], capture_output=True, text=True, timeout=300)
    assert other.returncode == 2 and "holds results of another profile" in other.stderr
    assert (tmp_path / "raw/push_3_clean/vins/seed0.json").stat().st_mtime_ns == stamp
    # A crashed job is reported and fails the run; the finished ones stay.
    (tmp_path / "raw/push_3_clean/bc/seed0.json").unlink()
    (tmp_path / "datasets/fetch_push_3_clean/data/chunk-000/file-000.parquet").unlink()
    crashed = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert crashed.returncode == 1
    assert "FAILED push_3_clean bc seed 0" in crashed.stdout and "1 job(s) failed" in crashed.stderr
    assert (tmp_path / "raw/push_3_clean/vins/seed0.json").is_file()


def test_a_job_without_its_dataset_fails_cleanly_instead_of_asking_the_hub(tmp_path):
    from vins_lerobot.study.jobs import train_policy
    from vins_lerobot.study.settings import QUICK

    run_dir = tmp_path / "runs" / "vins" / "seed0"
    with pytest.raises(FileNotFoundError, match="no LeRobot dataset at .*missing.*make_demos.py"):
        train_policy(tmp_path / "missing", run_dir, "vins", {}, QUICK, 0)
    assert not run_dir.exists()


@pytest.mark.slow
@pytest.mark.parametrize("args, words", [
    (["--seeds", "1"], "--seeds 1: a 95% interval over training seeds needs at least 2"),
    (["--demo_seeds", "1"], "--demo_seeds 1: a 95% interval"),
    (["--perturb_seeds", "1"], "--perturb_seeds 1: pick 0 (none) or 2..--seeds"),
    (["--steps", "12000", "--eval_freq", "5000"], "not a multiple of --eval_freq"),
    (["--trials", "0"], "--trials must be >= 1"),
    (["--demo_counts", "0"], "must be positive"),
    (["rl", "--seeds", "0"], "must be positive"),  # an explicit 0 never falls back to the default
    (["rl", "--rl_baseline_seeds", "0"], "must be positive"),
    (["rl", "--rl_baseline_env_steps", "50000"], "--rl_baseline_env_steps (50000) must be at least --rl_env_steps"),
    (["curves", "--seeds", "0"], "must be positive"),
    # A flag the chosen part does not read is refused, never silently ignored.
    (["rl", "--trials", "50"], "--trials has no effect with `reproduce.py rl` (only tables, peers, metaworld, foreign"
                                  " read it)"),
    (["rl", "--regimes", "clean"], "--regimes has no effect with `reproduce.py rl`"),
    (["curves", "--rl"], "--rl has no effect with `reproduce.py curves`: run one part at a time"),
    (["--rl_env_steps", "1000"], "--rl_env_steps has no effect with `reproduce.py tables`"),
    (["tables", "--bogus", "3"], "unrecognized arguments: --bogus 3"),
    (["peers", "--seeds", "1"], "--seeds 1: a 95% interval over training seeds needs at least 2"),
    (["peers", "--peer_methods", "sac"], "unknown --peer_methods ['sac']; choose from ['diffusion', 'iql']"),
    (["tables", "--variants", "vins_nons"], "unknown --variants ['vins_nons']; choose from ['bc', 'vins', 'vins_no_ns']"),
    (["peers", "--demo_counts", "5"], "--demo_counts has no effect with `reproduce.py peers`"),
    (["metaworld", "--metaworld_tasks", "pushh-v3"], "unknown --metaworld_tasks ['pushh-v3']"),
    (["metaworld", "--seeds", "1"], "--seeds 1: a 95% interval over training seeds needs at least 2"),
    (["metaworld", "--datasets", "push:100"], "--datasets has no effect with `reproduce.py metaworld`"),
    (["foreign", "--seeds", "1"], "a 95% interval over training seeds needs --seeds >= 2"),
    (["foreign", "--metaworld_tasks", "pushh-v3"], "unknown --metaworld_tasks ['pushh-v3']"),
    # A misspelt key is refused, not dropped; a count of workers is one, as evaluate.py's.
    (["rl", "--rl_set", "n_colect=100"], "unknown --rl_set key 'n_colect'; choose from n_collect"),
    (["tables", "--workers", "0", "--tables_only"], "--workers must be >= 1 (leave it out for every core), got 0"),
    (["metaworld", "--workers", "-1"], "--workers must be >= 1 (leave it out for every core), got -1"),
    # The older part flags are aliases of the subcommands, with a deprecation line.
    (["--peers", "--curves"], "--curves has no effect with `reproduce.py peers`: run one part at a time"),
    (["--rl", "--trials", "50"], "--trials has no effect with `reproduce.py rl`"),
])
def test_profiles_without_an_interval_or_with_bad_sizes_exit_2_before_any_work(tmp_path, args, words):
    proc = subprocess.run([sys.executable, str(ROOT / "pipelines/reproduce.py"), "--out", str(tmp_path / "out"), *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert words in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_shared_work_dir_and_a_dead_ray_address_are_refused_in_one_line_before_any_work(tmp_path):
    from vins_lerobot.locks import exclusive

    base = [sys.executable, str(ROOT / "pipelines/reproduce.py"), "tables", "--quick", "--datasets", "reach:2"]
    with exclusive(tmp_path / "work" / "tables", "--work_dir"):  # another run working there
        proc = subprocess.run([*base, "--work_dir", str(tmp_path / "work"), "--out", str(tmp_path / "b")],
                              capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "is writing `reproduce.py tables`'s work under" in last and "--work_dir" in last
    assert not (tmp_path / "work" / "datasets").exists()
    proc = subprocess.run([*base, "--out", str(tmp_path / "c"), "--ray_address", "127.0.0.1:1"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "--ray_address 127.0.0.1:1: cannot connect to a Ray cluster there" in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "c" / "datasets").exists()


def test_a_result_renamed_from_another_variant_does_not_take_that_variants_checkpoint(tmp_path):
    # Meta-World's "search always on" rows were the old default's: their results still name the vins folder, which
    # holds the new default's checkpoint now; the diagnostic must not measure that one as theirs.
    from dataclasses import asdict

    from vins_lerobot.study.jobs import Job, own_checkpoint, unfinished
    from vins_lerobot.study.metaworld import METAWORLD_PROFILE

    always = Job("metaworld/push-v3", 10, "clean", "vins_always", 0, str(tmp_path), asdict(METAWORLD_PROFILE),
                 part="metaworld")
    vins = replace(always, variant="vins")
    for job in (always, vins):
        (job.run_dir / "checkpoints/best/pretrained_model").mkdir(parents=True)
        (job.run_dir / "checkpoints/best/pretrained_model/model.safetensors").write_bytes(b"")
    theirs = str(vins.run_dir / "checkpoints/best/pretrained_model")
    result = {"methods": {m: {"policy_path": theirs} for m in always.methods()}, "search": {}}
    always.result_path.parent.mkdir(parents=True)
    always.result_path.write_text(json.dumps(result))
    assert own_checkpoint(always, result) is None and not unfinished(always)
    own = {"methods": {"VINS": {"policy_path": theirs}}, "search": {}}
    assert own_checkpoint(vins, own) == Path(theirs)


def test_a_search_kept_without_confirmation_makes_a_vins_result_retrain(tmp_path):
    from vins_lerobot.outputs import write_csv
    from vins_lerobot.study.jobs import SEARCH_RULE, Job, finished_result, write_json

    job = Job("push", 3, "clean", "vins", 0, str(tmp_path), {}, part="tables")
    reason = "validation at step 5 on 2 episodes (any step / held at the end): the search 50% / 50%, BC's action"

    def result(chosen: bool, why: str, curve: list[dict] | None) -> dict | None:
        shutil.rmtree(job.run_dir, ignore_errors=True)
        if curve is not None:
            job.run_dir.mkdir(parents=True)
            write_csv(job.run_dir / "learning_curve.csv", curve)
        write_json(job.result_path, {"methods": {}, "search": {"search": "auto", "search_chosen": chosen,
                                                                "search_reason": why}})
        return finished_result(job)

    refused, kept = {"step": 5, "search_chosen": 0.0}, {"step": 5, "search_chosen": 1.0}
    confirmed = {**kept, "confirm_gain": 0.5, "confirm_gain_lower": 0.1}
    assert result(True, f"{reason}; on 2 fresh episodes +50.0 points (confirmed): the search", [confirmed])
    assert result(True, f"{reason}: the search", [kept]) is None  # kept by one set of episodes alone
    assert result(False, f"{reason}: BC's action", [refused, {**refused, "step": 10}])  # refused at every step
    assert result(False, f"{reason}: BC's action", [kept, {**refused, "step": 10}]) is None  # kept at another step
    assert result(False, f"{reason}: BC's action", None)  # its run folder gone (a clone): kept as its study kept it
    assert result(False, "held-out demonstrations (2 episodes ...): BC's action", None)  # no env, no validation
    job.result_path.write_text(json.dumps({"methods": {}, "search": {"search": "auto", "search_chosen": False,
                                                                      "search_reason": f"{reason}: BC's action",
                                                                      "rule": SEARCH_RULE}}))
    assert finished_result(job)  # written under today's rule: its curve is not needed


def test_the_tables_leave_out_results_of_an_older_search_rule(tmp_path):
    from vins_lerobot.study.jobs import SEARCH_RULE, Job, current_results, write_json

    def write(variant: str, seed: int, search: dict | None) -> None:
        job = Job("push", 3, "clean", variant, seed, str(tmp_path), {}, part="tables")
        record = {"job": {k: v for k, v in vars(job).items() if k != "root"}, "methods": {}}
        write_json(job.result_path, record if search is None else {**record, "search": search})

    write("bc", 0, None)
    write("vins", 0, None)  # from before search=auto: it searched always
    write("vins", 1, {"search": "auto", "search_chosen": False, "search_reason": "validation at step 5 ...: BC's action",
                      "rule": SEARCH_RULE})
    kept = sorted((r["job"]["variant"], r["job"]["seed"]) for r in current_results(tmp_path))
    assert kept == [("bc", 0), ("vins", 1)]


def test_a_method_of_one_name_in_two_parts_is_evaluated_as_its_part_s_and_a_result_of_other_overrides_reruns(tmp_path):
    from vins_lerobot.study.jobs import SEARCH_RULE, Job, missing_methods, write_json
    from vins_lerobot.study.records import method_overrides, method_spec
    from vins_lerobot.study.settings import METAWORLD_PART, SEARCH, SEARCH_ALWAYS_METHOD, STANDARD

    # the tables' "search always on" is the default's checkpoint made to search; Meta-World's a variant of its own
    assert method_spec(SEARCH_ALWAYS_METHOD, "tables") == ("vins", SEARCH, False)
    assert method_spec(SEARCH_ALWAYS_METHOD, METAWORLD_PART)[0] == "vins_always"
    assert method_overrides("VINS w/ oracle model", "tables", STANDARD)["n_candidates"] == STANDARD.k_oracle
    job = Job("push", 3, "clean", "vins", 0, str(tmp_path), {**STANDARD.__dict__, "demo_counts": []}, part="tables")
    search = {"search": "auto", "search_chosen": True, "search_reason": "...", "rule": SEARCH_RULE}
    methods = {m: {"overrides": method_overrides(m, "tables", STANDARD)} for m in job.methods()}
    write_json(job.result_path, {"methods": methods, "search": search})
    assert missing_methods(job) == []
    methods[SEARCH_ALWAYS_METHOD] = {"overrides": {"n_candidates": 50}}  # evaluated as Meta-World's method
    write_json(job.result_path, {"methods": methods, "search": search})
    assert missing_methods(job) == [SEARCH_ALWAYS_METHOD]


def test_a_result_trained_on_another_dataset_than_the_one_on_disk_reruns_and_leaves_the_tables(tmp_path):
    from vins_lerobot.data.check import dataset_fingerprint
    from vins_lerobot.study.jobs import Job, current_results, dataset_path, finished_result, write_json

    make_study_datasets(tmp_path, [("push", 2)], ["clean"])
    data = dataset_path(tmp_path, "push", 2, "clean")
    ours = dataset_fingerprint(data)
    copy = tmp_path / "elsewhere"
    shutil.copytree(data, copy)
    assert dataset_fingerprint(copy) == ours  # content, not the path
    make_study_datasets(tmp_path / "again", [("push", 2)], ["clean"])
    assert dataset_fingerprint(dataset_path(tmp_path / "again", "push", 2, "clean")) == ours  # a fresh clone's too
    stats = json.loads((copy / "meta" / "stats.json").read_text())
    (copy / "meta" / "stats.json").write_text(json.dumps(dict(reversed(stats.items()))))
    assert dataset_fingerprint(copy) == ours  # stats.json's key order changes from one process to the next
    stats["action"]["mean"][0] += 1e-3  # other demonstrations
    (copy / "meta" / "stats.json").write_text(json.dumps(stats))
    theirs = dataset_fingerprint(copy)
    assert theirs != ours

    def write(seed: int, fingerprint: str | None) -> Job:
        job = Job("push", 2, "clean", "bc", seed, str(tmp_path), {}, part="tables")
        record = {"job": {k: v for k, v in vars(job).items() if k != "root"}, "methods": {}}
        write_json(job.result_path, record if fingerprint is None else {**record, "dataset_fingerprint": fingerprint})
        return job

    assert finished_result(write(0, ours))
    assert finished_result(write(1, None))  # recorded none: kept
    assert finished_result(write(1, "1d0d23e0b84e"))  # a hash of stats.json's bytes, which decides nothing: kept
    assert finished_result(write(2, theirs)) is None  # trained on other demonstrations: reruns
    assert sorted(r["job"]["seed"] for r in current_results(tmp_path)) == [0, 1]
