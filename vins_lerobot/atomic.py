"""Write to a hidden sibling, then rename into place: a reader never sees a half-written file, and an
interrupted write leaves the previous file as it was. Every file the project writes goes through here."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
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
            shutil.rmtree(path)
        os.replace(partial, path)
    finally:
        _remove(partial)  # nothing is left after the rename


def name_too_long(path: Path) -> str | None:
    """Why `path` has a name no file may have (a part longer than NAME_MAX bytes), or None."""
    for part in Path(path).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            return f"a name in it is {len(os.fsencode(part))} bytes long; a file name has at most {NAME_MAX}"
    return None


def unwritable(path: Path) -> str | None:
    """Why `path` could not be written (the OS's reason), or None: found by writing and removing its hidden
    sibling, before any work."""
    if reason := name_too_long(path):
        return reason
    partial = partial_path(path)
    try:
        partial.parent.mkdir(parents=True, exist_ok=True)
        partial.write_text("")
        partial.unlink()
    except OSError as e:
        return e.strerror or e.__class__.__name__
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
