"""Reading the study's markdown tables back in tests: rows as cells, whatever the column padding."""


def rows(markdown: str) -> list[list[str]]:
    """Every row of every pipe table in `markdown` (headers too, not the rule under them), as stripped cells."""
    return [[c.strip() for c in line.strip()[1:-1].split("|")] for line in markdown.splitlines()
            if line.startswith("|") and not set(line.strip()) <= set("|:- ")]


def has_row(markdown: str, *cells: str) -> bool:
    """Some row of `markdown`'s tables starts with `cells`."""
    return any(r[:len(cells)] == list(cells) for r in rows(markdown))


def has_cell(markdown: str, *choices: str) -> bool:
    """Some cell of `markdown`'s tables is one of `choices`."""
    return any(c in choices for r in rows(markdown) for c in r)
