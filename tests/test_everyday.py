"""The everyday loop (issue 11): --db anywhere, help texts, reports on what one ran, refusals."""

from __future__ import annotations

import json
import re

import pytest
import typer
from typer.testing import CliRunner

from delibctl.config import DEFAULT
from delibctl.cli.app import app
from support import command_paths

runner = CliRunner()


def test_db_works_before_or_after_the_subcommand(tmp_path) -> None:
    db = str(tmp_path / "s.db")
    made = runner.invoke(app, ["train", "--process", "binary", "--trials", "1", "--workers", "1", "--json", "--db", db])
    assert made.exit_code == 0, made.output
    after = runner.invoke(app, ["runs", "list", "--json", "--db", db])
    before = runner.invoke(app, ["--db", db, "runs", "list", "--json"])
    assert after.exit_code == 0 and json.loads(after.output) == json.loads(before.output) != []
    # The option after the subcommand wins over the environment, like the one before it.
    env = runner.invoke(app, ["runs", "list", "--json", "--db", db], env={"DELIBCTL_DB": str(tmp_path / "none.db")})
    assert env.exit_code == 0 and json.loads(env.output) == json.loads(before.output)


def test_two_different_stores_on_one_line_are_refused(tmp_path) -> None:
    result = runner.invoke(app, ["--db", str(tmp_path / "a.db"), "runs", "list", "--db", str(tmp_path / "b.db")])
    assert result.exit_code == 2 and "two stores named" in result.output
    assert not (tmp_path / "a.db").exists() and not (tmp_path / "b.db").exists()


@pytest.mark.parametrize("path", command_paths(leaves_only=True), ids=" ".join)
def test_help_names_what_to_type_and_explains_every_option(path: tuple[str, ...]) -> None:
    result = runner.invoke(app, [*path, "--help"], terminal_width=200)
    assert result.exit_code == 0, result.output
    text = result.output
    assert not re.search(r"<(int|float|str|path|list\[\w+\])>", text), text  # typer's type names
    assert not re.search(r"\{\w+\}", text), text  # no unformatted {placeholder}
    command = typer.main.get_command(app)
    for name in path:
        command = command.commands[name]  # type: ignore[attr-defined]
    for param in command.params:  # type: ignore[attr-defined]
        if param.param_type_name == "option":
            assert param.help, f"{' '.join(path)} {param.opts[0]} has no help"
    assert re.search(r"--db\s+PATH_OR_URL", text), text


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> str:
    """A store with one train batch, one evaluate batch and one quick study."""
    db = str(tmp_path_factory.mktemp("everyday") / "e.db")
    for args in (["train", "--process", "binary", "--trials", "2"],
                 ["evaluate", "--selector", "binary", "--runs", "1", "--trials", "1", "--budget", "10"]):
        made = runner.invoke(app, ["--db", db, *args, "--workers", "1", "--json"])
        assert made.exit_code == 0, made.output
    return db


def _fingerprint(db: str) -> str:
    result = runner.invoke(app, ["--db", db, "db", "fingerprint", "--json"])
    assert result.exit_code == 0, result.output
    return result.output


REFUSALS = [
    # (arguments, what the one-line error must say)
    (["train", "--process", "binary", "--trials", "2", "--name", "train-binary-s1"],
     "a batch named 'train-binary-s1' exists: pass --name"),
    (["train", "--resume", "train-binary-s1", "--trials", "5"],
     "--trials: batch 'train-binary-s1' was started with 2, not 5"),
    (["train", "--resume", "train-binary-s1", "--seed", "2"], "--seed: batch 'train-binary-s1' was started with 1, not 2"),
    (["train", "--resume", "train-binary-s1", "--profiles", "other"],
     "--profiles: batch 'train-binary-s1' was started with 'default', not 'other'"),
    (["train", "--resume", "train-binary-s1", "--process", "all"], "--process: batch 'train-binary-s1' was started with 'binary'"),
    (["train", "--resume", "train-binary-s1", "--alpha", "0.5"],
     f"--alpha: batch 'train-binary-s1' was started with {DEFAULT.learning.alpha:g}, not 0.5"),
    (["train", "--resume", "train-binary-s1", "--name", "x"], "--name: not with --resume"),
    (["evaluate", "--resume", "train-binary-s1"], "'train-binary-s1' is a train batch: `delibctl train --resume"),
    (["train", "--resume", "evaluate-binary-s1"], "'evaluate-binary-s1' is an evaluate batch"),
    (["evaluate", "--resume", "evaluate-binary-s1", "--budget", "20"],
     "--budget: batch 'evaluate-binary-s1' was started with 10, not 20"),
    (["evaluate", "--resume", "evaluate-binary-s1", "--selector", "random"],
     "--selector: batch 'evaluate-binary-s1' was started with 'binary', not 'random'"),
    (["evaluate", "--resume", "evaluate-binary-s1", "--runs", "4"], "--runs: batch 'evaluate-binary-s1' was started with 1, not 4"),
    (["evaluate", "--selector", "binary", "--rule", "best"], "--rule: only for the coordinated selector"),
    (["evaluate", "--selector", "random", "--tolerance", "0.2"], "--tolerance: only for the coordinated selector"),
    (["evaluate", "--selector", "binary", "--profiles", "default"], "--profiles: only for a selector that reads profiles (coordinated, an online policy), or with --learn"),
    (["evaluate", "--selector", "coordinated", "--quality", "0.2"], "--quality: only with --rule quality"),
    (["evaluate", "--selector", "coordinated", "--rule", "best", "--tolerance", "0.2"], "--tolerance: only with --rule tolerance"),
    (["evaluate", "--selector", "coordinated", "--deadline-ms", "50"], "--deadline-ms: only with --rule deadline"),
]


