"""Disk space: what a stage will write is checked against the free space before the work, where its size is known,
and a disk that fills up on the way ends the stage in one line naming the path and its free space, not a traceback
(what was being written is removed by `atomic.writing`, so nothing half-written is left), and a path that cannot
be written is refused before the work."""

from __future__ import annotations

import errno
import os
from pathlib import Path

FULL_ERRNOS = {errno.ENOSPC, errno.EDQUOT}
FULL_TEXTS = ("no space left on device", "os error 28", "disk quota exceeded")  # safetensors' and pyarrow's wording


class NoSpace(OSError):
    """Too little free space for what a stage will write; the message names the path, both sizes and the fix."""


def free_bytes(path: Path) -> int:
    """The bytes an unprivileged writer may still use on the filesystem of `path` (or of its nearest existing parent)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


def size_text(n: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n:.0f} bytes"


def check_space(path: Path, needed: float, what: str, flag: str) -> None:
    """Refuse, before any work, a stage whose output at `path` needs more than the free space there."""
    free = free_bytes(path)
    if needed > free:
        raise NoSpace(f"{what} needs about {size_text(needed)} at {path}, but only {size_text(free)} is free there:"
                      f" free some space or choose another {flag}")


def is_disk_full(e: BaseException | None) -> bool:
    """Whether an exception (or one it was raised from) is a full disk or an exhausted quota."""
    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in FULL_ERRNOS:
            return True
        if any(t in str(e).lower() for t in FULL_TEXTS):
            return True
        e = e.__cause__ or e.__context__
    return False


def disk_full_line(e: BaseException, path: Path | None) -> str:
    """One line for a disk that filled up while a stage wrote `path` (the exception's own file where it names one)."""
    where = path or (Path(e.filename) if isinstance(e, OSError) and e.filename else Path.cwd())
    return (f"the disk filled up while writing {where} ({size_text(free_bytes(where))} free there now): free some"
            " space or write elsewhere, then rerun")


# Paths a stage will write: checked before any work, so a refused run leaves nothing behind.

NAME_MAX = 255  # the longest file name most filesystems take


def name_too_long(path: Path) -> str | None:
    """Why `path` has a name no file may have (a part longer than NAME_MAX bytes), or None."""
    for part in Path(path).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            return f"a name in it is {len(os.fsencode(part))} bytes long; a file name has at most {NAME_MAX}"
    return None


def unwritable(path: Path) -> str | None:
    """Why `path` could not be written (the OS's reason), or None: found by writing and removing a hidden file
    beside it, before any work; the folders made for it are removed too, so a refused run leaves none."""
    import tempfile

    if reason := name_too_long(path):
        return reason
    parent = Path(os.path.abspath(path)).parent
    made = missing_folders(parent)
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        return e.strerror or e.__class__.__name__
    finally:
        remove_empty(made)
    return None


def remove_if_empty(folder: Path) -> None:
    """Delete `folder` if it holds folders only (no file, no link): what a run that wrote nothing leaves."""
    import shutil

    folder = Path(folder)
    if name_too_long(folder):
        return
    if folder.is_dir() and not folder.is_symlink() and all(p.is_dir() and not p.is_symlink() for p in folder.rglob("*")):
        shutil.rmtree(folder, ignore_errors=True)


def missing_folders(folder: Path) -> list[Path]:
    """`folder` and its ancestors that do not exist yet, deepest first."""
    missing = []
    while not os.path.lexists(folder) and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def remove_empty(folders: list[Path]) -> None:
    """Remove the folders `missing_folders` listed, deepest first, up to the first the run wrote into."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:  # not empty (the run wrote there), or gone
            return
