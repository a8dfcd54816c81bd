"""The study's markdown tables, written by pandas (tabulate's pipe format)."""

from __future__ import annotations


def markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    """The lines of a pipe table of `rows` under `header`, each cell's text as given (no number parsing)."""
    import pandas as pd

    frame = pd.DataFrame(rows, columns=header)
    return frame.to_markdown(index=False, tablefmt="pipe", disable_numparse=True).splitlines()
