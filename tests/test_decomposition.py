"""Where perfect prediction's lead comes from (issue 26, item 5): always-quantitative (its largest
budget) and perfect prediction, with the steps between them (no delay, the exact collision law, chains
of 5) run on the study's own scenes, paired run for run, adding up to the whole lead."""

from __future__ import annotations

import itertools
import json
import sqlite3
from pathlib import Path

import pytest
from support import cli

from delibctl.config import DEFAULT
from delibctl.experiments import decomposition as dc
from delibctl.experiments.analysis import TrialRow
from delibctl.experiments.batch import Batch
from delibctl.experiments.study import exp2_name
from delibctl.experiments.summary import study_summary
from delibctl.registry import PROCESSES

GROUP = "g"  # a quick group of two replicates, each 2 runs x 2 trials
MEMBERS = ("g-r1", "g-r2")


def one_line(result) -> str:  # type: ignore[no-untyped-def]
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    return lines[0]


def copy_of(db: Path, to: Path) -> Path:
    """The store at ``db`` copied whole to ``to`` (WAL included), for a test to change."""
    src, dst = sqlite3.connect(db), sqlite3.connect(to)
    src.backup(dst)
    src.close()
    dst.close()
    return to


def store_of(db: Path):  # type: ignore[no-untyped-def]
    from delibctl.store import open_store, resolve_url

    return open_store(resolve_url(str(db)), create=False)