@pytest.mark.parametrize(("args", "message"), REFUSALS, ids=[" ".join(a) for a, _ in REFUSALS])
def test_a_users_action_is_refused_not_silently_changed(store: str, args: list[str], message: str) -> None:
    before = _fingerprint(store)
    result = runner.invoke(app, ["--db", store, *args, "--workers", "1"])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], result.output
    assert _fingerprint(store) == before  # nothing written


def test_resume_with_the_stored_options_given_again_is_fine(store: str) -> None:
    result = runner.invoke(app, ["--db", store, "train", "--resume", "train-binary-s1", "--trials", "2", "--seed", "1",
                                 "--process", "binary", "--workers", "1", "--json"])
    assert result.exit_code == 0, result.output


def test_reproduce_resume_refuses_options_the_study_was_not_started_with(tmp_path) -> None:
    db = str(tmp_path / "r.db")
    small = ["--quick", "--runs", "1", "--trials", "1", "--train-trials", "2", "--workers", "1"]
    assert runner.invoke(app, ["--db", db, "reproduce", *small, "--json"]).exit_code == 0
    before = _fingerprint(db)
    other = tmp_path / "other.toml"
    other.write_text("[learning]\nalpha = 0.4\n", encoding="utf-8")
    for args, message in (
        (["--runs", "3"], "--runs: study 'quick-s1' was started with 1, not 3"),
        (["--runs", "1", "--tolerance", "0.3"],
         f"--tolerance: study 'quick-s1' was started with {DEFAULT.learning.tolerance:g}, not 0.3"),
        (["--runs", "1", "--trials", "1", "--train-trials", "2", "--config", str(other)],
         f"--config: study 'quick-s1' was started with another config (learning.alpha: {DEFAULT.learning.alpha:g} vs 0.4"),
        (["--name", "quick-s1", "--replicates", "2"], "--replicates: study 'quick-s1' was started with 1, not 2"),
    ):
        result = runner.invoke(app, ["--db", db, "reproduce", "--quick", "--resume", *args])
        assert result.exit_code == 2 and message in result.output, result.output
    assert runner.invoke(app, ["--db", db, "reproduce", *small]).output.count("error: study 'quick-s1' exists") == 1
    assert _fingerprint(db) == before
    again = runner.invoke(app, ["--db", db, "reproduce", "--resume", *small, "--json"])
    assert again.exit_code == 0, again.output


# --------------------------------------------------------------------------- output at any width

def _numbers(text: str) -> set[str]:
    return set(re.findall(r"\d[\d,]*\.?\d*", text))


@pytest.mark.parametrize("width", [60, 80, 120])
def test_tables_fit_the_width_and_never_cut_a_number_or_name(width: int, capsys) -> None:
    from delibctl.cli.tables import show_table

    columns = ("selector", "interceptions % (95% CI)", "reasoning ms / 100 trials (95% CI)", "evidence")
    rows = [("reachability ceiling", "94.6 (93.9-95.3)", "198,850 (191,000-214,110)",
             "coordinated 67.1% vs quantitative 62.0%, 100 paired runs; tested: coordinated < quantitative"),
            ("quantitative", "62.0 (61.0-63.0)", "1,030,610 (0-2,061,220)", "-")]
    show_table("a title", columns, rows, width=width)
    out = capsys.readouterr().out
    assert all(len(line) <= width for line in out.splitlines()), out
    for cell in (c for r in rows for c in r):  # every number and name printed whole
        for word in cell.split():
            assert word in out, (word, out)


