"""`reproduce --quick` end to end in a real process, and the report drawn from its store."""

import json
import os
import sqlite3
import struct
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import cliserver
import pytest
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.report.build import DPI, FIGSIZE, FIGURES

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def delibctl(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return cliserver.run([sys.executable, "-m", "delibctl", *args], env=env, timeout=600)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    db = str(tmp_path_factory.mktemp("study") / "s.db")
    proc = delibctl("--db", db, "reproduce", "--quick", "--seed", "5", "--workers", "1", "--json")
    assert proc.returncode == 0, proc.stderr
    return db, json.loads(proc.stdout)


def test_reproduce_quick_summarises_every_selector(study):
    _, summary = study
    assert summary["study"] == "quick-s5"
    # Beside the controls (each process at its largest budget): every shallower budget of the
    # default four links.
    arms = {"qualitative@20ms", "qualitative@30ms", "qualitative@40ms", "quantitative@40ms", "quantitative@70ms",
            "quantitative@100ms"}
    assert set(summary["experiment2"]) == {"coordinated", "binary", "quantitative", "random", "qualitative", "oracle",
                                           "perfect", *arms}
    vb = summary["virtual_best"]  # the single best and the virtual best of the seven fixed arms
    assert set(vb["arms"]) == {"binary", "qualitative", "quantitative", *arms} and vb["sbs"] in vb["arms"]
    assert vb["arm_budgets"]["quantitative"] == ["quantitative", 130.0]  # the paper's control: its largest budget
    best = max(summary["experiment2"][a]["interceptions_pct"]["mean"] for a in vb["arms"])
    assert vb["sbs_pct"]["mean"] == best <= vb["vbs_pct"]["mean"]
    for s in summary["experiment2"].values():
        assert s["runs"] == 2 and s["trials"] == 10
        iv = s["interceptions_pct"]
        assert 0 <= iv["low"] <= iv["mean"] <= iv["high"] <= 100  # clipped to what can happen
        assert s["reasoning_ms_per_100"]["low"] >= 0
        assert "goals_conceded" in s and "goals_per_100" in s and "out_of_reach_share_of_failures" in s
    assert summary["experiment2"]["perfect"]["reasoning_ms_per_100"]["mean"] == 0
    assert summary["physics_steps"] > 0
    assert {c["claim"] for c in summary["claims"]} >= {"coordinated beats always-binary"}
    for c in summary["claims"]:
        assert {"holds", "verdict", "p", "estimate"} <= set(c) and isinstance(c["verdict"], str)
    assert "replicates" not in summary  # one study


def test_same_seed_same_numbers_and_no_silent_mixing(study, tmp_path):
    db, summary = study
    again = delibctl("--db", str(tmp_path / "other.db"), "reproduce", "--quick", "--seed", "5", "--workers", "1", "--json")
    assert again.returncode == 0, again.stderr
    other = json.loads(again.stdout)
    assert other["experiment2"] == summary["experiment2"]
    reused = delibctl("--db", db, "reproduce", "--quick", "--seed", "5", "--workers", "1")
    assert reused.returncode == 2 and "exists: pass --resume" in reused.stderr
    resumed = delibctl("--db", db, "reproduce", "--quick", "--seed", "5", "--resume", "--workers", "1", "--json")
    assert resumed.returncode == 0 and json.loads(resumed.stdout)["experiment2"] == summary["experiment2"]


def _default_sized(summary: dict) -> dict:
    """The quick study's summary with the default study's widest numbers in every cell (1303
    goal-bound trials of 2000, reasoning times in the hundred thousands)."""
    big = json.loads(json.dumps(summary))
    for s in big["experiment2"].values():
        s.update(interceptions_pct={"mean": 59.5, "low": 58.6, "high": 60.4}, goal_bound_trials=1303,
                 reasoning_ms_per_100={"mean": 199494.0, "low": 196392.0, "high": 202596.0},
                 goals_conceded=2903, goals_per_100={"mean": 29.0, "low": 27.9, "high": 30.1})
        s["goal_bound_interceptions_pct"] = {"mean": 58.0, "low": 56.7, "high": 59.3}
        s["failures"], s["out_of_reach_share_of_failures"] = 810, 0.19
    return big


def _values_whole(tables: list, out: str) -> list[str]:
    """The value cells (cli.tables.value_columns) of ``tables`` that no line of ``out`` holds whole."""
    from delibctl.cli.tables import value_columns

    lines = out.splitlines()
    return [cell for t in tables for row in t.rows
            for cell, value in zip(row, value_columns(t.columns, t.rows)) if value and cell
            and not any(cell in line for line in lines)]


@pytest.mark.parametrize("width", [120, 100, 80])
def test_the_study_tables_at_120_columns_keep_every_value_on_one_line(study, width, capsys):
    from delibctl.cli.tables import fits, show_table
    from delibctl.kinds.base import Table
    from delibctl.kinds.reproduce import study_tables
    from delibctl.report.subjects import TEST_COLUMNS, tests_rows

    _, summary = study
    tables = study_tables(_default_sized(summary))
    # A comparison's tests: two long subject names and a p beside each difference.
    test = {"a": "evaluate-coordinated-s1", "b": "evaluate-quantitative-s1", "a_selector": "coordinated",
            "b_selector": "quantitative", "interceptions_diff_pct": 2.02, "interceptions_p": 0.0004,
            "interceptions_diff_ci": {"low": 0.51, "high": 3.53}, "time_ratio": 0.212, "time_p": 0.0001,
            "test": "paired t (same scenes)", "paired_runs": 20}
    tables.append(Table("tests (two-sided, 5%)", TEST_COLUMNS, tests_rows({"tests": [test]})))
    for table in tables:
        show_table(*table, width=width)
    out = capsys.readouterr().out
    assert max(len(line) for line in out.splitlines()) <= width, out
    assert _values_whole(tables, out) == [], out
    if width == 120:  # drawn as columns there, not as blocks
        assert all(fits(t.columns, t.rows, 120) for t in tables)
        assert "29.0 (2903)" in out and "of 1303" not in out and "of the 1,303 trials" in out


def test_report_at_120_columns_prints_no_line_wider(drawn):
    _, output = drawn
    tables = [line for line in output.splitlines() if not line.startswith("report written to ")]
    assert max(len(line) for line in tables) <= 120, output  # the folder's path is as long as it is


@pytest.fixture(scope="module")
def drawn(study, tmp_path_factory):
    """The study's report, drawn once for the module: by two worker processes, at 120 columns
    (the tests below read its folder, its printed tables, and compare it with a serial drawing)."""
    db, _ = study
    out = tmp_path_factory.mktemp("report") / "rep"
    result = runner.invoke(app, ["--db", db, "report", "--study", "quick-s5", "-o", str(out), "--workers", "2"],
                           env={"COLUMNS": "120"})
    assert result.exit_code == 0, result.output
    return out, result.output


@pytest.fixture(scope="module")
def report(drawn):
    return drawn[0]


def test_report_writes_valid_pngs_of_the_expected_size(report):
    out = report
    for name in FIGURES:
        head = (out / name).read_bytes()[:24]
        assert head[:8] == b"\x89PNG\r\n\x1a\n", name
        width, height = struct.unpack(">II", head[16:24])
        assert width == int(FIGSIZE[0] * DPI), name
        # The heatmap grows a row per problem class met, so that every class's name is legible.
        assert height == int(FIGSIZE[1] * DPI) or name == "choices_heatmap.png" and height > FIGSIZE[1] * DPI, name
    md = (out / "report.md").read_text()
    assert "| coordinated |" in md and "70%" in md and "```toml\n[experiment]\nseed = 5\n" in md
    assert "| reachability ceiling (upper bound: trials not proven out of reach) |" in md and "physical-limit share" not in md
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(FIGURES)


class Page(HTMLParser):
    """The report page's elements with their parents, and the text outside <code> and <pre>."""

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.seen: list[tuple[str, tuple[str, ...], dict]] = []
        self.loose_text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.seen.append((tag, tuple(self.stack), dict(attrs)))
        if tag not in ("img", "meta", "br", "hr"):  # HTML's void elements here: they never close
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.seen.append((tag, tuple(self.stack), dict(attrs)))

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, (tag, self.stack)
        self.stack.pop()

    def handle_data(self, data):
        if not {"code", "pre", "style"} & set(self.stack):
            self.loose_text.append(data)

    def parents(self, tag: str) -> list[tuple[str, ...]]:
        return [parents for t, parents, _ in self.seen if t == tag]


def test_report_html_is_the_markdown_converted_with_every_figure_inside(report):
    text = (report / "report.html").read_text()
    for line in text.splitlines():
        assert not line.startswith(("- ", "| ", "#")), line  # no Markdown left as it was
    page = Page()
    page.feed(text)
    page.close()
    assert page.stack == []  # every element closed
    assert "`" not in "".join(page.loose_text)  # code spans became <code>
    assert "**" not in "".join(page.loose_text)
    assert page.parents("li") and all(p[-1] == "ul" for p in page.parents("li"))
    assert len(page.parents("table")) >= 3 and page.parents("th") and page.parents("td")
    assert any(p[-1] == "pre" for p in page.parents("code"))  # the config block
    assert any(p[-1] != "pre" for p in page.parents("code"))  # and inline code
    images = [attrs for tag, _, attrs in page.seen if tag == "img"]
    assert len(images) == len(FIGURES)
    assert all(a["src"].startswith("data:image/png;base64,") for a in images)
    assert {a["alt"] for a in images} == set(FIGURES.values())
    assert page.parents("h1") and page.parents("h2")
    assert "src='" not in text and 'src="data:' in text and "http" not in text.split("<body>")[0]


class Blocks(HTMLParser):
    """The page body's top-level blocks in order: (tag, its text, the img alts inside it)."""

    def __init__(self) -> None:
        super().__init__()
        self.depth = 0
        self.blocks: list[list] = []
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "a" and a.get("href", "").startswith("#"):
            self.links.append(a["href"][1:])
        if tag in ("html", "head", "body", "meta", "title", "style"):
            return
        if self.depth == 0:
            self.blocks.append([tag, "", []])
        if tag == "img":
            self.blocks[-1][2].append(a["alt"])
        elif tag not in ("br", "hr"):
            self.depth += 1

    def handle_endtag(self, tag):
        if tag not in ("html", "head", "body", "meta", "title", "style", "img"):
            self.depth -= 1

    def handle_data(self, data):
        if self.depth and self.blocks:
            self.blocks[-1][1] += data


def test_the_page_reads_headline_first_then_contents_and_each_figure_after_its_table(report):
    page = Blocks()
    page.feed((report / "report.html").read_text().split("<body>", 1)[1])
    tags = [b[0] for b in page.blocks]
    # The headline box (each selector's result, the claims counted) before any other table.
    box = tags.index("blockquote")
    assert box < tags.index("table") and tags.index("h1") < box
    headline = page.blocks[box][1]
    assert "coordinated" in headline and "interceptions % (95% CI)" in headline and "reasoning ms" in headline
    summary = json.loads((report / "summary.json").read_text())
    from delibctl.report.tables import claim_tally

    tally = claim_tally(summary["claims"])
    assert sum(tally.values()) == len(summary["claims"])
    for count, word in zip(tally.values(), ("hold", "fail", "lack")):
        assert f"{count} {word}" in headline
    # The contents next, every link to a heading of the page.
    contents = [b[1] for b in page.blocks].index("Contents")
    assert box < contents < tags.index("table") and page.links and set(page.links) <= page.ids
    # Each figure right after the table it illustrates (or after a figure that is).
    tables = {"figure11_success.png": "goal-bound intercepted", "figure12_reasoning_time.png": "goal-bound intercepted",
              "tradeoff.png": "goal-bound intercepted", "figure10_rms.png": "after 1"}
    for name, header in tables.items():
        k = next(i for i, b in enumerate(page.blocks) if FIGURES[name] in b[2])
        while page.blocks[k - 1][2]:  # another figure of the same table
            k -= 1
        assert page.blocks[k - 1][0] == "table" and header in page.blocks[k - 1][1], name
    assert "schema" not in (report / "report.md").read_text() and "revision 0004" not in (report / "report.md").read_text()


def test_the_report_figures_of_a_real_study_draw_nothing_beyond_their_canvas(report):
    from figure_checks import assert_legends_off_the_data, assert_nothing_clipped

    from delibctl.report.figures import make_figure

    summary = json.loads((report / "summary.json").read_text())
    for name in ("figure10_rms.png", "figure11_success.png", "figure12_reasoning_time.png", "tradeoff.png"):
        fig = make_figure(name, summary)
        assert_nothing_clipped(fig)
        assert_legends_off_the_data(fig)


def test_report_on_unknown_study_is_one_line(study, tmp_path):
    db, _ = study
    result = runner.invoke(app, ["--db", db, "report", "--study", "nope", "-o", str(tmp_path / "r")])
    assert result.exit_code == 2 and "nothing named 'nope' to report" in result.output


def test_report_drawn_in_parallel_is_byte_identical_to_serial(study, drawn, tmp_path):
    """The figures are drawn in worker processes; the files must not depend on how many (nor on
    the terminal's width: the module's drawing, by two workers, was at 120 columns)."""
    db, _ = study
    out = tmp_path / "w1"
    result = runner.invoke(app, ["--db", db, "report", "--study", "quick-s5", "-o", str(out), "--workers", "1"])
    assert result.exit_code == 0, result.output
    folders = {workers: {p.name: p.read_bytes() for p in sorted(folder.iterdir())}
               for workers, folder in (("1", out), ("2", drawn[0]))}
    assert set(folders["1"]) == set(FIGURES) | {"report.md", "report.html", "summary.json", "manifest.json"}
    assert folders["1"] == folders["2"]


def latest_reported(db: str) -> str:
    """What `report` without --study reports: subjects.latest, which it calls
    (tests/test_everyday.py runs that report; drawing it here twice more only cost time)."""
    from delibctl.experiments.subjects import latest
    from delibctl.store import open_store, resolve_url

    with open_store(resolve_url(db), create=False) as store:
        newest = latest(store)
    assert newest is not None
    return newest.name


def test_replicates_run_independent_studies_pooled_and_resumable(tmp_path):
    db = str(tmp_path / "r.db")
    small = ("--quick", "--runs", "2", "--trials", "2", "--train-trials", "6", "--workers", "1", "--json")
    args = ("--db", db, "reproduce", "--seed", "5", *small)
    done = delibctl(*args, "--replicates", "2")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["study"] == "quick-s5" and [r["study"] for r in summary["replicates"]] == ["quick-s5-r1", "quick-s5-r2"]
    first, second = summary["replicates"]
    assert first["experiment2"] != second["experiment2"]  # their own scenes
    # Pooled: every selector's runs of both replicates, and the claims tested on all of them.
    assert all(s["runs"] == 4 and s["trials"] == 8 for s in summary["experiment2"].values())
    assert any("4 paired runs" in c["evidence"] for c in summary["claims"])
    assert latest_reported(db) == "quick-s5"  # the group, not its last member
    # A replicate is exactly the study of its derived seed.
    from delibctl import seeding

    alone = delibctl("--db", db, "reproduce", "--seed", str(seeding.replicate_seed(5, 2)), "--name", "alone", *small)
    assert alone.returncode == 0, alone.stderr
    assert json.loads(alone.stdout)["experiment2"] == second["experiment2"]
    assert latest_reported(db) == "alone"
    again = delibctl(*args, "--replicates", "2")
    assert again.returncode == 2 and "exists: pass --resume" in again.stderr
    wrong = delibctl(*args, "--replicates", "3", "--resume")
    assert wrong.returncode == 2 and "was started with 2" in wrong.stderr
    # An interrupted group: its second replicate never started.
    con = sqlite3.connect(db)
    con.execute("PRAGMA foreign_keys = ON")
    for table in ("runs", "studies", "profile_sets"):
        con.execute(f"DELETE FROM {table} WHERE name LIKE 'quick-s5-r2%'")
    con.commit()
    con.close()
    partial = runner.invoke(app, ["--db", db, "report", "--study", "quick-s5", "-o", str(tmp_path / "partial")])
    assert partial.exit_code == 0, partial.output
    assert "Not run yet (finish with `delibctl reproduce --resume`): quick-s5-r2." in (tmp_path / "partial" / "report.md").read_text()
    resumed = delibctl(*args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["experiment2"] == summary["experiment2"]
    out = tmp_path / "rep"
    result = runner.invoke(app, ["--db", db, "report", "--study", "quick-s5", "-o", str(out)])
    assert result.exit_code == 0, result.output
    md = (out / "report.md").read_text()
    assert "### Replicate 1: `quick-s5-r1`" in md and "### Replicate 2: `quick-s5-r2`" in md
    assert "### All replicates pooled" in md and "all replicates pooled" in result.stdout
