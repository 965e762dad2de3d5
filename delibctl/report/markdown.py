"""The markdown pieces every report is made of: tables, the cells they hold (an interval, a
time, a p-value), and the figures and config sections."""

from __future__ import annotations

import math
import re
from typing import Any


def md_table(columns: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    """A markdown table's lines (a "|" inside a cell would end it: said as "/")."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)] + [
        "| " + " | ".join(c.replace("|", "/") for c in r) + " |" for r in rows]


def pct_cell(iv: dict[str, float] | None) -> str:
    """A percentage's mean and 95% interval, or "-" when there is none."""
    if iv is None or not math.isfinite(iv["mean"]):
        return "-"
    return f"{iv['mean']:.1f} ({iv['low']:.1f}-{iv['high']:.1f})"


def ms_cell(iv: dict[str, float] | None) -> str:
    """A time in ms (mean and 95% interval, to the ms), or "-" when there is none."""
    if iv is None or not math.isfinite(iv["mean"]):
        return "-"
    return f"{iv['mean']:,.0f} ({iv['low']:,.0f}-{iv['high']:,.0f})"


def p_cell(p: float | None) -> str:
    """A test's p-value, or "not tested" when there was too little to test."""
    if p is None or not math.isfinite(p):
        return "not tested"
    return "< 0.001" if p < 0.001 else f"{p:.3g}"


def figure_md(name: str, caption: str) -> list[str]:
    """One figure, placed where it is read: right after the table it illustrates."""
    return [f"![{caption}]({name})", ""]


def figures_md(figures: dict[str, str]) -> list[str]:
    """Each file of ``figures`` with its caption, one after another."""
    return [line for name, caption in figures.items() for line in figure_md(name, caption)]


def config_md(config: dict[str, Any]) -> list[str]:
    """The "Config" section: the settings that differ from the defaults, as TOML that
    ``--config`` reads (`delibctl config show` prints the rest)."""
    from delibctl.config import changed_settings, sections_toml

    changed = changed_settings(config)
    lines = ["## Config", ""]
    if not changed:
        return lines + ["Every setting at its default (the paper's study, as `delibctl config show` prints it).", ""]
    return lines + ["The settings that differ from the defaults, as a config file to pass back with `--config`; "
                    "every other setting is at its default (`delibctl config show` prints them all).", "",
                    "```toml", sections_toml(changed).rstrip("\n"), "```", ""]


# A heading's anchor, as GitHub makes it for a README: so the table of contents links the same
# headings in report.md (on GitHub or in an editor) and in report.html.
_NOT_IN_SLUG = re.compile(r"[^\w\- ]")


def slug(heading: str) -> str:
    """A heading's anchor: lower case, punctuation dropped, spaces to hyphens.

    >>> slug("Experiment 2 (Figures 11 and 12)"), slug("The paper's claims")
    ('experiment-2-figures-11-and-12', 'the-papers-claims')
    """
    return _NOT_IN_SLUG.sub("", heading.strip().lower().replace("`", "")).replace(" ", "-")


def anchors(headings: list[str]) -> list[str]:
    """Each heading's anchor, a repeated one numbered (``-1``, ``-2``) as GitHub does."""
    seen: dict[str, int] = {}
    out = []
    for h in headings:
        base = slug(h)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.append(base if n == 0 else f"{base}-{n}")
    return out


def with_contents(md: str, min_sections: int = 3) -> str:
    """``md`` with a table of contents of its ``##`` sections put before the first of them
    (after the title, the intro and any headline box); a report of fewer sections has none."""
    lines = md.split("\n")
    fence = False
    headings: list[tuple[int, int, str]] = []  # (line, level, text) outside code blocks
    for i, line in enumerate(lines):
        if line.startswith("```"):
            fence = not fence
        elif not fence and line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            headings.append((i, level, line[level:].strip()))
    ids = anchors([text for _, _, text in headings])
    listed = [(level, text, anchor) for (_, level, text), anchor in zip(headings, ids) if level in (2, 3)]
    if sum(level == 2 for level, *_ in listed) < min_sections:
        return md
    toc = ["## Contents", ""] + [f"{'  ' * (level - 2)}- [{_link_text(text)}](#{anchor})" for level, text, anchor in listed]
    first = next(i for i, level, _ in headings if level == 2)
    return "\n".join(lines[:first] + toc + [""] + lines[first:])


def _link_text(heading: str) -> str:
    return heading.replace("[", "(").replace("]", ")")


def written_of(info: Any) -> dict[str, Any]:
    """What a researcher wrote of a batch or study (a StudyInfo): its tags and note, for a summary."""
    return {"tags": list(info.tag_labels), "note": info.note} if info is not None else {"tags": [], "note": None}


def written_md(summary: dict[str, Any]) -> list[str]:
    """The header's line of tags and note (`delibctl batches tag / note`); none when there are none."""
    written = summary.get("written") or {}
    parts = []
    if written.get("tags"):
        parts.append("Tags: " + ", ".join(f"`{t}`" for t in written["tags"]) + ".")
    if written.get("note"):
        parts.append("Note: " + " ".join(str(written["note"]).split()))
    return [" ".join(parts), ""] if parts else []
