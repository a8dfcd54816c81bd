"""make_demos as a user runs it: bad input, existing outputs, interruption, video, lerobot-dataset-viz."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "pipelines" / "make_demos.py"


def run_cli(*args, **kwargs):
    return subprocess.run([sys.executable, str(SCRIPT), "--no_progress", *args], capture_output=True,
                          text=True, cwd=kwargs.pop("cwd", ROOT), **kwargs)


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        (["--n", "0"], "--n"),
        (["--n", "-3"], "--n"),
        (["--env", "stack"], "--env"),
        (["--noise", "-0.1"], "--noise"),
        (["--noise", "nan"], "--noise"),
    ],
)
def test_bad_arguments_exit_2_and_write_nothing(tmp_path, args, message):
    out = tmp_path / "d"
    result = run_cli("--out", str(out), *args)
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert "error:" in lines[-1] and message in lines[-1]
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_existing_output_is_kept_unless_overwrite(tmp_path):
    out = tmp_path / "d"
    assert run_cli("--env", "reach", "--n", "2", "--out", str(out)).returncode == 0
    before = (out / "data/chunk-000/file-000.parquet").read_bytes()
    refused = run_cli("--env", "reach", "--n", "3", "--out", str(out))
    assert refused.returncode == 2 and "--overwrite" in refused.stderr
    assert (out / "data/chunk-000/file-000.parquet").read_bytes() == before
    replaced = run_cli("--env", "reach", "--n", "3", "--out", str(out), "--overwrite")
    assert replaced.returncode == 0, replaced.stderr
    assert LeRobotDataset("local/d", root=out).num_episodes == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


@pytest.mark.slow
def test_cli_reports_success_and_path(tmp_path):
    out = tmp_path / "d"
    result = run_cli("--env", "pick", "--n", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "expert success 100.0% at the last step" in result.stdout
    assert "from 2 attempts" in result.stdout and str(out) in result.stdout


@pytest.mark.slow
def test_failing_expert_exits_with_a_message(tmp_path):
    result = run_cli("--env", "push", "--n", "3", "--noise", "5", "--out", str(tmp_path / "d"))
    assert result.returncode == 1
    assert "Lower --noise" in result.stderr.strip().splitlines()[-1]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_interrupted_run_leaves_no_dataset_and_next_run_works(tmp_path, sig):
    out = tmp_path / "d"
    proc = subprocess.Popen([sys.executable, str(SCRIPT), "--n", "2000", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not any(tmp_path.glob(".d.partial-*")) and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)  # well inside the rollouts
    proc.send_signal(sig)
    proc.communicate(timeout=120)
    assert proc.returncode != 0
    assert not out.exists()
    if sig != signal.SIGKILL:  # a caught signal cleans up on the way out
        assert list(tmp_path.iterdir()) == []
    result = run_cli("--env", "reach", "--n", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]  # a killed run's leftovers are cleared


@pytest.mark.slow
def test_video_dataset_loads_with_frames(tmp_path):
    out = tmp_path / "v"
    result = run_cli("--env", "reach", "--n", "2", "--video", "--out", str(out),
                     env={**os.environ, "MUJOCO_GL": "egl"})
    assert result.returncode == 0, result.stderr[-2000:]
    ds = LeRobotDataset("local/v", root=out)
    assert ds.meta.video_keys == ["observation.images.front"]
    frame = ds[60]["observation.images.front"]
    assert frame.shape == (3, 128, 128) and 0 <= float(frame.min()) and float(frame.max()) <= 1
    assert float(frame.std()) > 0.01  # a rendered scene, not a blank image


@pytest.mark.slow
def test_lerobot_dataset_viz_reads_our_dataset(push_demos, tmp_path):
    viz = Path(sys.executable).with_name("lerobot-dataset-viz")
    result = subprocess.run(
        [str(viz), "--repo-id", f"local/{push_demos.out.name}", "--root", str(push_demos.out),
         "--episode-index", "0", "--save", "1", "--output-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    recordings = list(tmp_path.glob("*.rrd"))
    assert len(recordings) == 1 and recordings[0].stat().st_size > 10_000


@pytest.mark.slow
def test_a_second_writer_to_the_same_out_is_refused_while_the_first_runs(tmp_path):
    from vins_lerobot.locks import exclusive

    out = tmp_path / "d"
    with exclusive(out, "--out"):  # a live writer holds the lock: this test process
        second = run_cli("--env", "reach", "--n", "2", "--out", str(out), "--overwrite")
        assert (tmp_path / ".d.lock").read_text() == str(os.getpid())
    assert second.returncode == 2 and f"another run (pid {os.getpid()})" in second.stderr.strip().splitlines()[-1]
    assert not out.exists() and not (tmp_path / ".d.lock").exists()


@pytest.mark.slow
def test_a_lock_left_by_a_killed_run_is_taken_over(tmp_path):
    out = tmp_path / "d"
    (tmp_path / ".d.lock").write_text("999999")  # no such process
    result = run_cli("--env", "reach", "--n", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr[-2000:]
    assert not (tmp_path / ".d.lock").exists()
