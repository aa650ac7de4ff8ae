"""Markdown tables: the one writer behind every table the tools print or save."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def row(cells: Sequence[str]) -> str:
    """One table row: ``| a | b |``; an empty cell is ``| |``."""
    return "|" + "|".join(f" {cell} " if cell else " " for cell in cells) + "|"


def table(headers: Sequence[str], rows: Iterable[Sequence[str]] = (), align: str = "") -> list[str]:
    """The lines of a markdown table: the header row, the alignment row, then ``rows``.

    Args:
        headers: the column headings.
        rows: the cells of each row, already formatted, as many as ``headers``.
        align: one letter a column, ``l`` (left, ``---``) or ``r`` (right, ``---:``);
            columns it does not reach are left-aligned.
    """
    marks = [("---:" if letter == "r" else "---") for letter in align.ljust(len(headers), "l")]
    return [row(headers), "|" + "|".join(marks) + "|", *(row(cells) for cells in rows)]
