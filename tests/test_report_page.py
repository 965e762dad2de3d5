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
    assert '<h1 id="study-s1">study <code>s&lt;1&gt;</code></h1>' in page
    assert "<ul>\n<li>one <code>x</code></li>" in page
    assert "<table>" in page and "<th>a</th>" in page and "<td class=\"value\">2</td>" in page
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


def test_the_page_is_made_before_its_figures_exist_and_embeds_them_once_written(tmp_path):
    from delibctl.report.page import markdown_page

    md = "# s\n\n![one](a.png)\n\ntext with a NUL \0 of the user's\n\n![two](b.png)\n"
    page = markdown_page(md, "t\0itle")  # no figure file yet: a report renders while they are drawn
    assert page.figures == ("a.png", "b.png") and len(page.parts) == 3  # the user's NUL is no slot
    (tmp_path / "a.png").write_bytes(PIXEL)
    with pytest.raises(ValueError, match="b.png is missing"):
        page.html(tmp_path)
    (tmp_path / "b.png").write_bytes(PIXEL[::-1])
    html = page.html(tmp_path)
    assert html == markdown_html(md, tmp_path, "t\0itle")  # as the one-step page
    uri = f"data:image/png;base64,{base64.b64encode(PIXEL).decode()}"
    assert html.index(uri) < html.index(base64.b64encode(PIXEL[::-1]).decode()) and "\0figure" not in html


def test_the_table_of_contents_links_every_section_to_its_heading(tmp_path):
    from html.parser import HTMLParser

    from delibctl.report.markdown import with_contents

    md = ("# study\n\nintro\n\n## Experiment 2 (Figures 11 and 12)\n\ntext\n\n### Replicate 1: `a` (seed 5)\n\n"
          "## The paper's claims\n\n```toml\n# not a heading\n```\n\n## Config\n\n## Config\n")
    full = with_contents(md)
    assert full.index("## Contents") < full.index("## Experiment 2") and full.index("intro") < full.index("## Contents")
    assert "- [Experiment 2 (Figures 11 and 12)](#experiment-2-figures-11-and-12)" in full
    assert "  - [Replicate 1: `a` (seed 5)](#replicate-1-a-seed-5)" in full
    assert "(#config)" in full and "(#config-1)" in full and "not a heading" not in full.split("## Experiment")[0]

    class Links(HTMLParser):
        ids: list = []
        hrefs: list = []

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if "id" in a:
                self.ids.append(a["id"])
            if tag == "a" and a.get("href", "").startswith("#"):
                self.hrefs.append(a["href"][1:])

    page = Links()
    page.feed(markdown_html(full, tmp_path, "t"))
    assert len(page.hrefs) == 5 and set(page.hrefs) <= set(page.ids)
    assert len(page.ids) == len(set(page.ids))
    assert with_contents("# t\n\n## one\n\n## two\n") == "# t\n\n## one\n\n## two\n"  # too short for one


@pytest.mark.parametrize("changes", [{}, {"experiment": {"seed": 5, "selectors": ["coordinated", "random"]},
                                          "learning": {"alpha": 0.2}, "world": {"players": 3}}])
def test_the_config_section_is_the_toml_of_the_settings_that_differ(changes):
    import tomllib

    from delibctl.config import DEFAULT, changed_settings, from_mapping
    from delibctl.report.markdown import config_md

    stored = DEFAULT.to_dict()
    for section, values in changes.items():
        stored[section].update(values)
    text = "\n".join(config_md(stored))
    assert changed_settings(stored) == changes
    if not changes:
        assert "```" not in text and "at its default" in text
        return
    block = text.split("```toml\n", 1)[1].split("\n```", 1)[0]
    assert tomllib.loads(block) == changes
    assert from_mapping(tomllib.loads(block)).to_dict() == stored  # --config reads it back as the study's config
    assert changed_settings({**stored, "gone": {"x": 1}, "learning": {**stored["learning"], "new": 1}}) == {
        **changes, "gone": {"x": 1}, "learning": {"alpha": 0.2, "new": 1}}  # unknown settings count as changed


def write(folder, figures: list[str]) -> object:
    from delibctl.report.files import write_report_folder

    for name in figures:
        (folder / name).write_bytes(PIXEL)
    md = "# r\n\n" + "".join(f"![{n}]({n})\n\n" for n in figures)
    return write_report_folder(folder, {"k": 1}, md, "r")


def test_a_reused_folder_keeps_only_the_current_reports_files_and_the_users(tmp_path):
    import json

    from delibctl.report.files import MANIFEST, folder_note, written_before

    (tmp_path / "notes.txt").write_text("mine")
    first = write(tmp_path, ["a.png", "b.png"])
    assert first.removed == () and first.left == ("notes.txt",)
    assert set(json.loads((tmp_path / MANIFEST).read_text())["files"]) == {"a.png", "b.png", "summary.json",
                                                                          "report.md", "report.html"}
    before = written_before(tmp_path)
    second = write(tmp_path, ["b.png", "c.png"])
    assert second.removed == ("a.png",) and not (tmp_path / "a.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["b.png", "c.png", "notes.txt", "summary.json", "report.md", "report.html", MANIFEST])
    note = folder_note(tmp_path, before)
    assert "removed 1 file of the previous report there (a.png)" in note and "left 1 file it did not write (notes.txt)" in note


def test_a_manifest_never_deletes_beyond_its_folder_or_what_it_did_not_write(tmp_path):
    import json

    from delibctl.report.files import MANIFEST

    folder = tmp_path / "rep"
    folder.mkdir()
    (tmp_path / "outside.txt").write_text("keep")
    (folder / "sub").mkdir()
    (folder / "sub" / "inner.txt").write_text("keep")
    (folder / "mine.png").write_text("keep")
    hostile = ["../outside.txt", "sub/inner.txt", str(tmp_path / "outside.txt"), "sub", "..", "", MANIFEST, 3]
    (folder / MANIFEST).write_text(json.dumps({"files": hostile}))
    changes = write(folder, ["a.png"])
    assert changes.removed == ()
    assert (tmp_path / "outside.txt").exists() and (folder / "sub" / "inner.txt").exists() and (folder / "mine.png").exists()
    assert set(changes.left) == {"mine.png", "sub"}
    (folder / MANIFEST).write_text("not json")
    assert write(folder, ["a.png"]).removed == ()  # an unreadable manifest removes nothing


def test_short_cells_stay_on_one_line_and_long_text_wraps(tmp_path) -> None:
    from delibctl.report.page import VALUE_CHARS, markdown_html

    long = "coordinated 69.4% vs quantitative 59.0%, 20 paired runs"
    md = f"| selector | reasoning ms | evidence |\n|---|---|---|\n| coordinated | 34,294 (33,009-35,579) | {long} |\n"
    page = markdown_html(md, tmp_path, "t")
    assert '<td class="value">34,294 (33,009-35,579)</td>' in page and '<td class="value">coordinated</td>' in page
    assert f"<td>{long}</td>" in page and len(long) > VALUE_CHARS  # evidence wraps
    assert "td.value { white-space: nowrap; }" in page
