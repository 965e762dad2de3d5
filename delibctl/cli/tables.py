"""Tables on the terminal that are readable at any width, in a pipe and in a log.

A value (a number with its interval, a status, a count: a cell of at most VALUE_CELL
characters) is never wrapped: a column of values is as wide as its widest cell. Prose (a claim,
its evidence, a long name) wraps at spaces, its column at least as wide as its longest word,
so no number or name is ever cut. Headers wrap at spaces. When even that does not fit (80
columns, a table of many columns), the table is drawn one block per row instead: the row's
first cell, then ``column: value`` lines. The width is the terminal's, or $COLUMNS, or 80 when
the output is not a terminal (what a pipe or a log shows without wrapping).
"""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import typer

from delibctl.report.page import VALUE_CHARS as VALUE_CELL  # report.html keeps the same cells whole

NON_TTY_WIDTH = 80
# VALUE_CELL: a cell this long or shorter is a value, drawn on one line ("199,494 (196,392-202,596)" is 25).


def output_width(err: bool = False) -> int:
    stream = sys.stderr if err else sys.stdout
    raw = os.environ.get("COLUMNS", "").strip()
    if raw.isdigit() and int(raw) >= 20:
        return int(raw)
    if stream.isatty():
        return shutil.get_terminal_size((NON_TTY_WIDTH, 24)).columns
    return NON_TTY_WIDTH


def _longest_word(text: str) -> int:
    return max((len(w) for w in text.split()), default=0)


def value_columns(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> list[bool]:
    """Whether each column holds values (every cell at most VALUE_CELL long), never wrapped."""
    return [all(len(r[i]) <= VALUE_CELL for r in rows) for i in range(len(columns))]


def _needs(columns: Sequence[str], rows: Sequence[Sequence[str]]) -> list[int]:
    """Each column's least width: a value column's widest cell, a prose column's longest word
    (and the header's longest word: a header wraps at spaces)."""
    values = value_columns(columns, rows)
    return [max([_longest_word(c)] + [len(r[i]) if values[i] else _longest_word(r[i]) for r in rows])
            for i, c in enumerate(columns)]


def fits(columns: Sequence[str], rows: Sequence[Sequence[str]], width: int) -> bool:
    """Whether the table fits ``width`` with every column at its least width (rich's table
    without its outer edge: one space of padding each side of a cell, a rule between)."""
    return sum(_needs(columns, rows)) + 3 * len(columns) - 1 <= width


def widths(columns: Sequence[str], rows: Sequence[Sequence[str]], width: int) -> list[int]:
    """Each column's width: its least width, plus a share of the room left in proportion to
    how much wider its longest cell (or header) is; never more than that cell needs."""
    need = _needs(columns, rows)
    natural = [max([len(c)] + [len(r[i]) for r in rows]) for i, c in enumerate(columns)]
    room = width - (sum(need) + 3 * len(columns) - 1)
    want = [n - m for n, m in zip(natural, need)]
    if room >= sum(want):
        return natural
    out = [m + (room * w) // max(1, sum(want)) for m, w in zip(need, want)]
    return out


def _table(title: str, columns: Sequence[str], rows: Sequence[Sequence[str]], caption: str | None,
           width: int) -> Any:
    from rich.table import Table

    # No outer edge: two columns more for the cells at 80 columns. Widths are set here, each
    # at least its column's longest word or widest value, so rich wraps prose at spaces and
    # never folds a number.
    table = Table(title=title, caption=caption, caption_justify="left", show_edge=False)
    for col, w in zip(columns, widths(columns, rows, width)):
        table.add_column(col, overflow="fold", width=w)
    for row in rows:
        table.add_row(*row)
    return table


def show_table(title: str, columns: Sequence[str], rows: Iterable[Sequence[str]], caption: str | None = None,
               *, err: bool = False, width: int | None = None) -> None:
    """Print ``rows`` (strings, one per column) under ``title``, as columns or as blocks, and
    ``caption`` (what the table's words and counts mean) under it."""
    rows = [tuple(map(str, r)) for r in rows]
    width = output_width(err) if width is None else width
    if fits(columns, rows, width):
        from rich.console import Console

        Console(width=width, stderr=err, highlight=False, soft_wrap=False).print(_table(title, columns, rows, caption, width))
        return
    import textwrap

    lines = [title, "-" * min(len(title), width)]
    label = min(max((len(c) for c in columns[1:]), default=0), width // 2)
    for row in rows:
        first = row[0] if row else ""
        lines += textwrap.wrap(first, width, break_long_words=False, break_on_hyphens=False) or [""]
        for col, cell in zip(columns[1:], row[1:]):
            if cell:  # wrapped at spaces only: a number or a name is never split
                head = f"  {col.ljust(label)}  "
                body = textwrap.wrap(cell, max(20, width - len(head)), break_long_words=False, break_on_hyphens=False)
                lines.append(head + body[0])
                lines += [" " * len(head) + more for more in body[1:]]
    if caption:
        lines += textwrap.wrap(caption, width, break_long_words=False, break_on_hyphens=False)
    typer.echo("\n".join(lines), err=err)


def show_labelled(title: str, columns: Sequence[str], rows: Sequence[Sequence[str]], column: int,
                  label: Callable[[int], str], caption: str | None = None) -> None:
    """A table whose ``column`` holds problem classes by index: each with its label beside it
    (``12 far/fast/no-wall/object/towards``) when the table fits the width that way, else the
    indices alone and, under the table, each class's label once."""
    labelled = [[*r[:column], f"{r[column]} {label(int(r[column]))}", *r[column + 1:]] for r in rows]
    width = output_width()
    wide = fits(columns, labelled, width)
    show_table(title, columns, labelled if wide else rows, caption, width=width)
    if not wide and rows:
        seen = sorted({int(r[column]) for r in rows})
        typer.echo("\n".join(["classes:", *(f"  {k:3d} {label(k)}" for k in seen)]))
