"""Commits: what the project writes appears whole or not at all.

A file is written to a new hidden file beside it (`tempfile.mkstemp`) and renamed over it (`os.replace`): a reader
never sees it half-written, and an interrupted write leaves the previous file as it was. A folder (a dataset, a
checkpoint, an evaluation's output) is replaced in renames that `recover` completes or undoes after a kill. Each stage
holds `locks.exclusive(output)` while it writes."""

from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from vins_lerobot.disk import NAME_MAX


def fitting(name: str, extra: int) -> str:
    """`name`, or a shortened one unique to it (a hash in place of its tail), so that `extra` more characters
    still make a valid file name: a valid long target name never fails for its hidden sibling's sake."""
    if len(name) + extra <= NAME_MAX:
        return name
    import hashlib

    tag = "~" + hashlib.sha1(name.encode()).hexdigest()[:10]
    return name[: NAME_MAX - extra - len(tag)] + tag


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)


UMASK = os.umask(0o022)  # read once, at import (setting it is process-wide): then put back as it was
os.umask(UMASK)
TEMP_ROOM = len("..") + 8 + len(".partial")  # what the temporary name adds: two dots, 8 random characters, the tag


@contextlib.contextmanager
def writing(path: Path) -> Iterator[Path]:
    """A new hidden file beside `path` (its own name: two writers never share one) to write `path` into: renamed
    over `path` when the block ends, removed if it raises, so `path` is never seen half-written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temp = tempfile.mkstemp(dir=path.parent, prefix=f".{fitting(path.stem, TEMP_ROOM + len(path.suffix))}.",
                                suffix=f".partial{path.suffix}")  # the suffix last: savefig reads the format from it
    os.fchmod(fd, 0o666 & ~UMASK)  # mkstemp makes it private; a committed file gets the mode any new file gets
    os.close(fd)
    temp = Path(temp)
    try:
        yield temp
        os.replace(temp, path)
    finally:
        _remove(temp)  # nothing is left after the rename


@contextlib.contextmanager
def writing_folder(path: Path) -> Iterator[Path]:
    """The hidden folder to write the folder `path` (a checkpoint, a dataset) into, made by the caller: moved into place whole
    (`replace_folder`) when the block ends, removed if it raises; one a killed run left is removed by the next."""
    path = Path(path)
    partial = sibling(path, ".partial")
    _remove(partial)
    partial.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield partial
        replace_folder(partial, path)
    finally:
        _remove(partial)


TAG_ROOM = 24  # the longest tag after a hidden sibling's name: ".replaced-" and a pid


def sibling(path: Path, tag: str) -> Path:
    """`dir/.<name><tag>`, hidden beside `path`; a long name is shortened the same way whatever the tag, so one
    glob finds every sibling of a kind."""
    path = Path(path)
    return path.with_name(f".{fitting(path.name, 1 + TAG_ROOM)}{tag}")


REPLACED_TAG = ".replaced-"
PARTIAL_TAG = ".partial-"


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait until the block ends: a commit of several renames is never cut short by them (a
    SIGKILL can be, and `recover` puts that right). In the main thread the handlers are swapped for ones that only
    note the signal, which is raised again after the block: the kernel may hand a process's signal to any of its
    threads (a progress bar's, a pool's), so masking the main thread alone does not hold it back."""
    held = (signal.SIGINT, signal.SIGTERM)
    if threading.current_thread() is not threading.main_thread():  # only the main thread may set handlers
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        return
    caught: list[int] = []
    handlers = {s: h for s in held if (h := signal.getsignal(s)) is not None}  # None: a handler set outside Python
    for s in handlers:
        signal.signal(s, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
        for s in dict.fromkeys(caught):
            signal.raise_signal(s)


def replace_folder(new: Path, target: Path) -> None:
    """Move the folder `new` to `target`, replacing the folder there: the old one is renamed aside first and
    deleted after, so a kill between the renames leaves it whole beside `target`, for `recover` to put back."""
    backup = sibling(target, f"{REPLACED_TAG}{os.getpid()}")
    with signals_held():  # the old copy's deletion too: a signal held back is raised as the block ends
        if target.exists():
            os.rename(target, backup)
        os.rename(new, target)
        shutil.rmtree(backup, ignore_errors=True)


def recover(path: Path) -> str | None:
    """Put right what a killed `replace_folder(..., path)` left (call it holding `exclusive(path)`): the previous
    folder back where nothing took its place, else its copy removed. What was done, in a line, or None."""
    path = Path(os.path.abspath(path))
    if not path.parent.is_dir():
        return None
    notes = []
    partials = sorted(path.parent.glob(glob.escape(sibling(path, PARTIAL_TAG).name) + "*"))
    for partial in partials:
        _remove(partial)
    if partials:
        notes.append(f"removed {partials[0].name}, the unfinished output of a run that was killed")
    backups = sorted(path.parent.glob(glob.escape(sibling(path, REPLACED_TAG).name) + "*"))
    if backups and not os.path.lexists(path):
        os.rename(backups[-1], path)
        notes.append(f"restored {path} from {backups[-1].name}, where a run killed while replacing it had left it")
        backups = backups[:-1]
    for backup in backups:
        _remove(backup)
    if backups:
        notes.append(f"removed {backups[0].name}, the previous {path.name} that a run killed after replacing it left")
    return "; ".join(notes) or None


def write_text(path: Path, text: str) -> None:
    with writing(path) as partial:
        partial.write_text(text)


def write_json(path: Path, data, indent: int | None = 1) -> None:
    write_text(path, json.dumps(data, indent=indent) + "\n")


def point_symlink(link: Path, target: str) -> None:
    """Make `link` point to `target` (relative), replacing any previous link in one rename."""
    with writing(link) as partial:
        partial.unlink()  # the name is ours (mkstemp's); the link takes it
        partial.symlink_to(target)


