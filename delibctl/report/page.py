"""report.html: report.md converted by markdown-it-py (CommonMark with tables), its figures
embedded as data URIs so that the page is one self-contained file.

The page is made in two steps: :func:`markdown_page` renders the markdown with a slot for each
figure, and :meth:`Page.html` fills the slots from the figure files. A report renders its page
while its figures are still being drawn, and embeds them once they are written.
"""

from __future__ import annotations

import base64
import html
import mimetypes
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# Small and plain: the tables are the report's substance, so they get borders and room.
CSS = """
body { font-family: system-ui, sans-serif; max-width: 72em; margin: 2em auto; padding: 0 1em; line-height: 1.45;
       color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #eee; }
td.value { white-space: nowrap; }
tbody tr:nth-child(even) { background: #f8f8f8; }
code { background: #f2f2f2; padding: 0 0.2em; border-radius: 3px; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; }
pre code { background: none; padding: 0; }
img { max-width: min(100%, 960px); height: auto; display: block; margin: 1em auto 0; }
.caption { display: block; font-size: 0.9em; color: #555; margin: 0.3em auto 1.5em; max-width: 960px;
           text-align: center; }
blockquote { margin: 1em 0; padding: 0.4em 1.2em; border: 1px solid #8aa4c8; border-left-width: 6px;
             border-radius: 4px; background: #f2f6fb; }
blockquote table { background: #fff; }
h2, h3 { scroll-margin-top: 0.5em; }
"""


# Where a figure's data URI goes. markdown-it replaces every NUL of its input (CommonMark's rule
# for insecure characters), so a NUL in the rendered body can only be a slot's.
_SLOT = "\0figure\0"


@dataclass(frozen=True, slots=True)
class Page:
    """A rendered report.html whose figures are still to be read: ``parts`` is the page's text
    around its figures (one more part than ``figures``, the files its images show, in order)."""

    parts: tuple[str, ...]
    figures: tuple[str, ...]

    def html(self, folder: Path) -> str:
        """The page with each figure, a file in ``folder``, embedded (a missing one is an
        error, not a broken picture)."""
        out = [self.parts[0]]
        for name, part in zip(self.figures, self.parts[1:]):
            path = folder / name
            if not path.is_file():
                raise ValueError(f"report figure {path} is missing")
            out += [data_uri(path), part]
        return "".join(out)


def markdown_page(md: str, title: str) -> Page:
    """The page of ``md``, titled ``title``, its images left to fill (:meth:`Page.html`). Raw
    HTML in ``md`` is shown as text: study names and config values are the user's, never markup."""
    from markdown_it import MarkdownIt

    parser = MarkdownIt("commonmark", {"html": False}).enable("table")
    parser.add_render_rule("image", _figure)
    parser.add_render_rule("heading_open", _heading)
    env: dict[str, Any] = {"headings": [], "figures": []}
    parts = values_unwrapped(parser.render(md, env)).split(_SLOT)
    parts[0] = (f"<!doctype html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title>\n"
                f"<style>{CSS}</style></head>\n<body>\n{parts[0]}")
    parts[-1] += "</body></html>\n"
    return Page(tuple(parts), tuple(env["figures"]))


def markdown_html(md: str, folder: Path, title: str) -> str:
    """The page of ``md`` (:func:`markdown_page`) with its images, files in ``folder``, embedded."""
    return markdown_page(md, title).html(folder)


# A cell this short is a value (a number with its interval, a verdict): never broken over two lines,
# the terminal's rule too (cli/tables.py); longer text (claims, evidence) wraps at spaces.
VALUE_CHARS = 30


def values_unwrapped(body: str) -> str:
    """``body`` with its short table cells marked ``value`` (the CSS keeps them on one line)."""
    return re.sub(rf"<td>([^<]{{1,{VALUE_CHARS}}})</td>", r'<td class="value">\1</td>', body)


def _heading(self: Any, tokens: Sequence[Any], idx: int, options: Any, env: dict[str, Any]) -> str:
    """A heading with its anchor (markdown.anchors: the ids the table of contents links to)."""
    from delibctl.report.markdown import anchors

    inline = tokens[idx + 1]
    env["headings"].append(inline.content if inline.type == "inline" else "")
    tokens[idx].attrSet("id", anchors(env["headings"])[-1])
    return str(self.renderToken(tokens, idx, options, env))


def data_uri(path: Path) -> str:
    kind = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    return f"data:{kind};base64,{base64.b64encode(path.read_bytes()).decode()}"


def _figure(self: Any, tokens: Sequence[Any], idx: int, options: Any, env: dict[str, Any]) -> str:
    """An image as the picture itself (a slot for its data URI) with its alt text as a caption under it."""
    token = tokens[idx]
    env["figures"].append(str(token.attrGet("src")))
    token.attrSet("src", _SLOT)
    caption = self.renderInlineAsText(token.children or [], options, env)
    return f"{self.image(tokens, idx, options, env)}<span class=\"caption\">{html.escape(caption)}</span>"
