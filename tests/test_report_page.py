"""report.html from report.md: converted, not pasted; one file with its pictures inside."""

from __future__ import annotations

import base64

import pytest

from delibctl.report.page import markdown_html

PIXEL = base64.b64decode(  # a 1 x 1 PNG
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg=="
)


def test_markdown_becomes_lists_tables_code_and_embedded_figures(tmp_path):
    (tmp_path / "f.png").write_bytes(PIXEL)
    md = ("# study `s<1>`\n\n- one `x`\n- two\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
          "![Figure 1: a caption](f.png)\n\n```json\n{\"k\": 1}\n```\n")
    page = markdown_html(md, tmp_path, "study s<1>")
    assert "<h1>study <code>s&lt;1&gt;</code></h1>" in page
    assert "<ul>\n<li>one <code>x</code></li>" in page
    assert "<table>" in page and "<th>a</th>" in page and "<td>2</td>" in page
    assert '<pre><code class="language-json">{&quot;k&quot;: 1}' in page
    assert f'src="data:image/png;base64,{base64.b64encode(PIXEL).decode()}"' in page
    assert '<span class="caption">Figure 1: a caption</span>' in page
    assert "<title>study s&lt;1&gt;</title>" in page and "<style>" in page


def test_raw_html_in_the_markdown_is_shown_as_text(tmp_path):
    page = markdown_html("a study named <script>alert(1)</script>\n", tmp_path, "t")
    assert "<script>" not in page and "&lt;script&gt;" in page


def test_a_missing_figure_is_an_error_not_a_broken_picture(tmp_path):
    with pytest.raises(ValueError, match="missing"):
        markdown_html("![gone](gone.png)\n", tmp_path, "t")
