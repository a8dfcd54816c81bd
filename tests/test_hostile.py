"""The hostile trial as a standing guard: bad input to every CLI exits with a clear one-line error before any
work, and leaves what is on disk as it was. Each row: command, expected exit code, words of the last stderr
line, files that must be unchanged. The rows run each CLI's main() in-process (fast); what needs a process of
its own (signals, a kill) runs one."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.pipeline_modules import pipeline

ROOT = Path(__file__).resolve().parents[1]


def cli(name: str) -> list[str]:
    return [sys.executable, str(ROOT / "pipelines" / f"{name}.py")]


def digest(path: Path) -> str:
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    return hashlib.sha256(b"".join(p.read_bytes() for p in files)).hexdigest()


@pytest.fixture(scope="module")
def world(tmp_path_factory, push_demos, trained_checkpoints):
    """A dataset D, a copy of it missing each kind of file, a checkpoint C and one missing its normaliser."""
    root = tmp_path_factory.mktemp("hostile")
    d = push_demos.out
    for name, missing in (("no_stats", "meta/stats.json"), ("no_data", "data/chunk-000/file-000.parquet"),
                          ("no_episodes", "meta/episodes/chunk-000/file-000.parquet")):
        shutil.copytree(d, root / name)
        (root / name / missing).unlink()
    c = trained_checkpoints["vins"]
    shutil.copytree(c, root / "no_normaliser")
    next((root / "no_normaliser").glob("policy_preprocessor_step_*_normalizer_processor.safetensors")).unlink()
    notes = root / "notes"
    notes.mkdir()
    (notes / "notes.txt").write_text("x")
    from vins_lerobot.data.demos import DemoConfig, make_demos

    reach = make_demos(DemoConfig(task="reach", n=2, seed=1, out=root / "reach"), progress=False).out
    shutil.copytree(d, root / "truncated_data")
    parquet = root / "truncated_data/data/chunk-000/file-000.parquet"
    parquet.write_bytes(parquet.read_bytes()[: parquet.stat().st_size // 2])
    run = c.parents[2]  # the vins run: checkpoints/last/{pretrained_model,training_state}
    for name in ("run_no_state", "run_truncated_state"):
        shutil.copytree(run, root / name, symlinks=True)
    shutil.rmtree(root / "run_no_state/checkpoints/last/training_state")
    state = root / "run_truncated_state/checkpoints/last/training_state/optimizer_state.safetensors"
    state.write_bytes(state.read_bytes()[:-100])
    shutil.copytree(c, root / "truncated_model")
    model = root / "truncated_model/model.safetensors"
    model.write_bytes(model.read_bytes()[:-100])
    shutil.copytree(c, root / "act_config")
    config = json.loads((root / "act_config/config.json").read_text())
    (root / "act_config/config.json").write_text(json.dumps({**config, "type": "act"}))
    shutil.copytree(c, root / "bad_train_config")
    (root / "bad_train_config/train_config.json").write_text("{not json")
    shutil.copytree(c, root / "bad_config")
    (root / "bad_config/config.json").write_text("{not json")
    shutil.copytree(d, root / "bad_info")
    (root / "bad_info/meta/info.json").write_text("{not json")
    info = json.loads((d / "meta/info.json").read_text())
    for name, edit in (("bad_rows", {"total_frames": info["total_frames"] + 100}),
                       ("bad_shape", {"features": {**info["features"], "observation.state": {
                           **info["features"]["observation.state"], "shape": [26]}}})):
        shutil.copytree(d, root / name)  # data that disagrees with its meta/info.json
        (root / name / "meta/info.json").write_text(json.dumps({**info, **edit}))
    shutil.copytree(d, root / "damaged_body")  # the footer intact, a data page garbled
    data = root / "damaged_body/data/chunk-000/file-000.parquet"
    body = bytearray(data.read_bytes())
    body[len(body) // 4:len(body) // 2] = bytes((7 * x + 13) % 256 for x in body[len(body) // 4:len(body) // 2])
    data.write_bytes(bytes(body))
    shutil.copytree(c, root / "garbage_model")
    (root / "garbage_model/model.safetensors").write_bytes(b"garbage!!")
    shutil.copytree(run, root / "run_garbage_rng", symlinks=True)
    (root / "run_garbage_rng/checkpoints/last/training_state/rng_state.safetensors").write_bytes(b"garbage!!")
    from safetensors.torch import load_file, save_file

    shutil.copytree(c, root / "other_weights")  # weights of a policy with a 3-dim smaller state (Reach's size)
    weights = load_file(root / "other_weights/model.safetensors")
    first = next(k for k, v in weights.items() if v.ndim == 2)
    save_file({**weights, first: weights[first][:, :-3].contiguous()}, root / "other_weights/model.safetensors")
    import pyarrow as pa
    import pyarrow.parquet as pq

    shutil.copytree(d, root / "nan_data")  # one NaN in observation.state
    data = root / "nan_data/data/chunk-000/file-000.parquet"
    table = pq.read_table(data)
    states = table.column("observation.state").to_pylist()
    states[7][0] = float("nan")
    column = pa.array(states, type=table.schema.field("observation.state").type)
    pq.write_table(table.set_column(table.schema.get_field_index("observation.state"), "observation.state", column),
                   data)
    shutil.copytree(d, root / "nan_stats")  # a NaN in stats.json
    stats = json.loads((root / "nan_stats/meta/stats.json").read_text())
    stats["observation.state"]["mean"][0] = float("nan")
    (root / "nan_stats/meta/stats.json").write_text(json.dumps(stats))
    shutil.copytree(c, root / "bc_weights")  # a vins checkpoint holding a bc policy's model.safetensors
    shutil.copy(trained_checkpoints["bc"] / "model.safetensors", root / "bc_weights/model.safetensors")
    pick = make_demos(DemoConfig(task="pick", n=2, seed=1, out=root / "pick"), progress=False).out
    result = root / "result"
    result.mkdir()
    (result / "summary.json").write_text('{"n_episodes": 2000}')
    (root / "report.json").write_text('{"kept": true}')
    return {"D": d, "C": c, "root": root, "notes": notes, "result": result, "reach": reach, "pick": pick,
            "run_truncated_state": root / "run_truncated_state", "run_garbage_rng": root / "run_garbage_rng",
            "report": root / "report.json", "long": root / ("o" * 300)}


CASES = [
    # (id, cli, args with {placeholders}, exit code, words of the last stderr line, unchanged)
    ("overwrite-non-dataset", "make_demos", ["--env", "reach", "--n", "2", "--out", "{notes}", "--overwrite"], 2,
     "is not a LeRobot dataset", ["notes"]),
    ("train-no-stats", "train", ["--policy.type=vins", "--dataset.root={root}/no_stats", "--output_dir={root}/o1"], 2,
     "meta/stats.json is missing", ["D"]),
    ("train-no-data", "train", ["--policy.type=bc", "--dataset.root={root}/no_data", "--output_dir={root}/o2"], 2,
     "data/chunk-000/file-000.parquet is missing", []),
    ("train-batch-0", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir={root}/o3", "--batch_size=0"],
     2, "--batch_size must be a whole number >= 1", ["D"]),
    ("train-save-freq-0", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir={root}/o4",
                                    "--save_freq=0"], 2, "--save_freq must be a whole number >= 1", []),
    ("train-output-under-a-file", "train", ["--policy.type=bc", "--dataset.root={D}",
                                            "--output_dir={result}/summary.json/o"], 2, "is not writable", ["result"]),
    ("train-output-in-proc", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir=/proc/vins_out"], 2,
     "is not writable", []),
    ("make-demos-negative-seed", "make_demos", ["--seed", "-1", "--n", "2", "--out", "{root}/m1"], 2,
     "expected a whole number >= 0", []),
    ("train-fractional-steps", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir={root}/o5",
                                         "--steps=2.5"], 2, "--steps", []),
    ("train-tau-0", "train", ["--policy.type=vins", "--dataset.root={D}", "--output_dir={root}/o6", "--policy.tau=0"],
     2, "tau must be in (0, 1]", []),
    ("evaluate-0-candidates", "evaluate", ["--policy.path={C}", "--set", "n_candidates=0", "--output_dir", "{root}/e2"], 2,
     "n_candidates must be >= 1", []),
    ("evaluate-negative-workers", "evaluate", ["--policy.path={C}", "--workers", "-2", "--output_dir", "{root}/e3"], 2,
     "--workers must be >= 1", []),
    ("replay-negative-seed", "replay", ["--policy.path={C}", "--env", "push", "--seed", "-5", "--out", "{root}/r2.rrd"],
     2, "--seed must be env reset seeds >= 0", []),
    ("train-rl-negative-alpha", "train_rl", ["--policy.path={C}", "--env", "push", "--alpha", "-1", "--output_dir",
                                             "{root}/rl1"], 2, "--alpha must be a search radius > 0", []),
    ("train-rl-nan-mu", "train_rl", ["--policy.path={C}", "--env", "push", "--ns_mu", "nan", "--output_dir",
                                     "{root}/rl2"], 2, "--ns_mu must be a number >= 0", []),
    ("train-rl-frozen-value-with-ns", "train_rl", ["--policy.path={C}", "--env", "push", "--freeze_value", "--ns_mu",
                                                   "1", "--output_dir", "{root}/rl10"], 2, "drop them or --freeze_value",
     []),
    ("train-rl-mc-anchor-without-mu", "train_rl", ["--policy.path={C}", "--env", "push", "--ns_anchor", "mc_return",
                                                   "--output_dir", "{root}/rl3"], 2, "pass --ns_mu", []),
    ("diagnose-another-task", "diagnose", ["--policy.path={C}", "--dataset.root={reach}"], 2,
     "trained on another task", []),
    ("diagnose-no-episodes", "diagnose", ["--policy.path={C}", "--dataset.root={root}/no_episodes"], 2,
     "meta/episodes/chunk-000/file-000.parquet is missing", []),
    ("replay-no-data", "replay", ["--dataset.root={root}/no_data", "--episode", "0", "--out", "{root}/r.rrd"], 2,
     "data/chunk-000/file-000.parquet is missing", []),
    ("evaluate-no-normaliser", "evaluate", ["--policy.path={root}/no_normaliser", "--eval.n_episodes", "2", "--output_dir",
                                            "{root}/e1"], 2, "normaliser", []),
    ("evaluate-earlier-result", "evaluate", ["--policy.path={C}", "--eval.n_episodes", "1", "--output_dir", "{result}"], 2,
     "holds an earlier result", ["result"]),
    ("evaluate-into-dataset", "evaluate", ["--policy.path={C}", "--eval.n_episodes", "1", "--output_dir", "{D}"], 2,
     "is a LeRobot dataset", ["D"]),
    ("evaluate-push-policy-on-pick", "evaluate", ["--policy.path={C}", "--env", "pick", "--output_dir", "{root}/e4"], 2,
     "the policy was trained on FetchPush-v4", []),
    ("evaluate-bad-perturbation", "evaluate", ["--policy.path={C}", "--perturb", "wind:1"], 2,
     "unknown perturbation kind", []),
    ("train-truncated-parquet", "train", ["--policy.type=bc", "--dataset.root={root}/truncated_data",
                                          "--output_dir={root}/o7"], 2, "file-000.parquet is not a readable parquet", []),
    ("train-frames-against-info", "train", ["--policy.type=bc", "--dataset.root={root}/bad_rows",
                                            "--output_dir={root}/o7b"], 2, "but meta/info.json says total_frames", []),
    ("train-shape-against-info", "train", ["--policy.type=vins", "--dataset.root={root}/bad_shape",
                                           "--output_dir={root}/o7c"], 2,
     "observation.state has 25 values a frame", []),
    ("train-damaged-parquet-body", "train", ["--policy.type=vins", "--dataset.root={root}/damaged_body",
                                             "--output_dir={root}/o7d"], 2, "file-000.parquet cannot be read", []),
    ("train-absent-episodes", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir={root}/o8",
                                        "--dataset.episodes=[99]"], 2, "has episodes 0..5, not [99]", ["D"]),
    ("train-resume-no-training-state", "train", ["--resume=true", "--output_dir={root}/run_no_state"], 2,
     "training_state is missing", []),
    ("train-resume-truncated-state", "train", ["--resume=true", "--output_dir={root}/run_truncated_state"], 2,
     "optimizer_state.safetensors is truncated or damaged", ["run_truncated_state"]),
    ("evaluate-truncated-model", "evaluate", ["--policy.path={root}/truncated_model", "--output_dir", "{root}/e5"], 2,
     "model.safetensors is truncated or damaged", []),
    ("evaluate-bad-train-config", "evaluate", ["--policy.path={root}/bad_train_config", "--output_dir", "{root}/e6"],
     2, "train_config.json is not valid JSON", []),
    ("diagnose-json-unwritable", "diagnose", ["--policy.path={C}", "--dataset.root={D}", "--json", "/proc/vins.json"],
     2, "cannot be written", []),
    ("evaluate-another-policy-type", "evaluate", ["--policy.path={root}/act_config", "--output_dir", "{root}/e7"], 2,
     "names a 'act' policy", []),
    ("diagnose-another-policy-type", "diagnose", ["--policy.path={root}/act_config", "--dataset.root={D}"], 2,
     "names a 'act' policy", []),
    ("replay-another-policy-type", "replay", ["--policy.path={root}/act_config", "--env", "push", "--seed", "1",
                                              "--out", "{root}/r3.rrd"], 2, "names a 'act' policy", []),
    ("train-hidden-dim-0", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir={root}/o9",
                                     "--policy.hidden_dim=0"], 2, "hidden_dim must be a width >= 1", []),
    ("train-steps-0", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir={root}/o10", "--steps=0"], 2,
     "--steps must be a whole number >= 1", []),
    ("train-no-dataset", "train", ["--policy.type=bc", "--output_dir={root}/o11"], 2, "`dataset`", []),
    ("train-resume-no-checkpoint", "train", ["--resume=true", "--output_dir={root}/never_trained"], 2,
     "--resume: no checkpoint", []),
    # reproduce.py's bad input, every part at once: tests/study/test_jobs.py
    # Damaged files, named.
    ("evaluate-bad-info", "evaluate", ["--policy.path={C}", "--dataset.root={root}/bad_info", "--output_dir",
                                       "{root}/e8"], 2, "meta/info.json is not readable JSON", []),
    ("train-rl-bad-info", "train_rl", ["--policy.path={C}", "--dataset.root={root}/bad_info", "--env", "push",
                                       "--output_dir", "{root}/rl4"], 2, "meta/info.json is not readable JSON", []),
    ("evaluate-bad-config", "evaluate", ["--policy.path={root}/bad_config", "--output_dir", "{root}/e9"], 2,
     "config.json is not valid JSON", []),
    ("evaluate-garbage-model", "evaluate", ["--policy.path={root}/garbage_model", "--output_dir", "{root}/e10"], 2,
     "model.safetensors is truncated or damaged", []),
    ("train-resume-garbage-rng-state", "train", ["--resume=true", "--output_dir={run_garbage_rng}"], 2,
     "rng_state.safetensors is truncated or damaged", ["run_garbage_rng"]),
    ("train-rl-no-episodes", "train_rl", ["--policy.path={C}", "--dataset.root={root}/no_episodes", "--env", "push",
                                          "--output_dir", "{root}/rl5"], 2, "meta/episodes/chunk-000/file-000.parquet",
     []),
    ("train-rl-another-policy-type", "train_rl", ["--policy.path={root}/act_config", "--env", "push", "--output_dir",
                                                  "{root}/rl6"], 2, "names a 'act' policy", []),
    # Another checkpoint's weights, another task's dataset or env.
    *[(f"{tool}-other-weights", tool, ["--policy.path={root}/other_weights", *more], 2,
       "the weights belong to another checkpoint", []) for tool, more in [
        ("evaluate", ["--output_dir", "{root}/e11"]), ("diagnose", ["--dataset.root={D}"]),
        ("replay", ["--env", "push", "--seed", "1", "--out", "{root}/r4.rrd"]),
        ("train_rl", ["--env", "push", "--output_dir", "{root}/rl7"])]],
    *[(f"{tool}-a-bc-policy-s-weights", tool, ["--policy.path={root}/bc_weights", *more], 2,
       "holds the weights of a bc policy, not of the vins policy", []) for tool, more in [
        ("evaluate", ["--output_dir", "{root}/e12"]), ("train_rl", ["--env", "push", "--output_dir", "{root}/rl9"])]],
    # Non-finite data or stats, found before any training step.
    *[(f"train-{policy}-nan-data", "train", [f"--policy.type={policy}", "--dataset.root={root}/nan_data",
                                               f"--output_dir={{root}}/o_nan_{policy}"], 2,
       "observation.state holds NaN or inf", []) for policy in ("bc", "vins")],
    ("train-nan-stats", "train", ["--policy.type=vins", "--dataset.root={root}/nan_stats", "--output_dir={root}/o12"],
     2, "holds NaN or inf in observation.state's mean", []),
    # --set values typed by the config's fields, refused before any rollout.
    ("evaluate-set-bool-not-a-bool", "evaluate", ["--policy.path={C}", "--set", "use_bc_prior=maybe", "--output_dir",
                                                  "{root}/e13"], 2, "use_bc_prior takes bool", []),
    ("evaluate-set-int-not-a-number", "evaluate", ["--policy.path={C}", "--set", "n_candidates=abc", "--output_dir",
                                                   "{root}/e14"], 2, "n_candidates takes int", []),
    ("evaluate-set-int-fractional", "evaluate", ["--policy.path={C}", "--set", "n_candidates=2.5", "--output_dir",
                                                 "{root}/e15"], 2, "n_candidates takes int", []),
    ("evaluate-set-unknown-action-dim", "evaluate", ["--policy.path={C}", "--set", "search_action_names=[yaw]",
                                                     "--output_dir", "{root}/e16"], 2,
     "search_action_names must be a non-empty subset of ['dx', 'dy', 'dz', 'gripper']", []),
    ("replay-push-policy-on-pick", "replay", ["--policy.path={C}", "--env", "pick", "--seed", "0", "--out",
                                              "{root}/r5.rrd"], 2, "the policy was trained on FetchPush-v4", []),
    ("diagnose-push-policy-on-pick", "diagnose", ["--policy.path={C}", "--dataset.root={pick}"], 2,
     "the policy was trained on FetchPush-v4", ["pick"]),
    ("train-rl-push-policy-on-pick", "train_rl", ["--policy.path={C}", "--env", "pick", "--output_dir", "{root}/rl8"],
     2, "the policy was trained on FetchPush-v4", []),
    # Outputs that cannot be written, found before any work.
    ("train-300-character-name", "train", ["--policy.type=bc", "--dataset.root={D}", "--output_dir={long}"], 2,
     "a file name has at most 255", []),
    ("make-demos-300-character-name", "make_demos", ["--env", "reach", "--n", "2", "--out", "{long}"], 2,
     "a file name has at most 255", []),
    ("make-demos-out-in-proc", "make_demos", ["--env", "reach", "--n", "2", "--out", "/proc/vins_demos"], 2,
     "cannot be written", []),
    ("replay-out-in-proc", "replay", ["--policy.path={C}", "--env", "push", "--seed", "1", "--out", "/proc/x.rrd"], 2,
     "cannot be written", []),
    ("train-rl-output-in-proc", "train_rl", ["--policy.path={C}", "--env", "push", "--output_dir", "/proc/vins_rl"], 2,
     "cannot be written", []),
    ("train-rlpd-odd-batch", "train_rlpd", ["--dataset.root={D}", "--batch_size", "33", "--output_dir", "{root}/rp1"], 2,
     "--batch_size must be even (half demonstrations, half online)", []),
    ("train-rlpd-subsample-above-critics", "train_rlpd", ["--dataset.root={D}", "--num_subsample_critics", "11",
                                                          "--output_dir", "{root}/rp2"], 2,
     "must be at most --num_critics (10)", []),
    ("train-rlpd-demos-of-another-task", "train_rlpd", ["--dataset.root={D}", "--env", "pick", "--output_dir",
                                                        "{root}/rp3"], 2, "not FetchPickAndPlace-v4", ["D"]),
    ("train-rlpd-no-dataset", "train_rlpd", ["--dataset.root={root}/nope", "--output_dir", "{root}/rp4"], 2,
     "is not a LeRobot dataset", []),
    ("diagnose-json-exists", "diagnose", ["--policy.path={C}", "--dataset.root={D}", "--json", "{report}"], 2,
     "pass --overwrite", ["report"]),
]


def run_in_process(name: str, args: list[str], monkeypatch, capsys) -> tuple[int, str]:
    """The CLI's main() with `args`, in this process (no interpreter and torch start per case): its exit code
    and stderr. An exception it does not turn into an exit code propagates, failing the test as a traceback would."""
    import logging
    import signal

    main = pipeline(name).main
    monkeypatch.setattr(sys, "argv", [f"{name}.py", *args])
    handlers, signals = list(logging.root.handlers), {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = main() if name == "train" else main(args)  # train.py reads sys.argv, as LeRobot's parser does
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 0 if e.code is None else 1
    finally:
        logging.root.handlers[:] = handlers  # a handler bound to this test's captured stderr must not outlive it
        for sig, handler in signals.items():
            signal.signal(sig, handler)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_hostile_input_is_refused_in_one_line_and_nothing_changes(world, case, monkeypatch, capsys):
    _, name, args, code, words, unchanged = case
    places = {k: str(v) for k, v in world.items()}
    args = [a.format(**places) for a in args]
    before = {k: digest(world[k]) for k in unchanged}
    outputs = [a for flag, a in zip(args, args[1:], strict=False) if flag in ("--output_dir", "--out")]
    outputs += [a.split("=", 1)[1] for a in args if a.startswith("--output_dir=")]
    existed = {out: os.path.lexists(out) for out in outputs}
    monkeypatch.chdir(world["root"])
    returncode, stderr = run_in_process(name, args, monkeypatch, capsys)
    assert returncode == code, stderr[-2000:]
    last = stderr.strip().splitlines()[-1]
    assert words in last and "Traceback" not in stderr, stderr[-2000:]
    assert {k: digest(world[k]) for k in unchanged} == before
    for out in outputs:
        assert existed[out] or not os.path.lexists(out), out  # a refused run leaves no output folder behind


def _wait_for(path: Path, timeout: float = 300) -> None:
    import time

    deadline = time.time() + timeout
    while not path.exists() and time.time() < deadline:
        time.sleep(0.2)
    assert path.exists(), f"{path} never appeared"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["train", "evaluate", "replay", "reproduce", "train_rl"])
def test_ctrl_c_ends_in_one_line_even_from_a_background_job(world, tmp_path, name):
    import signal
    import time

    if name == "reproduce":  # a pool of workers, each in a long job: they stop too, the run does not wait on them
        args, started = (["--out", str(tmp_path / "s"), "--quick", "--datasets", "push:3", "--regimes", "clean",
                          "--steps", "100000", "--eval_freq", "0", "--perturb_seeds", "0", "--demo_counts",
                          "--workers", "2"], tmp_path / "s/runs/push_3_clean/vins")
    elif name == "train":
        # 300 checkpoints of 3 MB: within the disk space train.py checks for before the first step
        args, started = (["--policy.type=vins", f"--dataset.root={world['D']}", f"--output_dir={tmp_path / 'o'}",
                          "--steps=300", "--save_freq=1", "--eval_freq=0"], tmp_path / "o/checkpoints/000001")
    elif name == "train_rl":
        args, started = ([f"--policy.path={world['C']}", "--env", "push", "--env_steps", "1000000", "--n_collect",
                          "100", "--n_inner", "10", "--batch_size", "32", "--eval_freq", "1000000", "--eval.n_episodes",
                          "2", "--n_envs", "2", "--output_dir", str(tmp_path / "rl")], tmp_path / "rl/learning_curve.csv")
    elif name == "evaluate":
        args, started = ([f"--policy.path={world['C']}", "--eval.n_episodes", "5000", "--workers", "1", "--output_dir",
                          str(tmp_path / "e")], tmp_path / ".e.lock")  # held while it runs; e appears at the commit
    else:
        args, started = ([f"--policy.path={world['C']}", "--env", "push", "--seed", *map(str, range(200)),
                          "--value_map", "--value_map_every", "1", "--out", str(tmp_path / "r.rrd")],
                         tmp_path / "r_rollout_seed_0_t000.png")
    # A background job of a non-interactive shell starts with SIGINT ignored.
    proc = subprocess.Popen(cli(name) + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    _wait_for(started)
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    # multiprocessing's resource tracker is a process of its own: on a loaded machine its warning about a semaphore
    # may land after our last line; every line of ours ends with the interrupted one.
    ours = [line for line in err.strip().splitlines() if "resource_tracker" not in line]
    assert ours[-1].startswith("interrupted: ") and "Traceback" not in err
    deadline = time.time() + 20  # the pool's resource tracker exits a moment after its parent
    while [pid for pid in children if Path(f"/proc/{pid}").exists()] and time.time() < deadline:
        time.sleep(0.2)
    assert not [pid for pid in children if Path(f"/proc/{pid}").exists()], "a worker outlived the interrupted run"
    if name == "replay":
        assert not (tmp_path / "r.rrd").exists() and not list(tmp_path.glob("*.png"))
    if name == "evaluate":
        assert not (tmp_path / "e/summary.json").exists()


@pytest.mark.slow
def test_a_training_killed_while_it_saves_leaves_only_complete_checkpoints(world, tmp_path):
    import time

    from vins_lerobot.checkpoints import check_checkpoint, check_resumable

    out = tmp_path / "o"
    proc = subprocess.Popen(cli("train") + ["--policy.type=vins", f"--dataset.root={world['D']}", f"--output_dir={out}",
                                            "--steps=300", "--save_freq=1", "--eval_freq=0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(out / "checkpoints/000003")
    time.sleep(1.3)  # a save every step: SIGKILL lands in the middle of one
    proc.kill()
    proc.wait(timeout=60)
    steps = sorted(p for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    files = {step.name: sorted(str(f.relative_to(step)) for f in step.rglob("*") if f.is_file()) for step in steps}
    assert len(steps) >= 3 and len({tuple(v) for v in files.values()}) == 1, files  # every one whole
    for step in steps:
        check_checkpoint(step / "pretrained_model")
        check_resumable(step)
    assert (out / "checkpoints/last").resolve() in [s.resolve() for s in steps]


@pytest.mark.slow
def test_make_demos_refuses_to_replace_the_folder_it_runs_in_before_any_work(world, tmp_path):
    inside = tmp_path / "dataset"
    shutil.copytree(world["D"], inside)
    before = digest(inside)
    result = subprocess.run(cli("make_demos") + ["--env", "push", "--n", "2", "--out", ".", "--overwrite"],
                            capture_output=True, text=True, timeout=600, cwd=inside)
    assert result.returncode == 2 and "is the current folder or holds it" in result.stderr.strip().splitlines()[-1]
    assert digest(inside) == before and sorted(p.name for p in tmp_path.iterdir()) == ["dataset"]


@pytest.mark.slow
def test_a_valid_250_character_name_is_written_in_full(tmp_path):
    """The hidden temporary sibling of a long name must not push it past the 255-character limit."""
    from vins_lerobot.atomic import write_text

    out = tmp_path / ("d" * 250)
    result = subprocess.run(cli("make_demos") + ["--env", "reach", "--n", "1", "--out", str(out), "--no_progress"],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert (out / "meta" / "info.json").is_file() and [p.name for p in tmp_path.iterdir()] == [out.name]
    write_text(tmp_path / ("r" * 250 + ".md"), "x")
    assert (tmp_path / ("r" * 250 + ".md")).read_text() == "x"



@pytest.mark.slow
def test_stock_lerobot_train_refuses_a_dataset_without_stats_instead_of_training_unnormalised(world, tmp_path):
    out = tmp_path / "stock"
    run = subprocess.run([str(Path(sys.executable).with_name("lerobot-train")), "--policy.type=bc",
                          "--dataset.repo_id=local/no_stats", f"--dataset.root={world['root'] / 'no_stats'}",
                          f"--output_dir={out}", "--steps=2", "--batch_size=8", "--num_workers=0", "--eval_freq=0",
                          "--wandb.enable=false"], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert run.returncode != 0
    assert "has no statistics for observation.state" in run.stderr.strip().splitlines()[-1], run.stderr[-2000:]
    assert not (out / "checkpoints").exists()


# Two runs into one output, and kills inside a commit: every writing stage holds a lock on its output for the whole
# run, and commits a multi-file result in renames that the next start-up completes or undoes.

@pytest.mark.slow
@pytest.mark.parametrize("name", ["train", "evaluate"])
def test_a_second_run_into_the_same_output_is_refused_while_the_first_writes(world, tmp_path, name):
    import signal

    out = tmp_path / "o"
    if name == "train":
        first = ["--policy.type=vins", f"--dataset.root={world['D']}", f"--output_dir={out}", "--steps=100000",
                 "--save_freq=50", "--eval_freq=0"]
        second = ["--policy.type=bc", f"--dataset.root={world['D']}", f"--output_dir={out}", "--steps=20",
                  "--eval_freq=0"]
    else:
        first = [f"--policy.path={world['C']}", "--eval.n_episodes", "5000", "--workers", "1", "--output_dir", str(out),
                 "--no_progress"]
        second = [f"--policy.path={world['C']}", "--eval.n_episodes", "1", "--output_dir", str(out), "--no_progress"]
    proc = subprocess.Popen(cli(name) + first, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    try:
        _wait_for(tmp_path / ".o.lock")
        result = subprocess.run(cli(name) + second, capture_output=True, text=True, timeout=600, cwd=tmp_path)
        assert proc.poll() is None, "the first run ended before the second started; the test proves nothing"
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    assert result.returncode == 2, result.stderr[-2000:]
    assert f"another run (pid {proc.pid}) is writing" in result.stderr.strip().splitlines()[-1], result.stderr[-2000:]
    assert proc.returncode == 143 and err.strip().splitlines()[-1].startswith("interrupted: ")
    if name == "train":  # every checkpoint there is the first run's
        configs = [json.loads(p.read_text())["type"] for p in out.glob("checkpoints/*/pretrained_model/config.json")]
        assert set(configs) <= {"vins"}
    else:
        assert not (out / "summary.json").exists()
    assert not (tmp_path / ".o.lock").exists()


def _killed_at(commit_step: int, module: str, run) -> None:
    """Run `run()` in a forked child that dies (os._exit, no cleanup: as SIGKILL) just before the commit_step-th
    step of `replace_folder` in `module` (1: old folder aside, 2: new folder in, 3: old copy deleted)."""
    import importlib

    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            target = importlib.import_module(module)
            real_replace, real_rename, real_rmtree, steps = target.replace_folder, os.rename, shutil.rmtree, [0]

            def step(real):
                def wrapped(*args, **kwargs):
                    steps[0] += 1
                    if steps[0] == commit_step:
                        os._exit(137)
                    return real(*args, **kwargs)
                return wrapped

            def replace_folder(new, dest):
                os.rename, shutil.rmtree = step(real_rename), step(real_rmtree)
                real_replace(new, dest)

            target.replace_folder = replace_folder
            run()
        finally:
            os._exit(1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 137, "the commit finished before the kill point"


@pytest.mark.slow
@pytest.mark.parametrize("commit_step", [1, 2, 3])
def test_an_evaluation_killed_inside_its_commit_leaves_the_old_result_or_the_new_never_a_mix(
        world, tmp_path, monkeypatch, capsys, commit_step):
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate

    out = tmp_path / "e"
    evaluate(EvalRequest(policy_path=world["C"], n_episodes=2, workers=1, out_dir=out), progress=False)
    _killed_at(commit_step, "vins_lerobot.eval.evaluate", lambda: evaluate(
        EvalRequest(policy_path=world["C"], n_episodes=1, workers=1, out_dir=out), progress=False))
    # The next run on that folder puts it right first (here one that is then refused: no --overwrite).
    code, err = run_in_process("evaluate", [f"--policy.path={world['C']}", "--eval.n_episodes", "1",
                                            "--output_dir", str(out)], monkeypatch, capsys)
    assert code == 2 and "holds an earlier result" in err.strip().splitlines()[-1]
    expected = {1: 2, 2: 2, 3: 1}[commit_step]  # the old result until the new one is in place
    summary = json.loads((out / "summary.json").read_text())
    records = (out / "records.jsonl").read_text().splitlines()
    assert summary["n_episodes"] == len(records) == expected
    assert ("restored" in err) == (commit_step == 2) and (commit_step == 2 or "removed" in err)  # and says which
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e"]


@pytest.mark.slow
def test_a_sigterm_inside_a_commit_waits_for_it_and_says_the_result_is_in(world, tmp_path):
    import signal

    out, err_file = tmp_path / "e", tmp_path / "stderr"
    args = [f"--policy.path={world['C']}", "--eval.n_episodes", "1", "--workers", "1", "--output_dir", str(out),
            "--no_progress", "--overwrite"]
    code = _run_cli_in_child("evaluate", args, err_file, ("vins_lerobot.eval.evaluate", signal.SIGTERM))
    assert code == 143 and err_file.read_text().strip().splitlines()[-1].startswith(
        "interrupted: the result was committed first")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_episodes"] == len((out / "records.jsonl").read_text().splitlines()) == 1


@pytest.mark.parametrize("signum", [15, 2])
def test_a_signal_inside_a_commit_waits_for_it_while_other_threads_run(tmp_path, signum):
    # A progress bar's or a pool's thread blocks no signal, so the kernel may hand it the signal: held all the same.
    from vins_lerobot.data.check import require_complete_dataset
    from vins_lerobot.data.demos import DemoConfig, make_demos

    out, err_file = tmp_path / "d", tmp_path / "stderr"
    make_demos(DemoConfig(task="reach", n=1, out=out), progress=False)
    code = _run_cli_in_child("make_demos", ["--env", "reach", "--n", "2", "--out", str(out), "--overwrite",
                                            "--no_progress"], err_file, ("vins_lerobot.data.writer", signum),
                             other_thread=True, committed="nothing was written at the output path", depth=2)
    assert code == 128 + signum, err_file.read_text()[-2000:]
    assert err_file.read_text().strip().splitlines()[-1] == f"interrupted: the result was committed first: {out}"
    assert json.loads((require_complete_dataset(out) / "meta/info.json").read_text())["total_episodes"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "stderr"]  # no copy of the old one left aside


def _run_cli_in_child(name: str, args: list[str], err_file: Path, signal_in_commit: tuple[str, int],
                      other_thread: bool = False, committed: str = "no result was written", depth: int = 1):
    """A pipeline under run_cli in a forked child whose stderr goes to `err_file`, sending itself a signal between
    the two renames of `replace_folder` in the given module (with another thread running, where asked: the kernel
    then hands it the signal); its exit code."""
    import importlib
    import importlib.util
    import threading
    import time

    pid = os.fork()
    if pid == 0:
        try:
            if other_thread:
                threading.Thread(target=time.sleep, args=(600,), daemon=True).start()
            sys.stderr = open(err_file, "w", buffering=1)  # noqa: SIM115  (the child ends in os._exit)
            module, signum = signal_in_commit
            target = importlib.import_module(module)
            real_replace, real_rename, renames = target.replace_folder, os.rename, [0]

            def rename(*a):
                renames[0] += 1
                real_rename(*a)
                if renames[0] == 1:
                    os.kill(os.getpid(), signum)  # held until the commit is done

            def replace_folder(new, dest):
                os.rename = rename
                real_replace(new, dest)

            target.replace_folder = replace_folder
            spec = importlib.util.spec_from_file_location(f"child_{name}", ROOT / "pipelines" / f"{name}.py")
            pipeline = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(pipeline)
            from vins_lerobot.cli import committed_or, run_cli

            sys.argv = [name, *args]
            run_cli(lambda: pipeline.main(args), committed_or(committed, pipeline._committed, depth))
        finally:
            os._exit(1)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


@pytest.mark.parametrize("commit_step", [1, 2, 3])
def test_make_demos_killed_inside_its_commit_leaves_the_old_dataset_or_the_new(tmp_path, monkeypatch, capsys,
                                                                                 commit_step):
    from vins_lerobot.data.check import require_complete_dataset
    from vins_lerobot.data.demos import DemoConfig, make_demos

    out = tmp_path / "d"
    make_demos(DemoConfig(task="reach", n=1, out=out), progress=False)
    _killed_at(commit_step, "vins_lerobot.data.writer",
               lambda: make_demos(DemoConfig(task="reach", n=2, out=out, overwrite=True), progress=False))
    code, err = run_in_process("make_demos", ["--env", "reach", "--n", "2", "--out", str(out)], monkeypatch, capsys)
    assert code == 2 and "already exists" in err.strip().splitlines()[-1], err
    expected = {1: 1, 2: 1, 3: 2}[commit_step]
    assert json.loads((require_complete_dataset(out) / "meta/info.json").read_text())["total_episodes"] == expected
    assert ("restored" in err) == (commit_step == 2) and (commit_step == 2 or "removed" in err)  # and says which
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_a_stage_reading_a_dataset_a_killed_overwrite_left_aside_puts_it_back_first(tmp_path):
    from vins_lerobot.data.check import require_complete_dataset
    from vins_lerobot.data.demos import DemoConfig, make_demos

    out = tmp_path / "d"
    make_demos(DemoConfig(task="reach", n=1, out=out), progress=False)
    _killed_at(2, "vins_lerobot.data.writer",
               lambda: make_demos(DemoConfig(task="reach", n=2, out=out, overwrite=True), progress=False))
    assert not out.exists()
    assert json.loads((require_complete_dataset(out) / "meta/info.json").read_text())["total_episodes"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


@pytest.mark.slow
@pytest.mark.parametrize("name,delay", [("train", 0.5), ("train", 2.0), ("make_demos", 0.5), ("make_demos", 2.0)])
def test_sigterm_during_start_up_ends_in_one_line(world, tmp_path, name, delay):
    import signal
    import time

    args = (["--policy.type=vins", f"--dataset.root={world['D']}", f"--output_dir={tmp_path / 'o'}",
             "--steps=100000", "--eval_freq=0"] if name == "train"
            else ["--env", "push", "--n", "100", "--out", str(tmp_path / "o"), "--no_progress"])
    proc = subprocess.Popen(cli(name) + args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    time.sleep(delay)  # inside the imports of torch, LeRobot or MuJoCo (several seconds on one core)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    lines = err.strip().splitlines()
    if proc.returncode == -signal.SIGTERM:  # it came before the CLI installed its handler: the default, silent kill
        assert not lines, err[-2000:]
    else:  # also inside an import under redirect_stderr, or one that runs a helper process (pyGLFW's probe)
        assert proc.returncode == 143 and lines and lines[-1].startswith("interrupted: "), (proc.returncode, err[-2000:])
    assert "Traceback" not in err, err[-2000:]
    assert not list(tmp_path.iterdir()), "a run interrupted before it wrote anything left files"


def test_resume_after_a_kill_inside_lerobots_update_of_last_starts_from_the_newest_complete_checkpoint(
        world, tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    first = ["--policy.type=bc", f"--dataset.root={world['D']}", f"--output_dir={out}", "--steps=6", "--save_freq=2",
             "--eval_freq=0", "--batch_size=16"]
    code, err = run_in_process("train", first, monkeypatch, capsys)
    assert code == 0, err[-2000:]
    (out / "checkpoints/last").unlink()  # LeRobot's update: unlink, then link; the kill landed between the two
    (out / "checkpoints/000006/training_state/rng_state.safetensors").unlink()  # and the newest save was cut short
    code, err = run_in_process("train", first, monkeypatch, capsys)  # the original command: pointed to --resume
    assert code == 2 and "pass --resume=true" in err.strip().splitlines()[-1]
    code, err = run_in_process("train", ["--resume=true", f"--output_dir={out}", "--steps=8"], monkeypatch, capsys)
    assert code == 0, err[-2000:]
    assert "resuming from 000004, the newest complete checkpoint" in err
    assert os.readlink(out / "checkpoints/last") == "000008"
    assert json.loads((out / "checkpoints/last/training_state/training_step.json").read_text())["step"] == 8


def test_make_demos_overwrite_through_a_link_replaces_the_folder_it_points_to_and_keeps_the_link(
        tmp_path, monkeypatch, capsys):
    from vins_lerobot.data.demos import DemoConfig, make_demos

    real = make_demos(DemoConfig(task="reach", n=1, out=tmp_path / "real"), progress=False).out
    (tmp_path / "link").symlink_to("real")
    code, err = run_in_process("make_demos", ["--env", "reach", "--n", "2", "--out", str(tmp_path / "link"),
                                              "--overwrite", "--no_progress"], monkeypatch, capsys)
    assert code == 0, err[-2000:]
    assert os.readlink(tmp_path / "link") == "real"
    assert json.loads((real / "meta/info.json").read_text())["total_episodes"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


@pytest.mark.parametrize("name", ["make_demos", "train", "evaluate"])
def test_a_disk_too_full_for_the_output_is_refused_before_the_work_leaving_nothing(world, tmp_path, monkeypatch,
                                                                                     capsys, name):
    # A full disk still takes an empty probe file: the size of what the stage will write is checked instead.
    import vins_lerobot.disk

    monkeypatch.setattr(vins_lerobot.disk, "free_bytes", lambda path: 1000)
    out = tmp_path / "out" / "o"
    args = {"make_demos": ["--env", "push", "--n", "3", "--out", str(out), "--no_progress"],
            "train": ["--policy.type=vins", f"--dataset.root={world['D']}", f"--output_dir={out}", "--steps=4",
                      "--eval_freq=0"],
            "evaluate": [f"--policy.path={world['C']}", "--eval.n_episodes", "2", "--output_dir", str(out),
                         "--no_progress"]}[name]
    code, err = run_in_process(name, args, monkeypatch, capsys)
    last = err.strip().splitlines()[-1]
    assert code == 2 and f"at {out}, but only 1.0 kB is free there" in last and "free some space" in last, err[-2000:]
    assert not (tmp_path / "out").exists(), "a refused run left files"


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.05, 0.1, 0.3])
def test_a_sigterm_just_after_the_output_folder_appears_leaves_none_and_says_no_checkpoint(world, tmp_path, delay):
    import signal
    import time

    out = tmp_path / "o"
    proc = subprocess.Popen(cli("train") + ["--policy.type=vins", f"--dataset.root={world['D']}", f"--output_dir={out}",
                                            "--steps=100000", "--eval_freq=0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    while not out.exists() and proc.poll() is None:
        time.sleep(0.002)
    time.sleep(delay)  # inside the probe of --output_dir, or the imports and checks after it
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143 and err.strip().splitlines()[-1] == "interrupted: no checkpoint was written", err[-2000:]
    assert not list(tmp_path.iterdir()), "an interrupted run that wrote no checkpoint left its folder"
