"""Write to a hidden sibling, then rename into place: a reader never sees a half-written file, and an
interrupted write leaves the previous file as it was. Every file the project writes goes through here."""

from __future__ import annotations

import json
import os
from pathlib import Path


def partial_path(path: Path) -> Path:
    """`dir/.name.partial<suffix>`: beside the target (same filesystem, so the rename is atomic), hidden."""
    path = Path(path)
    return path.with_name(f".{path.stem}.partial{path.suffix}")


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