@pytest.fixture(scope="module")
def studies(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with the quick group ``g`` and a quick study ``np`` that evaluated no perfect."""
    folder = tmp_path_factory.mktemp("decomposition")
    db = folder / "d.db"
    small = ("--quick", "--runs", "2", "--trials", "2", "--train-trials", "6", "--workers", "1", "--json")
    done = cli(db, "reproduce", "--name", GROUP, "--replicates", "2", *small)
    assert done.exit_code == 0, done.output
    config = folder / "np.toml"
    config.write_text('[experiment]\nselectors = ["quantitative"]\nfixed_arms = false\n')
    done = cli(db, "reproduce", "--name", "np", "--config", str(config), *small)
    assert done.exit_code == 0, done.output
    return db


@pytest.fixture(scope="module")
def decomposed(studies: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    db = copy_of(studies, tmp_path_factory.mktemp("decomposed") / "d.db")
    done = cli(db, "decompose", "--study", GROUP, "--workers", "1", "--json")
    assert done.exit_code == 0, done.output
    return db, json.loads(done.stdout)


# -- the steps -------------------------------------------------------------------------------


def test_each_step_adds_one_setting_to_the_step_before():
    quantitative = PROCESSES.load("quantitative")
    before = DEFAULT.to_dict()
    for step in dc.RERUN:
        cfg = step.config(DEFAULT)
        now = cfg.to_dict()
        changed = [(s, k) for s in now for k in now[s] if now[s][k] != before[s][k]]
        assert len(changed) == 1, (step.key, changed)
        before = now
    free, exact, deep = (s.config(DEFAULT).processes for s in dc.RERUN)
    assert (free.time_model, exact.case_adaptation, deep.max_chain) == ("free", "exact", 5)
    # Each re-run step is quantitative at its largest budget: the config's links, then 5.
    largest, links = quantitative.budgets_of(DEFAULT.processes)[-1], DEFAULT.processes.max_chain
    assert [quantitative.budgets_of(p)[-1] for p in (free, exact, deep)] == [largest, largest, 160.0]
    assert [quantitative.links_of(p)[-1] for p in (free, exact, deep)] == [links, links, 5]
    assert [s.key for s in dc.STEPS if s.own] == ["quantitative", "perfect"]  # the study's own batches


def test_the_increments_add_up_to_perfect_minus_quantitative_on_the_runs_every_step_played():
    def rows(hits: dict[int, list[bool]]) -> list[TrialRow]:
        return [TrialRow(run, k, 100 * run + k, "intercepted" if hit else "goal", 0.0)
                for run, trial in hits.items() for k, hit in enumerate(trial)]

    t, f = True, False
    by_step = {
        "quantitative": rows({1: [t, f, f], 2: [f, f, t], 3: [t, t, t]}),  # run 3: only the study played it
        "no-delay": rows({1: [t, t, f], 2: [f, f, t]}),
        "exact-law": rows({1: [t, t, f], 2: [t, f, t]}),
        "chains-5": rows({1: [t, t, t], 2: [t, f, t]}),
        "perfect": rows({1: [t, t, t], 2: [t, t, t], 3: [f, f, f]}),
    }
    table = dc.decompose(by_step)
    assert table["runs"] == 2 and table["trials"] == 6
    levels = [s["interceptions_pct"]["mean"] for s in table["steps"]]
    assert levels == pytest.approx([100 / 3, 50.0, 200 / 3, 500 / 6, 100.0])  # runs 1 and 2 only
    increments = [s["increment"]["points"]["mean"] for s in table["steps"][1:]]
    assert increments == pytest.approx([b - a for a, b in itertools.pairwise(levels)])
    assert sum(increments) == pytest.approx(table["total"]["points"]["mean"], abs=1e-9)
    assert table["total"]["points"]["mean"] == pytest.approx(levels[-1] - levels[0], abs=1e-9)
    assert table["steps"][-1]["increment"]["label"] == dc.REST and table["steps"][0]["increment"] is None
    assert table["steps"][3]["change"] == "processes.max_chain = 5"  # what this step adds to the one before


# -- decompose on a study ----------------------------------------------------------------------


def test_decompose_stores_three_batches_per_member_paired_with_the_studys_scenes(decomposed):
    db, table = decomposed
    with store_of(db) as store:
        for member in MEMBERS:
            info = store.get_study(exp2_name(member, "quantitative"))
            control = Batch.from_dict(info.name, info.config)
            seeds = {(r[0], r[1]): r[2] for r in store.trial_rows(info.name)}
            names = [i.name for i in store.list_studies(parent=member) if i.name.startswith(f"{member}:decomposition:")]
            assert sorted(names) == sorted(dc.batch_name(member, s) for s in dc.RERUN)
            for step in dc.RERUN:
                name = dc.batch_name(member, step)
                batch = Batch.from_dict(name, store.get_study(name).config)
                assert store.get_study(name).status == "completed"
                assert [(p.seed, p.stream, p.trials) for p in batch.plans] == \
                       [(p.seed, p.stream, p.trials) for p in control.plans]
                assert batch.cfg == step.config(control.cfg) and batch.profile_set is None
                # The same trial seeds run for run and trial for trial: the same scenes.
                assert {(r[0], r[1]): r[2] for r in store.trial_rows(name)} == seeds
        summary = study_summary(store, GROUP)
    assert summary["decomposition"] == table
    assert table["runs"] == 4  # both replicates' two runs, pooled
    # On the study's own runs the end points are the study's experiment-2 means, and the
    # increments add up to perfect minus quantitative.
    e2 = summary["experiment2"]
    first, last = table["steps"][0]["interceptions_pct"]["mean"], table["steps"][-1]["interceptions_pct"]["mean"]
    assert (first, last) == (e2["quantitative"]["interceptions_pct"]["mean"], e2["perfect"]["interceptions_pct"]["mean"])
    increments = [s["increment"]["points"]["mean"] for s in table["steps"][1:]]
    assert sum(increments) == pytest.approx(last - first, abs=1e-9)
    assert table["total"]["points"]["mean"] == pytest.approx(last - first, abs=1e-9)


def test_decompose_again_runs_nothing_and_prints_the_table(decomposed):
    db, table = decomposed
    again = cli(db, "decompose", "--study", GROUP, "--workers", "1")
    assert again.exit_code == 0, again.output
    assert "decompose g:" not in again.stderr  # no progress: nothing left to run
    assert f"({table['runs']} paired runs)" in again.stdout
    for line in ("+ no delay", "+ the exact collision law", "+ chains of 5 collisions", "the rest:",
                 "perfect minus quantitative"):
        assert line in again.stdout, line


def test_the_report_has_the_section_and_its_waterfall(decomposed, tmp_path):
    db, _ = decomposed
    out = tmp_path / "rep"
    done = cli(db, "report", "--study", GROUP, "-o", str(out), "--workers", "1")
    assert done.exit_code == 0, done.output
    md = (out / "report.md").read_text()
    assert "## Where perfect prediction's lead comes from" in md and "| 4. perfect prediction |" in md
    assert "(decomposition.png)" in md and (out / "decomposition.png").read_bytes()[:4] == b"\x89PNG"


def test_an_interrupted_decomposition_is_left_out_and_finished_by_running_it_again(studies, tmp_path):
    from delibctl.experiments.batch import run_batch
    from delibctl.experiments.executor import SerialExecutor

    db = copy_of(studies, tmp_path / "i.db")
    with store_of(db) as store:
        first = dc.plan(store, GROUP, runs=1)[0]

        def stop(_result) -> None:  # type: ignore[no-untyped-def]
            raise KeyboardInterrupt  # after its first trial is committed, as a Ctrl-C would

        with pytest.raises(KeyboardInterrupt):
            run_batch(store, first, SerialExecutor(), on_trial=stop, commit_seconds=0.0)
        assert store.find_study(first.name) is not None and study_summary(store, GROUP)["decomposition"] is None
    refused = cli(db, "decompose", "--study", GROUP, "--runs", "2", "--workers", "1")
    assert "was started with --runs 1" in one_line(refused)
    done = cli(db, "decompose", "--study", GROUP, "--workers", "1", "--json")  # --runs as it was started
    assert done.exit_code == 0, done.output
    table = json.loads(done.stdout)
    assert table["runs"] == 2  # the first run of each replicate
    # Exactly what an uninterrupted decomposition of one run per replicate gives.
    other = copy_of(studies, tmp_path / "u.db")
    straight = cli(other, "decompose", "--study", GROUP, "--runs", "1", "--workers", "1", "--json")
    assert straight.exit_code == 0 and json.loads(straight.stdout) == table


def test_bad_input_is_one_line_and_writes_nothing(studies, tmp_path):
    db = copy_of(studies, tmp_path / "b.db")
    before = db.read_bytes()
    assert "no study named 'nope'" in one_line(cli(db, "decompose", "--study", "nope"))
    line = one_line(cli(db, "decompose", "--study", "np"))
    assert "evaluated no perfect" in line and "reproduce a study" in line
    assert "at most 2 can be paired" in one_line(cli(db, "decompose", "--study", GROUP, "--runs", "3"))
    assert "--runs: must be in 1..1000000" in one_line(cli(db, "decompose", "--study", GROUP, "--runs", "0"))
    assert "no database at" in one_line(cli(tmp_path / "none.db", "decompose", "--study", GROUP))
    assert db.read_bytes() == before and not (tmp_path / "none.db").exists()
    with store_of(db) as store:
        assert study_summary(store, GROUP)["decomposition"] is None  # none recorded