def test_progress_lines_say_elapsed_time_and_what_is_left() -> None:
    from delibctl.cli.output import progress_times

    assert progress_times(10.0, 1, 5) == "elapsed 0:10, eta 0:40"
    assert progress_times(3725.0, 5, 10) == "elapsed 1:02:05, eta 1:02:05"
    assert progress_times(12.4, 5, 5) == "elapsed 0:12, done"
    assert progress_times(0.0, 0, 5) == "elapsed 0:00, eta ?"


def test_piped_progress_is_plain_lines_with_eta(tmp_path) -> None:
    result = runner.invoke(app, ["--db", str(tmp_path / "p.db"), "train", "--process", "binary", "--trials", "3",
                                 "--workers", "1"])
    assert result.exit_code == 0, result.output
    lines = [ln for ln in result.output.splitlines() if ln.startswith("train-binary-s1: ")]
    assert lines
    assert re.fullmatch(r"train-binary-s1: 3/3 trials, intercepted \d+%, elapsed \d+:\d\d, done", lines[-1])
    assert all(len(line) <= 80 for line in result.output.splitlines()), result.output


# --------------------------------------------------------------------------- report on anything

@pytest.fixture(scope="module")
def own(tmp_path_factory) -> str:
    """The design card's flow: train, then evaluate coordinated and a control on the same seed."""
    db = str(tmp_path_factory.mktemp("own") / "o.db")
    for args in (["train", "--trials", "4", "--profiles", "mine"],
                 ["evaluate", "--selector", "coordinated", "--profiles", "mine", "--runs", "3", "--trials", "3"],
                 ["evaluate", "--selector", "quantitative", "--runs", "3", "--trials", "3"],
                 ["evaluate", "--selector", "binary", "--runs", "2", "--trials", "3", "--seed", "7"]):
        made = runner.invoke(app, ["--db", db, *args, "--workers", "1"])
        assert made.exit_code == 0, made.output
    return db


def test_evaluate_ends_with_its_selectors_mean_and_interval(own: str, tmp_path) -> None:
    result = runner.invoke(app, ["--db", own, "evaluate", "--selector", "random", "--runs", "2", "--trials", "2",
                                 "--workers", "1", "--name", "r"])
    assert result.exit_code == 0, result.output
    assert "r: mean and 95% interval over 2 runs" in result.output and "reachability" in result.output
    data = json.loads(runner.invoke(app, ["--db", own, "report", "--study", "r", "--json", "-o", str(tmp_path)]).output)
    assert data["experiment2"]["random"]["runs"] == 2


