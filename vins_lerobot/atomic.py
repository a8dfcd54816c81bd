"""Write to a hidden sibling, then rename into place: a reader never sees a half-written file, and an
interrupted write leaves the previous file as it was. Every file the project writes goes through here."""

from __future__ import annotations

import json
import os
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


def unwritable(path: Path) -> str | None:
    """Why `path` could not be written (the OS's reason), or None: found by writing and removing its hidden
    sibling, before any work."""
    partial = partial_path(path)
    try:
        partial.parent.mkdir(parents=True, exist_ok=True)
        partial.write_text("")
        partial.unlink()
    except OSError as e:
        return e.strerror or e.__class__.__name__
    return None


def write_text(path: Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = partial_path(path)
    partial.write_text(text)
    os.replace(partial, path)


def write_json(path: Path, data, indent: int | None = 1) -> None:
    write_text(path, json.dumps(data, indent=indent) + "\n")


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure (and close it)."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = partial_path(path)
    fig.savefig(partial, dpi=dpi)
    plt.close(fig)
    os.replace(partial, path)


def point_symlink(link: Path, target: str) -> None:
    """Make `link` point to `target` (relative), replacing any previous link in one rename."""
    link = Path(link)
    partial = link.with_name(f".{link.name}.partial")
    partial.unlink(missing_ok=True)
    partial.symlink_to(target)
    os.replace(partial, link)


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows of dicts as CSV, the header the union of their keys in first-seen order."""
    import csv
    import io

    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, out.getvalue())
