"""One run writes an output at a time: every writing stage holds `exclusive(output)` for as long as it writes.

The lock is a `filelock.FileLock` (flock) on a hidden `.<name>.lock` beside the output: the kernel drops a killed
holder's lock, so none goes stale. The file holds the holder's pid, which a refused run names, and is removed when
the holder is done, so a finished run leaves nothing beside its output."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from filelock import FileLock, Timeout

from vins_lerobot.atomic import recover, sibling
from vins_lerobot.disk import missing_folders, name_too_long, remove_empty


class Busy(FileExistsError):
    """Another live process holds the output; the message names it."""


class NoOutputHere(Busy):
    """The output path is one no run may write (the filesystem root): refused as a busy one is, in one line."""


_held: dict[str, int] = {}  # lock file -> depth: a process (or a worker it forked) takes its own lock again
_taken_by: dict[str, int] = {}  # lock file -> the pid that took it (a forked worker inherits the parent's)


def drop_locks() -> None:
    """Remove the lock files this process took, for an exit that skips `finally` blocks (os._exit)."""
    for lock, pid in list(_taken_by.items()):
        if pid == os.getpid():
            with contextlib.suppress(OSError):
                os.unlink(lock)


@contextlib.contextmanager
def exclusive(path: Path, flag: str, what: str | None = None, wait: bool = False) -> Iterator[None]:
    """Hold the lock on `path` for the block. A second run is refused with a `Busy` naming its holder's pid (with
    `wait`, it waits for the first to finish). Where no file can be made beside `path` there is no lock (nor
    anything to protect: the stage's own check that it can write refuses it)."""
    if not Path(os.path.abspath(path)).name:
        raise NoOutputHere(f"{flag}={path} is the filesystem root, which no run writes into: choose a folder")
    lock = sibling(Path(os.path.abspath(path)), ".lock")  # abspath: "." has a name
    key = str(lock)
    if key in _held:
        _held[key] += 1
        try:
            yield
        finally:
            _held[key] -= 1
        return
    made = missing_folders(lock.parent)  # made for the lock: removed with it where the run wrote nothing there
    held = _acquire(lock, what or str(path), flag, wait, made)
    if held is None:
        yield
        return
    _held[key], _taken_by[key] = 1, os.getpid()
    try:
        yield
    finally:
        del _held[key], _taken_by[key]
        with contextlib.suppress(OSError):
            os.unlink(lock)  # while still locked: a waiting run finds the file gone and locks a new one
        held.release()
        remove_empty(made)


def _acquire(lock: Path, what: str, flag: str, wait: bool, made: list[Path]) -> FileLock | None:
    """The lock taken (its file holding this pid), None where no lock file can be made, or `Busy`."""
    file_lock = FileLock(lock, fallback_to_soft=False)  # flock only: a soft lock would outlive a killed holder
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        os.close(os.open(lock, os.O_RDWR | os.O_CREAT, 0o644))  # can one be made here (FileLock waits where not)
        file_lock.acquire(timeout=-1 if wait else 0)
    except Timeout:
        remove_empty(made)
        try:
            holder = lock.read_text(errors="replace").strip()
        except OSError:
            holder = ""
        pid = f" (pid {holder})" if holder.isdigit() else ""
        raise Busy(f"another run{pid} is writing {what}; wait for it to finish or choose another {flag}") from None
    except OSError:
        remove_empty(made)
        return None
    with contextlib.suppress(OSError):  # a full disk: the lock holds without the pid, and the stage says why
        lock.write_text(str(os.getpid()))
    return file_lock


@contextlib.contextmanager
def taken_over(path: Path, flag: str) -> Iterator[None]:
    """`exclusive(path)`, with what a run killed mid-commit left there put right first (and said on stderr)."""
    with exclusive(path, flag):
        if not name_too_long(path) and (note := recover(path)):
            print(note, file=sys.stderr)
        yield