def test_report_without_study_reports_the_latest_batch(own: str, tmp_path) -> None:
    result = runner.invoke(app, ["--db", own, "report", "-o", str(tmp_path / "rep"), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["kind"] == "evaluate" and data["study"] in ("evaluate-binary-s7", "r")
    assert (tmp_path / "rep" / "runs.png").stat().st_size > 0 and (tmp_path / "rep" / "report.html").exists()


def test_report_of_a_train_batch_has_its_training_and_learning_curve(own: str, tmp_path) -> None:
    result = runner.invoke(app, ["--db", own, "report", "--study", "train-all-mine-s1", "-o", str(tmp_path), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert [t["process"] for t in data["training"]] == ["binary", "qualitative", "quantitative"]
    assert all(0 <= t["interceptions_pct"]["low"] <= t["interceptions_pct"]["mean"] <= t["interceptions_pct"]["high"] <= 100
               for t in data["training"])
    arms = {(c["process"], c["budget_ms"]) for c in data["learning_curve"]}
    assert len(arms) == 1 + 2 * DEFAULT.processes.max_chain and (tmp_path / "learning_curve.png").exists()


def test_report_of_an_evaluate_batch_matches_evaluates_own_summary(own: str, tmp_path) -> None:
    data = json.loads(runner.invoke(app, ["--db", own, "report", "--study", "evaluate-coordinated-mine-s1", "--json",
                                          "-o", str(tmp_path)]).output)
    per_run = [r["interceptions_pct"] for r in data["per_run"]]
    assert len(per_run) == 3
    assert data["experiment2"]["coordinated"]["interceptions_pct"]["mean"] == pytest.approx(sum(per_run) / 3)
    assert (tmp_path / "choices_heatmap.png").exists()


def test_comparison_pairs_runs_that_played_the_same_scenes(own: str, tmp_path) -> None:
    result = runner.invoke(app, ["--db", own, "report", "--study", "evaluate-coordinated-mine-s1", "--study",
                                 "evaluate-quantitative-s1", "--study", "evaluate-binary-s7", "-o", str(tmp_path), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    tests = {(t["a_selector"], t["b_selector"]): t for t in data["tests"]}
    same = tests[("coordinated", "quantitative")]  # seed 1 both: the same trial seeds run for run
    assert same["paired_runs"] == 3 and same["test"].startswith("paired")
    other = tests[("coordinated", "binary")]  # seed 7: other scenes
    assert other["paired_runs"] == 0 and other["test"].startswith("Welch")
    rows = {(r["subject"], r["selector"]) for r in data["experiment2"]}
    assert rows == {("evaluate-coordinated-mine-s1", "coordinated"), ("evaluate-quantitative-s1", "quantitative"),
                    ("evaluate-binary-s7", "binary")}
    for name in ("comparison_interceptions.png", "comparison_tradeoff.png", "comparison_reasoning_time.png"):
        assert (tmp_path / name).stat().st_size > 0
    table = runner.invoke(app, ["--db", own, "report", "--study", "evaluate-coordinated-mine-s1", "--study",
                                "evaluate-quantitative-s1", "-o", str(tmp_path / "t")])
    assert "paired t (same scenes), 3 paired runs" in table.output.replace("\n", " ") or "3 paired" in table.output


def test_paired_difference_is_the_mean_of_run_differences(own: str) -> None:
    from delibctl.experiments import subjects as sj
    from delibctl.store import Store, resolve_url

    with Store.open(resolve_url(own), create=False) as store:
        a, b = (sj.selector_rows(store, sj.resolve(store, n)) for n in ("evaluate-coordinated-mine-s1", "evaluate-quantitative-s1"))
        test = sj.compare_rows(a["coordinated"], b["quantitative"])
    per = {}
    for rows, sign in ((a["coordinated"], 1), (b["quantitative"], -1)):
        for r in rows:
            per.setdefault(r.run_index, []).append((sign, r.intercepted))
    diffs = [100 * (sum(h for s, h in v if s > 0) - sum(h for s, h in v if s < 0)) / 3 for v in per.values()]
    assert test["interceptions_diff_ci"]["mean"] == pytest.approx(sum(diffs) / len(diffs))


def test_report_refuses_a_study_part_a_repeat_and_an_unknown_name(own: str, tmp_path) -> None:
    for args, message in ((["--study", "x"], "nothing named 'x' to report in this store (stored: train-all-mine-s1"),
                          (["--study", "train-all-mine-s1", "--study", "train-all-mine-s1"], "given more than once")):
        result = runner.invoke(app, ["--db", own, "report", *args, "-o", str(tmp_path / "no")])
        assert result.exit_code == 2 and message in result.output, result.output
    assert not (tmp_path / "no").exists()


def test_studies_list_and_runs_list_show_what_is_stored_at_a_glance(own: str) -> None:
    listed = json.loads(runner.invoke(app, ["--db", own, "studies", "list", "--json"]).output)
    assert [s["name"] for s in listed][:4] == ["train-all-mine-s1", "evaluate-coordinated-mine-s1", "evaluate-quantitative-s1",
                                               "evaluate-binary-s7"]
    assert listed[1]["contents"] == "coordinated x 3 runs x 3 trials, seed 1"
    runs = runner.invoke(app, ["--db", own, "runs", "list", "--limit", "2"])
    assert runs.exit_code == 0 and "older runs not shown (--limit 0 shows all)" in runs.output
    assert len(json.loads(runner.invoke(app, ["--db", own, "runs", "list", "--json", "--limit", "2"]).output)) == 2
    every = json.loads(runner.invoke(app, ["--db", own, "runs", "list", "--json"]).output)
    assert len(every) >= 11  # --json lists everything unless --limit says otherwise
    shown = runner.invoke(app, ["--db", own, "runs", "show", "train-all-mine-s1/02-qualitative"])
    assert shown.exit_code == 0 and "trials         4 of 4" in shown.output and "settings       the defaults" in shown.output
    assert len(shown.output.splitlines()) < 20


def test_simulate_runs_the_coordinated_selector_from_a_stored_set(own: str) -> None:
    result = runner.invoke(app, ["--db", own, "simulate", "--seed", "3", "--selector", "coordinated", "--profiles",
                                 "mine", "--json"])
    assert result.exit_code == 0, result.output
    cycles = json.loads(result.output)["cycles"]
    # Every cycle's arm is the one the coordinator picks from the stored set for that class.
    import numpy as np

    from delibctl.config import DEFAULT
    from delibctl.coordination.selectors import Coordinator, SelectionRule
    from delibctl.deliberation import build_processes
    from delibctl.experiments.runs import all_arms
    from delibctl.store import Store, resolve_url

    with Store.open(resolve_url(own), create=False) as store:
        table = store.load_profiles("mine")
    coordinator = Coordinator(table, all_arms(build_processes(DEFAULT)), SelectionRule("tolerance", DEFAULT.learning.tolerance),
                              min_count=DEFAULT.learning.min_count, default=("quantitative", 100.0))
    rng = np.random.default_rng(0)
    assert cycles and all((c["process"], c["budget_ms"]) == coordinator.choose(c["problem_class"], rng).arm
                          for c in cycles)
    assert any((c["process"], c["budget_ms"]) != ("quantitative", 100.0) for c in cycles)  # the set, not the default
    again = runner.invoke(app, ["--db", own, "simulate", "--seed", "3", "--selector", "coordinated", "--profiles",
                                "mine", "--json"])
    strip = [{k: v for k, v in c.items() if k != "wall_ms"} for c in cycles]
    assert [{k: v for k, v in c.items() if k != "wall_ms"} for c in json.loads(again.output)["cycles"]] == strip
    # Without --profiles, the set `train` learns into by default (as evaluate reads): this store has none.
    for args, message in ((["--selector", "coordinated"], "error: no profile set named 'default'"),
                          (["--selector", "random", "--budget", "10"], "--budget: only for a fixed-process selector"),
                          (["--selector", "random", "--process", "binary"], "--process: not with --selector"),
                          (["--selector", "coordinated", "--profiles", "nope"], "no profile set named 'nope'")):
        bad = runner.invoke(app, ["--db", own, "simulate", *args])
        assert bad.exit_code == 2 and message in bad.output, bad.output


def test_batch_and_comparison_figures_keep_legends_off_the_data_and_nothing_clipped(own: str) -> None:
    import figure_checks as fc

    from delibctl.experiments import subjects as sj
    from delibctl.report import subjects as rs
    from delibctl.store import Store, resolve_url

    with Store.open(resolve_url(own), create=False) as store:
        names = ["evaluate-coordinated-mine-s1", "evaluate-quantitative-s1", "evaluate-binary-s7", "train-all-mine-s1"]
        comparison = sj.compare(store, [sj.resolve(store, n) for n in names])
        evaluate = sj.summary(store, sj.resolve(store, names[0]))
    # Long subject names are what push a legend off the canvas: make them longer still.
    # (As long as they were before default names carried the profile set, "-mine": the bar
    # figures' layout is the report's, not this bookkeeping's, to change.)
    long = {n: f"a-much-longer-name-for-{n.replace('-mine', '')}" for n in names}
    comparison["subjects"] = [{**s, "name": long[s["name"]]} for s in comparison["subjects"]]
    comparison["experiment2"] = [{**r, "subject": long[r["subject"]]} for r in comparison["experiment2"]]
    comparison["learning_curves"] = {long[k]: v for k, v in comparison["learning_curves"].items()}
    figures = {
        "runs": rs.runs_figure(evaluate),
        "learning": rs.learning_curve_figure(comparison["learning_curves"]),
        "bars": rs.comparison_bars_figure(comparison, "interceptions_pct", "interceptions (% of trials)"),
        "time": rs.comparison_bars_figure(comparison, "reasoning_ms_per_100", "reasoning ms / 100 trials"),
        "tradeoff": rs.comparison_tradeoff_figure(comparison),
        "empty": rs.comparison_tradeoff_figure({"experiment2": [], "subjects": []}),
    }
    for name, fig in figures.items():
        fc.assert_nothing_clipped(fig)
        fc.assert_legends_off_the_data(fig)
        renderer = fc.extents(fig)
        for axis in (fig.axes[0].xaxis, fig.axes[0].yaxis):  # tick labels never run into each other
            ticks = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
            fc.assert_disjoint({f"{name} {t.get_text()} #{i}": fc.text_box(t, renderer) for i, t in enumerate(ticks)})
    # Every subject and selector is named in the legends that need them.
    labels = [t for lg in fc.legends(figures["tradeoff"]) for t in fc.legend_labels(lg)]
    assert set(long.values()) - {long["train-all-mine-s1"]} <= set(labels)
    assert {"coordinated", "quantitative", "binary"} <= set(labels)
    texts = [t.get_text() for t in figures["empty"].axes[0].texts]
    assert any("train batches only" in t for t in texts)
