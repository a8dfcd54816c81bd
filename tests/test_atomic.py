"""Commits (write beside, then rename: a reader never sees a half-written file or folder) and the output lock."""

import pytest

from tests.pipeline_modules import pipeline
from vins_lerobot.atomic import write_text, writing, writing_folder


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_partial(tmp_path):
    target = tmp_path / "summary.json"
    write_text(target, "old")
    with pytest.raises(RuntimeError), writing(target) as partial:
        partial.write_text("half")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_folder_is_replaced_whole(tmp_path):
    target = tmp_path / "020000"
    (target / "old").mkdir(parents=True)
    with writing_folder(target) as partial:
        (partial / "pretrained_model").mkdir(parents=True)
        (partial / "pretrained_model" / "model.safetensors").write_bytes(b"w")
    assert [p.name for p in target.iterdir()] == ["pretrained_model"]
    assert [p.name for p in tmp_path.iterdir()] == ["020000"]


def test_a_lock_is_held_once_a_process_refuses_another_and_leaves_nothing_behind(tmp_path):
    import os

    from vins_lerobot import locks

    def in_child(forget: bool) -> int:
        """A forked child trying the lock: as the holder's worker (it shares the lock), or, forgetting what the
        parent holds, as a process of its own would."""
        pid = os.fork()
        if pid == 0:
            if forget:
                locks._held.clear()
                locks._taken_by.clear()
            try:
                with locks.exclusive(out, "--out"):
                    os._exit(0)
            except locks.Busy as e:
                os._exit(3 if f"another run (pid {os.getppid()}) is writing" in str(e) else 4)
            os._exit(5)
        return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])

    out = tmp_path / "new" / "deeper" / "out"  # the folders above it are made for the lock
    with locks.exclusive(out, "--out"), locks.exclusive(out, "--out"):  # a stage inside a stage: taken again
        assert in_child(forget=False) == 0 and in_child(forget=True) == 3
    assert list(tmp_path.iterdir()) == []  # no lock file, and no folder the run made and left empty


def test_a_waiting_lock_takes_over_when_the_holder_ends(tmp_path):
    import os
    import time

    from vins_lerobot import locks

    out, started = tmp_path / "run", tmp_path / "started"
    pid = os.fork()
    if pid == 0:  # a process of its own holding the lock for half a second
        locks._held.clear()
        locks._taken_by.clear()
        with locks.exclusive(out, "--out"):
            started.touch()
            time.sleep(0.5)
            (tmp_path / "first").touch()
        os._exit(0)
    while not started.exists():
        time.sleep(0.01)
    with pytest.raises(locks.Busy):
        with locks.exclusive(out, "--out"):
            pass
    with locks.exclusive(out, "--out", wait=True):  # waits for the holder, then holds it
        assert (tmp_path / "first").exists()
    os.waitpid(pid, 0)


def test_no_run_writes_into_the_filesystem_root_or_replaces_the_folder_it_runs_in(tmp_path, monkeypatch):
    from pathlib import Path

    from vins_lerobot.eval.evaluate import EvalError
    from vins_lerobot.locks import Busy, exclusive

    with pytest.raises(Busy, match="^--output_dir=/ is the filesystem root, which no run writes into"):
        with exclusive(Path("/"), "--output_dir"):
            pass
    cli = pipeline("evaluate")
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "sub")
    for out in (Path("."), tmp_path):  # the folder it runs in, or one holding it
        with pytest.raises(EvalError, match="holds the folder this command runs in"):
            cli.check_out_dir(out, overwrite=False, n_episodes=1)
    cli.check_out_dir(Path("eval"), overwrite=False, n_episodes=1)
