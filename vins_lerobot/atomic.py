"""Write to a hidden sibling, then rename into place: a reader never sees a half-written file, and an
interrupted write leaves the previous file as it was. Every file the project writes goes through here, and every
stage holds `exclusive(output)` while it writes one."""

from __future__ import annotations

import contextlib
import fcntl
import glob
import json
import os
import shutil
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

NAME_MAX = 255  # the longest file name most filesystems take


def fitting(name: str, extra: int) -> str:
    """`name`, or a shortened one unique to it (a hash in place of its tail), so that `extra` more characters
    still make a valid file name: a valid long target name never fails for its hidden sibling's sake."""
    if len(name) + extra <= NAME_MAX:
        return name
    import hashlib

    tag = "~" + hashlib.sha1(name.encode()).hexdigest()[:10]
    return name[: NAME_MAX - extra - len(tag)] + tag


def partial_path(path: Path) -> Path:
    """`dir/.name.partial<suffix>`: beside the target (same filesystem, so the rename is atomic), hidden."""
    path = Path(path)
    return path.with_name(f".{fitting(path.stem, len('..partial') + len(path.suffix))}.partial{path.suffix}")


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.is_dir():
        shutil.rmtree(path)


@contextlib.contextmanager
def writing(path: Path) -> Iterator[Path]:
    """The hidden sibling to write `path` (a file, a folder or a link) into: renamed into place when the block
    ends, removed if it raises or is interrupted, so `path` is never seen half-written."""
    path = Path(path)
    partial = partial_path(path)
    _remove(partial)
    partial.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield partial
        if path.is_dir() and not path.is_symlink():  # a folder is replaced whole
            replace_folder(partial, path)
        else:
            os.replace(partial, path)
    finally:
        _remove(partial)  # nothing is left after the rename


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


class Busy(FileExistsError):
    """Another live process holds the output; the message names it."""


class NoOutputHere(Busy):
    """The output path is one no run may write (the filesystem root): refused as a busy one is, in one line."""


_held: dict[str, int] = {}  # lock file -> depth: a process may take its own lock again (a stage inside a stage)
_taken_by: dict[str, int] = {}  # lock file -> the pid that took it (a forked worker inherits the parent's)


def drop_locks() -> None:
    """Remove the lock files this process took, for an exit that skips `finally` blocks (os._exit)."""
    for lock, pid in list(_taken_by.items()):
        if pid == os.getpid():
            with contextlib.suppress(OSError):
                os.unlink(lock)


@contextlib.contextmanager
def exclusive(path: Path, flag: str, what: str | None = None, wait: bool = False) -> Iterator[None]:
    """One run writes `path` at a time: a lock on a hidden `.<name>.lock` beside it, holding the holder's pid. A
    second run is refused with a `Busy` naming it (with `wait`, it waits for the first to finish); the kernel drops
    a killed holder's lock, so none goes stale.
    Where no file can be made beside `path` there is no lock (nor anything to protect: the stage's own check that
    it can write refuses it)."""
    if not Path(os.path.abspath(path)).name:
        raise NoOutputHere(f"{flag}={path} is the filesystem root, which no run writes into: choose a folder")
    lock = sibling(Path(os.path.abspath(path)), ".lock")  # abspath: "." has a name
    key = os.path.abspath(lock)
    if key in _held:
        _held[key] += 1
        try:
            yield
        finally:
            _held[key] -= 1
        return
    made = _missing_folders(lock.parent)  # made for the lock: removed with it where the run wrote nothing there
    try:
        fd = _lock(lock, what or str(path), flag, wait)
    except Busy:
        _remove_empty(made)
        raise
    if fd is None:
        _remove_empty(made)
        yield
        return
    _held[key], _taken_by[key] = 1, os.getpid()
    try:
        yield
    finally:
        del _held[key], _taken_by[key]
        with contextlib.suppress(OSError):
            os.unlink(lock)  # while still locked: a waiting run finds the file gone and makes its own
        os.close(fd)
        _remove_empty(made)


@contextlib.contextmanager
def taken_over(path: Path, flag: str) -> Iterator[None]:
    """`exclusive(path)`, with what a run killed mid-commit left there put right first (and said on stderr)."""
    import sys

    with exclusive(path, flag):
        if not name_too_long(path) and (note := recover(path)):
            print(note, file=sys.stderr)
        yield


def _missing_folders(folder: Path) -> list[Path]:
    """`folder` and its ancestors that do not exist yet, deepest first."""
    missing = []
    while not os.path.lexists(folder) and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:  # not empty (the run wrote there), or gone
            return


def _lock(lock: Path, what: str, flag: str, wait: bool = False) -> int | None:
    for _ in range(10):
        try:
            lock.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip()
            os.close(fd)
            pid = f" (pid {holder})" if holder.isdigit() else ""
            raise Busy(f"another run{pid} is writing {what}; wait for it to finish or choose another {flag}") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # its holder unlinked it as we opened it: lock the file that is there now
            os.close(fd)
            continue
        os.ftruncate(fd, 0)
        with contextlib.suppress(OSError):  # a full disk: the lock holds without the pid, and the stage says why
            os.write(fd, str(os.getpid()).encode())
        return fd
    return None


def name_too_long(path: Path) -> str | None:
    """Why `path` has a name no file may have (a part longer than NAME_MAX bytes), or None."""
    for part in Path(path).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            return f"a name in it is {len(os.fsencode(part))} bytes long; a file name has at most {NAME_MAX}"
    return None


def remove_if_empty(folder: Path) -> None:
    """Delete `folder` if it holds folders only (no file, no link): what a run that wrote nothing leaves."""
    folder = Path(folder)
    if name_too_long(folder):
        return
    if folder.is_dir() and not folder.is_symlink() and all(p.is_dir() and not p.is_symlink() for p in folder.rglob("*")):
        shutil.rmtree(folder, ignore_errors=True)


def unwritable(path: Path) -> str | None:
    """Why `path` could not be written (the OS's reason), or None: found by writing and removing its hidden
    sibling, before any work; the folders made for it are removed too, so a refused run leaves none."""
    if reason := name_too_long(path):
        return reason
    partial = partial_path(path)
    made = _missing_folders(partial.parent)
    try:
        partial.parent.mkdir(parents=True, exist_ok=True)
        partial.write_text("")
        partial.unlink()
    except OSError as e:
        return e.strerror or e.__class__.__name__
    finally:
        _remove_empty(made)
    return None


def write_text(path: Path, text: str) -> None:
    with writing(path) as partial:
        partial.write_text(text)


def write_json(path: Path, data, indent: int | None = 1) -> None:
    write_text(path, json.dumps(data, indent=indent) + "\n")


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure (and close it)."""
    import matplotlib.pyplot as plt

    try:
        with writing(path) as partial:
            fig.savefig(partial, dpi=dpi)
    finally:
        plt.close(fig)


def point_symlink(link: Path, target: str) -> None:
    """Make `link` point to `target` (relative), replacing any previous link in one rename."""
    with writing(link) as partial:
        partial.symlink_to(target)


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows of dicts as CSV, the header the union of their keys in first-seen order."""
    import csv
    import io

    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, out.getvalue())
