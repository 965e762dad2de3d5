"""Writing a report folder: its figures as PNGs, and summary.json, report.md and report.html."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from delibctl.report.figures import DPI
from delibctl.report.page import markdown_html


def save_png(fig: Any, path: Path) -> None:
    """A figure as a PNG at the report's resolution."""
    fig.savefig(path, format="png", dpi=DPI)


def write_report_folder(out: Path, summary: dict[str, Any], md: str, title: str) -> None:
    """summary.json, report.md and report.html (the markdown as a page titled ``title``) into ``out``."""
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True, default=str), encoding="utf-8")
    (out / "report.md").write_text(md, encoding="utf-8")
    (out / "report.html").write_text(markdown_html(md, out, title), encoding="utf-8")
