"""Robustness: a study re-run under each variant, and the table of which claims hold under each."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from faultlib import copy_db
from shared_stores import shared_store
from support import rows
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.config import DEFAULT
from delibctl.experiments import robustness as rb

runner = CliRunner()


def test_each_variant_changes_one_setting_and_keeps_the_seeds():
    base = DEFAULT.to_dict()
    for v in rb.VARIANTS:
        cfg = rb.variant_config(DEFAULT, v, runs=3)
        changed = {(s, k) for s, section in cfg.to_dict().items() for k, val in section.items() if base[s][k] != val}
        assert changed - {("experiment", "runs"), ("experiment", "selectors")} != set(), v.key
        assert len(changed - {("experiment", "runs"), ("experiment", "selectors")}) == 1, (v.key, changed)
        assert cfg.experiment.seed == DEFAULT.experiment.seed and cfg.experiment.runs == 3
        assert "oracle" not in cfg.experiment.selectors and "coordinated" in cfg.experiment.selectors
    scaled = {v.key: rb.variant_config(DEFAULT, v) for v in rb.VARIANTS}
    assert scaled["tolerance*2"].learning.tolerance == 2 * DEFAULT.learning.tolerance
    assert scaled["lookahead*0.5"].perception.lookahead == 0.5 * DEFAULT.perception.lookahead
    assert scaled["time_model=used"].processes.time_model == "used"


def test_the_table_puts_the_study_first_and_a_claim_missing_from_a_variant_as_a_dash():
    def summary(runs, verdicts):
        return {"experiment2": {"coordinated": {"runs": runs}},
                "claims": [{"claim": c, "verdict": v} for c, v in verdicts.items()]}

    t = rb.robustness_table(summary(100, {"a": "holds", "b": "fails"}), {"x": summary(25, {"a": "fails"})})
    assert t["columns"] == ["this study (100 runs)", "x (25 runs)"]
    assert t["rows"] == [{"claim": "a", "verdicts": ["holds", "fails"]}, {"claim": "b", "verdicts": ["fails", "-"]}]


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(shared_store(tmp_path_factory, "quick", tmp_path_factory.mktemp("robust") / "r.db"))


def test_robustness_runs_a_variant_once_and_the_report_shows_it(db, tmp_path, monkeypatch):
    args = ["--db", db, "robustness", "--variant", "tolerance*2", "--runs", "1", "--workers", "1", "--json"]
    count = _simulated(monkeypatch)
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    from delibctl.experiments.study import QUICK

    assert count["trials"] == QUICK["trials"]  # the coordinator's one run; the rest is the study's, copied
    table = json.loads(first.stdout)
    assert table["columns"] == ["this study (2 runs)", "tolerance x2 (1 runs)"]
    assert all(len(r["verdicts"]) == 2 for r in table["rows"]) and len(table["rows"]) >= 7
    # The variant is a part of the study: the study read 'running' while it ran, and is completed again.
    assert rows(Path(db), "select status from studies where name = 'quick-s1'") == [("completed",)]
    again = runner.invoke(app, args)  # recorded: not run again, same table
    assert again.exit_code == 0 and json.loads(again.stdout) == table
    listed = runner.invoke(app, ["--db", db, "runs", "list", "--json"])
    names = {r["name"] for r in json.loads(listed.stdout)}
    assert sum(n.startswith("quick-s1~tolerance*2:exp2:coordinated") for n in names) == 1
    report = runner.invoke(app, ["--db", db, "report", "-o", str(tmp_path / "rep"), "--workers", "1"])
    assert report.exit_code == 0, report.output
    assert "## Robustness" in (tmp_path / "rep" / "report.md").read_text()


def test_robustness_refuses_an_unknown_variant(db):
    result = runner.invoke(app, ["--db", db, "robustness", "--variant", "nope"])
    assert result.exit_code == 2 and result.output.startswith("error: --variant: unknown variant")


def test_robustness_refuses_a_reuse_switch_that_is_not_0_or_1(db, monkeypatch):
    monkeypatch.setenv(rb.REUSE_ENV, "yes")
    result = runner.invoke(app, ["--db", db, "robustness", "--variant", "tolerance*0.5"])
    assert result.exit_code == 2 and result.output == "error: DELIBCTL_REUSE: expected 0 or 1, got 'yes'\n"


def test_a_batch_from_before_issue_10_is_read_but_not_resumed(tmp_path):
    """Its trials came from another trial loop: continuing it would mix two sciences."""
    from delibctl.experiments.batch import Batch
    from delibctl.experiments.study import batches, quick

    cfg = quick(DEFAULT)
    batch = batches("old", cfg)[0]
    data = batch.to_dict()
    del data["config"]["evaluation"]  # what a batch stored before issue 10 looks like
    old = Batch.from_dict("old:exp1", data)
    assert old.legacy and not Batch.from_dict("new:exp1", batch.to_dict()).legacy
    db = str(tmp_path / "o.db")
    assert runner.invoke(app, ["--db", db, "reproduce", "--quick", "--name", "old", "--workers", "1"]).exit_code == 0
    import sqlite3

    con = sqlite3.connect(db)
    (text,) = con.execute("select config_json from studies where name = 'old:exp1'").fetchone()
    stored = json.loads(text)
    del stored["config"]["evaluation"]
    con.execute("update studies set config_json = ?, status = 'interrupted' where name = 'old:exp1'", (json.dumps(stored),))
    con.commit()
    con.close()
    result = runner.invoke(app, ["--db", db, "reproduce", "--name", "old", "--resume", "--workers", "1"])
    assert result.exit_code != 0 and "before its science changed" in result.output
    report = runner.invoke(app, ["--db", db, "report", "--study", "old", "-o", str(tmp_path / "rep"), "--workers", "1"])
    assert report.exit_code == 0, report.output
    assert "from before its science changed" in (tmp_path / "rep" / "report.md").read_text()


def _simulated(monkeypatch):
    """A counter of the trials run_batch simulates (not those it copies)."""
    from delibctl.experiments import batch as batch_module

    count = {"trials": 0}
    execute = batch_module.execute

    def counting(*args, **kwargs):
        for item in execute(*args, **kwargs):
            count["trials"] += 1
            yield item

    monkeypatch.setattr(batch_module, "execute", counting)
    return count


def _fingerprint(db):
    out = runner.invoke(app, ["--db", db, "db", "fingerprint", "--json"])
    assert out.exit_code == 0, out.output
    return json.loads(out.stdout)


def test_a_tolerance_variant_copies_the_runs_it_cannot_change_and_stores_what_simulating_them_stores(
        db, tmp_path, monkeypatch):
    """The guard: the variant computed the old way (every run simulated, $DELIBCTL_REUSE=0) and
    the new way (the base's runs whose selector reads no rule copied; interrupted and finished)
    give the same store."""
    from delibctl.experiments.study import stored_config

    old, new = str(tmp_path / "old.db"), str(tmp_path / "new.db")
    copy_db(db, old)  # with its write-ahead log: the fixture's last writes may be there still
    copy_db(db, new)
    args = ["robustness", "--study", "quick-s1", "--variant", "tolerance*0.5", "--workers", "1", "--json"]
    count = _simulated(monkeypatch)
    monkeypatch.setenv(rb.REUSE_ENV, "0")
    assert runner.invoke(app, ["--db", old, *args]).exit_code == 0
    every = count["trials"]
    monkeypatch.delenv(rb.REUSE_ENV)
    count["trials"] = 0
    # Interrupted in its fifth reference (held-out scoring, after training's three runs and one
    # more), then finished: it reuses what is missing, once, each run read from its base run.
    from delibctl.store import trials  # where Store.reference_trials looks reference_run up

    reference, calls = trials.reference_run, []

    def reference_then_stop(*a, **k):
        calls.append(a[2])
        if len(calls) == 5:
            raise KeyboardInterrupt
        return reference(*a, **k)

    monkeypatch.setattr(trials, "reference_run", reference_then_stop)
    assert runner.invoke(app, ["--db", new, *args]).exit_code == 130
    monkeypatch.setattr(trials, "reference_run", reference)
    assert runner.invoke(app, ["--db", new, *args]).exit_code == 0
    import sqlite3

    con = sqlite3.connect(new)
    readers = con.execute("SELECT count(*) FROM runs WHERE source_run_id IS NOT NULL").fetchone()[0]
    own = con.execute("SELECT count(*) FROM trials t JOIN runs r ON r.id = t.run_id "
                      "WHERE r.source_run_id IS NOT NULL").fetchone()[0]
    con.close()
    assert readers > 4 and own == 0  # stored once: no referencing run holds a trial row
    from delibctl.store import Store

    with Store.open(f"sqlite:///{new}", create=False) as store:
        e = stored_config(store, "quick-s1~tolerance*0.5").experiment
    # Only the coordinator reads the rule: its runs are simulated, every other run is copied.
    assert count["trials"] == e.runs * e.trials < every
    assert _fingerprint(new) == _fingerprint(old)
    check = runner.invoke(app, ["--db", new, "db", "check"])
    assert check.exit_code == 0 and "profile sets equal a replay" in check.output, check.output


def test_a_variant_simulates_a_base_run_it_cannot_trust_and_every_run_of_a_variant_that_reaches_all(
        db, tmp_path, monkeypatch):
    """A base run stored by another version or commit is simulated again, not copied; and a
    variant whose change reaches every run (the lookahead) copies nothing."""
    import sqlite3

    path = str(tmp_path / "t.db")
    copy_db(db, path)
    con = sqlite3.connect(path)
    con.execute("UPDATE runs SET package_version = '0.0.0' WHERE name = 'quick-s1:exp2:binary/01-binary'")
    # Another commit's run (its provenance says so): not this code's, simulated.
    (prov,) = con.execute("SELECT provenance_json FROM runs WHERE name = 'quick-s1:exp2:random/02-random'").fetchone()
    con.execute("UPDATE runs SET provenance_json = ? WHERE name = 'quick-s1:exp2:random/02-random'",
                (json.dumps({**json.loads(prov), "commit": "0" * 40}),))
    (binary_trials,) = con.execute("SELECT trials_planned FROM runs WHERE name = 'quick-s1:exp2:binary/01-binary'").fetchone()
    (random_trials,) = con.execute("SELECT trials_planned FROM runs WHERE name = 'quick-s1:exp2:random/02-random'").fetchone()
    con.commit()
    con.close()
    count = _simulated(monkeypatch)
    base = ["--db", path, "robustness", "--study", "quick-s1", "--workers", "1", "--json"]
    assert runner.invoke(app, [*base, "--variant", "tolerance*0.5"]).exit_code == 0
    from delibctl.experiments.study import QUICK

    assert count["trials"] == QUICK["runs"] * QUICK["trials"] + binary_trials + random_trials  # and those two
    assert rb.reuse_of("quick-s1", next(v for v in rb.VARIANTS if v.key == "lookahead*2")) is None
    assert rb.reuse_of("quick-s1", next(v for v in rb.VARIANTS if v.key == "tolerance*2")) is not None


def test_what_a_variant_may_differ_in_from_its_base_run():
    """Reuse.same_run: the variant's setting, the rule and the study's shape may differ; the
    plan (seed, stream, trials), any other setting and the batch's kind may not."""
    import doctest

    from delibctl.experiments import reuse
    from delibctl.experiments.study import batches, quick
    from delibctl.store.records import PLAN_INDEX

    assert doctest.testmod(reuse).attempted > 0 and doctest.testmod(reuse).failed == 0
    r = rb.reuse_of("s", next(v for v in rb.VARIANTS if v.key == "tolerance*2"))
    base_cfg = quick(DEFAULT)
    variant_cfg = rb.variant_config(base_cfg, next(v for v in rb.VARIANTS if v.key == "tolerance*2"), runs=3)

    def record(study, cfg, k, i=0):
        b = next(x for x in batches(study, cfg) if x.name.endswith(k))
        return json.loads(json.dumps({**b.to_dict(), PLAN_INDEX: i}))

    base, mine = record("s", base_cfg, ":exp2:binary"), record("s~tolerance*2", variant_cfg, ":exp2:binary")
    assert r.same_run(base, mine, 0) and r.same_run(record("s", base_cfg, ":exp1"), record("s~tolerance*2", variant_cfg, ":exp1"), 0)
    assert not r.same_run(base, {**mine, PLAN_INDEX: 1}, 0)
    other_seed = record("s~tolerance*2", variant_cfg.replace("experiment", seed=2), ":exp2:binary")
    other_alpha = record("s~tolerance*2", variant_cfg.replace("learning", alpha=0.5), ":exp2:binary")
    assert not r.same_run(base, other_seed, 0) and not r.same_run(base, other_alpha, 0)
    assert not r.same_run(base, {**mine, "kind": "validate"}, 0)
