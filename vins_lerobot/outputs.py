"""Charts and CSV tables, each committed whole (`atomic.writing`)."""

from __future__ import annotations

from pathlib import Path

from vins_lerobot.atomic import write_text, writing


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure (and close it)."""
    import matplotlib.pyplot as plt

    try:
        with writing(path) as partial:
            fig.savefig(partial, dpi=dpi)
    finally:
        plt.close(fig)

def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows of dicts as CSV, the header the union of their keys in first-seen order."""
    import csv
    import io

    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, out.getvalue())
