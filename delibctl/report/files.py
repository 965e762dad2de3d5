"""Writing a report folder: its figures as PNGs, and summary.json, report.md and report.html,
and a manifest of the files the report wrote, so that the next report into the same folder
removes those of this one it does not write again (and never a file it did not write)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from delibctl.report.markdown import with_contents
from delibctl.report.page import Page, markdown_page

MANIFEST = "manifest.json"
PAGES = ("summary.json", "report.md", "report.html")


@dataclass(frozen=True, slots=True)
class FolderChanges:
    """What writing a report did to its folder besides writing: the previous report's files
    it removed, and the files it left that no report wrote (the user's)."""

    removed: tuple[str, ...]
    left: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class ReportPages:
    """summary.json, report.md and report.html made but not written; report.html's figures are
    read when it is written (:meth:`Page.html`), so the pages can be made while they are drawn."""

    summary_json: str
    md: str
    page: Page


def report_pages(summary: dict[str, Any], md: str, title: str) -> ReportPages:
    """The pages of a report: ``summary``, ``md`` with a table of contents, and the page of that
    markdown titled ``title``."""
    md = with_contents(md)
    return ReportPages(json.dumps(summary, indent=2, sort_keys=True, default=str), md, markdown_page(md, title))


def write_pages(out: Path, pages: ReportPages) -> FolderChanges:
    """summary.json, report.md and report.html (its figures, files in ``out``, embedded) into
    ``out``; then the manifest, and the previous report's leftovers removed."""
    (out / "summary.json").write_text(pages.summary_json, encoding="utf-8")
    (out / "report.md").write_text(pages.md, encoding="utf-8")
    (out / "report.html").write_text(pages.page.html(out), encoding="utf-8")
    return replace_manifest(out, [*pages.page.figures, *PAGES])


def write_report_folder(out: Path, summary: dict[str, Any], md: str, title: str) -> FolderChanges:
    """summary.json, report.md and report.html (the markdown, with a table of contents, as a page
    titled ``title``) into ``out``; then the manifest, and the previous report's leftovers removed."""
    return write_pages(out, report_pages(summary, md, title))


def written_before(out: Path) -> list[str]:
    """The files the manifest in ``out`` says a report wrote (none if it has no readable one);
    only plain names of files in ``out`` itself, whatever the manifest says."""
    try:
        data = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        names = data["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    if not isinstance(names, list):
        return []
    return [n for n in names if isinstance(n, str) and _plain_name(n)]


def _plain_name(name: str) -> bool:
    return name not in ("", ".", "..", MANIFEST) and "/" not in name and "\\" not in name and "\0" not in name


def replace_manifest(out: Path, files: list[str]) -> FolderChanges:
    """Record ``files`` as this report's, remove the regular files the previous manifest listed
    that are not among them, and say what else the folder holds."""
    current = list(dict.fromkeys(files))
    removed = []
    for name in written_before(out):
        path = out / name
        if name not in current and path.is_file() and not path.is_symlink():
            path.unlink()
            removed.append(name)
    manifest = {"written_by": "delibctl report", "files": current}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return FolderChanges(tuple(removed), tuple(foreign_files(out)))


def foreign_files(out: Path) -> list[str]:
    """What ``out`` holds that its report's manifest does not list: files no report wrote there
    (or one from before manifests), which a report never removes."""
    mine = {*written_before(out), MANIFEST}
    return sorted(p.name for p in out.iterdir() if p.name not in mine)


def folder_note(out: Path, before: list[str]) -> str:
    """One line on what writing a report did to ``out`` besides writing (``before``: the files
    its manifest listed first), or "" when there is nothing to say."""
    now = set(written_before(out))
    removed = [n for n in before if n not in now and not (out / n).exists()]
    left = foreign_files(out)
    parts = []
    if removed:
        parts.append(f"removed {len(removed)} file{'s' * (len(removed) != 1)} of the previous report there "
                     f"({', '.join(removed)})")
    if left:
        shown = ", ".join(left[:5]) + (f" and {len(left) - 5} more" if len(left) > 5 else "")
        parts.append(f"left {len(left)} file{'s' * (len(left) != 1)} it did not write ({shown})")
    return "; ".join(parts)
