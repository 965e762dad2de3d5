"""Issue 30, item 2: a robustness variant's reused run reads its base run's trial rows (revision
0011, ``runs.source_run_id``) instead of storing copies, and every reader sees what the copies
showed: the same ``db fingerprint``, counts, samples, `db check`, merge, delete and export."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from faultlib import at_revision, copy_db
from shared_stores import shared_store
from support import cli, ok, rows
from test_store import execute, make_trial, new_run, url_of
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.coordination.profiles import ProfileTable
from delibctl.store import Store, StoreError, upgrade

runner = CliRunner()


@pytest.fixture
def store(store_url: str) -> Iterator[Store]:
    """A fresh store on each database delibctl supports (conftest.py: SQLite, PostgreSQL)."""
    s = Store.open(store_url, create=True)
    yield s
    s.close()


def _trials(n: int = 4) -> list[tuple[int, Any]]:
    return [(i, dataclasses.replace(make_trial(10 + i, 3 + i), touched=i == 1, goal_bound=True, reachable=None))
            for i in range(n)]


def _source(store: Store, name: str = "src", study: str | None = None) -> int:
    run = new_run(store, name, trials_planned=4, **({"study": study} if study else {}))
    store.save_trials(run, _trials(), f"set-{name}", ProfileTable(), 0.1)
    store.set_run_status(run, "completed")
    return run


def _view(store: Store, run: int) -> tuple[Any, ...]:
    """What the readers give of a run: its trials, samples, counts (no ids)."""
    info = store.get_run(run)
    trials = [dataclasses.astuple(t)[1:] if dataclasses.is_dataclass(t) else tuple(t)[1:]
              for t in store.trials_for_runs([run])]
    samples = [tuple(r)[1:] for r in store.samples_for_runs([run], features=True).tolist()]
    # As text: a sample's propensity is NaN where not recorded, and NaN != NaN.
    return info.trials_done, info.interceptions, sorted(store.done_trial_indices(run)), trials, repr(samples)


def test_a_reference_reads_what_a_copy_stores_in_one_row(store: Store) -> None:
    source = _source(store)
    copied, referenced = new_run(store, "copy", trials_planned=4), new_run(store, "ref", trials_planned=4)
    got_copy = store.copy_trials(source, copied, [0, 1, 2], "set-copy", ProfileTable(), 0.1)
    store.snapshot_profiles("set-copy", "copy@3", copied, 3, got_copy)  # type: ignore[arg-type]
    got_copy = store.copy_trials(source, copied, [3], "set-copy", got_copy, 0.1)
    got_ref = store.reference_trials(source, referenced, "set-ref", ProfileTable(), 0.1, [("ref@3", 3)])
    assert got_ref == got_copy == store.load_profiles("set-ref") and len(got_ref) > 0
    assert _view(store, referenced) == _view(store, copied) and _view(store, referenced)[0] == 4
    assert [(t, p) for _, t, p in store.load_snapshots("set-ref")] == [
        (t, p) for _, t, p in store.load_snapshots("set-copy")]
    # Stored once: the referencing run holds no trial rows, only its reference.
    assert execute(store, "SELECT count(*) FROM trials WHERE run_id = :r", r=referenced) == [(0,)]
    assert execute(store, "SELECT source_run_id FROM runs WHERE id = :r", r=referenced) == [(source,)]
    # Both the batch views and the fingerprint list it as the copy is listed.
    results = store.stored_results()
    for table in ("trials", "samples"):
        assert [r[1:] for r in results[table] if r[0] == "ref"] == [r[1:] for r in results[table] if r[0] == "copy"]
    # The retry resolver: after an unanswered commit the reference is found stored.
    from delibctl.store.sqlstore import _RESOLVERS

    assert _RESOLVERS["reference_trials"](store, source, referenced, "set-ref", got_ref) == (True, got_ref)
    other = new_run(store, "other", trials_planned=4)
    assert _RESOLVERS["reference_trials"](store, source, other, None, None) == (False, None)


def test_db_check_replays_a_set_through_its_references_and_a_reset_set_gets_copies(store: Store) -> None:
    """`db check` replays a set from the samples after its last reset: a run that learns a
    source's samples into a set reset since them stores copies (new ids after the marker)."""
    from delibctl.config import DEFAULT
    from delibctl.store.check import check_database

    alpha = DEFAULT.learning.alpha  # what `db check` reads from the runs' config
    source = _source(store)
    store.ensure_profile_set("set-late")
    store.reset_profiles("set-late")  # after the source's samples, before the run that learns them
    fresh, after_reset = new_run(store, "fresh", trials_planned=4), new_run(store, "late", trials_planned=4)
    a = store.reference_trials(source, fresh, "set-fresh", ProfileTable(), alpha)
    b = store.reference_trials(source, after_reset, "set-late", ProfileTable(), alpha)
    assert a == b and len(a) > 0  # type: ignore[arg-type]
    assert execute(store, "SELECT name, source_run_id FROM runs WHERE id IN (:a, :b) ORDER BY id",
                   a=fresh, b=after_reset) == [("fresh", source), ("late", None)]
    assert execute(store, "SELECT count(*) FROM trials WHERE run_id = :r", r=after_reset) == [(4,)]
    assert _view(store, after_reset) == _view(store, fresh)
    report = check_database(store.url)
    assert {"set-fresh", "set-late"} <= set(report.checked_sets), report.violations


def test_an_unanswered_commit_of_a_reference_is_found_stored_and_not_redone(tmp_path: Path) -> None:
    """The reference's COMMIT is done and its answer lost: redoing it would refuse (the run reads
    another run already); the resolver finds it stored and returns the set as stored, once."""
    from sqlalchemy import event
    from sqlalchemy.orm import Session
    from test_db_loss import UnansweredCommit

    store = Store.open(url_of(tmp_path / "s.db"), create=True, busy_timeout_ms=50)
    store.retry_s = 30
    store.retry.sleep = lambda _s: None
    hook = UnansweredCommit(times=0)
    event.listen(Session, "after_commit", hook)
    try:
        source = _source(store)
        run = new_run(store, "ref", trials_planned=4)
        hook.left = 1
        got = store.reference_trials(source, run, "set-ref", ProfileTable(), 0.1, [("ref@2", 2)])
        assert hook.left == 0 and store.retry.losses == 1
        assert got == store.load_profiles("set-ref") and len(got) > 0  # type: ignore[arg-type]
        assert [(label, done) for label, done, _ in store.load_snapshots("set-ref")] == [("ref@2", 2)]
        assert execute(store, "SELECT source_run_id FROM runs WHERE id = :r", r=run) == [(source,)]
    finally:
        event.remove(Session, "after_commit", hook)
        store.close()


def test_a_reference_is_refused_unless_the_source_is_complete_and_the_run_empty(store: Store) -> None:
    source = _source(store)
    unfinished = new_run(store, "half", trials_planned=4)
    store.save_trials(unfinished, _trials(2), "set-half", None, None)
    target = new_run(store, "target", trials_planned=4)
    with pytest.raises(StoreError, match="only a completed run's trials are read"):
        store.reference_trials(unfinished, target, None, None, None)
    with pytest.raises(StoreError, match="has trials of its own"):
        store.reference_trials(source, unfinished, None, None, None)
    store.reference_trials(source, target, None, None, None)
    with pytest.raises(StoreError, match="reads the trials of another run already"):
        store.reference_trials(source, target, None, None, None)
    # A reader of a reader reads the first source: one hop.
    second = new_run(store, "second", trials_planned=4)
    store.reference_trials(target, second, None, None, None)
    assert execute(store, "SELECT source_run_id FROM runs WHERE id = :r", r=second) == [(source,)]
    assert _view(store, second) == _view(store, target) == _view(store, source)
    # What `db check` says of a reference gone wrong (written behind the store's back).
    from delibctl.store.check import check_database

    assert not [v for v in check_database(store.url).violations if "reads" in v]
    execute(store, "UPDATE runs SET source_run_id = :t WHERE id = :r", t=unfinished, r=second)
    execute(store, "UPDATE runs SET source_run_id = :s WHERE id = :r", s=source, r=unfinished)
    said = [v for v in check_database(store.url).violations if "reads" in v]
    assert said == ["run 'half': reads the trials of run 'src' but has 2 of its own",
                    "run 'second': reads run 'half', which reads another run's trials (one hop only)",
                    "run 'second': reads run 'half', running with 4 planned trials (a completed run of 4 only)"]


def test_deleting_the_source_copies_its_rows_into_the_runs_that_read_them_first(store: Store) -> None:
    store.create_study(name="base", config={}, seed=1)
    store.create_study(name="other", config={}, seed=1)
    source = _source(store, "src", "base")
    reader = new_run(store, "reader", trials_planned=4, study="other", learn=False, profile_set=None)
    store.reference_trials(source, reader, None, None, None)
    before = _view(store, reader)
    rows_before = [r[1:] for r in store.stored_results()["samples"] if r[0] == "reader"]
    gone = store.delete_studies(["base"], with_profiles=True)
    assert gone["materialised"] == ["reader"] and gone["runs"] == ["src"]
    assert _view(store, reader) == before
    assert [r[1:] for r in store.stored_results()["samples"] if r[0] == "reader"] == rows_before
    assert execute(store, "SELECT source_run_id FROM runs WHERE id = :r", r=reader) == [(None,)]
    assert execute(store, "SELECT count(*) FROM trials WHERE run_id = :r", r=reader) == [(4,)]


# ----------------------------------------------------------------- a variant study, end to end


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return shared_store(tmp_path_factory, "quick", tmp_path_factory.mktemp("ref") / "base.db")


def _variant(base: Path, path: Path, monkeypatch: pytest.MonkeyPatch, *, reference: bool) -> str:
    from delibctl.experiments import reuse

    copy_db(base, path)
    monkeypatch.setattr(reuse, "REFERENCE", reference)
    out = runner.invoke(app, ["--db", str(path), "robustness", "--study", "quick-s1", "--variant", "tolerance*2",
                              "--workers", "1", "--json"])
    assert out.exit_code == 0, out.output
    return out.stdout


def _fp(db: Path | str) -> dict[str, Any]:
    return json.loads(ok(cli(db, "db", "fingerprint", "--json")).stdout)


@pytest.fixture(scope="module")
def pair(base: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str, str]:
    """The variant stored the copying way (before revision 0011's references) and the referencing way."""
    mp = pytest.MonkeyPatch()
    try:
        folder = tmp_path_factory.mktemp("pair")
        copied, referenced = folder / "copy.db", folder / "ref.db"
        table_copy = _variant(base, copied, mp, reference=False)
        table_ref = _variant(base, referenced, mp, reference=True)
    finally:
        mp.undo()
    return copied, referenced, table_copy, table_ref


def test_the_variants_fingerprint_summary_and_runs_are_the_copying_paths(pair: tuple[Path, Path, str, str]) -> None:
    copied, referenced, table_copy, table_ref = pair
    assert _fp(referenced) == _fp(copied)
    assert table_ref == table_copy  # the robustness table, from the variant's summary
    skip = {"id", "created_at", "updated_at", "heartbeat_at", "source_run_id", "reads_trials_of"}

    def listed(db: Path, *only: str) -> list[dict[str, Any]]:
        return [{k: v for k, v in r.items() if k not in skip}
                for r in json.loads(ok(cli(db, "runs", "list", *only, "--json")).stdout)]

    assert listed(referenced) == listed(copied)
    # One batch's or one study's runs alone: their counts too (only their rows are counted).
    for study in ("quick-s1~tolerance*2:exp1", "quick-s1~tolerance*2"):
        assert listed(referenced, "--study", study) == listed(copied, "--study", study), study
    name = "quick-s1~tolerance*2:exp1/01-binary"
    shown = [json.loads(ok(cli(db, "runs", "show", name, "--json")).stdout) for db in (copied, referenced)]
    first, second = ({k: v for k, v in s.items() if k not in skip} for s in shown)
    assert first == second and first["trials_done"] == first["trials_planned"]
    # ... except that the reader says whose rows it reads, and the copy reads its own.
    source = "quick-s1:exp1/01-binary"
    assert shown[1]["reads_trials_of"] == source and shown[1]["source_run_id"] is not None
    assert "reads_trials_of" not in shown[0] and shown[0]["source_run_id"] is None
    assert f"trials of      run {source} (id {shown[1]['source_run_id']})" in ok(cli(referenced, "runs", "show", name)).stdout
    for db in (copied, referenced):
        assert "profile sets equal a replay" in ok(cli(db, "db", "check")).stdout


def test_no_trial_row_is_stored_twice(pair: tuple[Path, Path, str, str]) -> None:
    copied, referenced, _, _ = pair
    readers = rows(referenced, "SELECT count(*) FROM runs WHERE source_run_id IS NOT NULL")[0][0]
    assert readers > 0
    # Not one trial row under a referencing run; every trial row is the base's or simulated.
    assert rows(referenced, "SELECT count(*) FROM trials t JOIN runs r ON r.id = t.run_id "
                            "WHERE r.source_run_id IS NOT NULL") == [(0,)]
    (own,) = rows(referenced, "SELECT count(*) FROM trials")[0]
    (copies,) = rows(copied, "SELECT count(*) FROM trials")[0]
    (read,) = rows(referenced, "SELECT sum(s.trials_planned) FROM runs r JOIN runs s ON s.id = r.source_run_id")[0]
    assert own + read == copies and read > 0
    assert _fp(referenced)["tables"]["trials"]["rows"] == copies


def test_the_variants_summary_and_profile_export_are_the_copys(pair: tuple[Path, Path, str, str],
                                                               tmp_path: Path) -> None:
    """What `report --study` and `profiles export` give of the variant (the report's summary,
    every figure's numbers; the set its reused training learnt)."""
    from delibctl.experiments.summary import study_summary

    copied, referenced, _, _ = pair
    summaries, exports = [], []
    for db in (copied, referenced):
        with Store.open(url_of(db), create=False) as s:
            summaries.append(json.dumps(study_summary(s, "quick-s1~tolerance*2"), sort_keys=True, default=str))
        out = tmp_path / f"{db.stem}.json"
        ok(cli(db, "profiles", "export", "quick-s1~tolerance*2", "-o", str(out)))
        exports.append(json.loads(out.read_text()))
    assert summaries[0] == summaries[1] and '"coordinated"' in summaries[0]
    assert exports[0] == exports[1] and exports[0]


def test_merging_a_store_with_references_keeps_its_fingerprint(pair: tuple[Path, Path, str, str],
                                                               tmp_path: Path) -> None:
    """Into an empty store, and again under a prefix beside itself: the references are written as
    the runs' own rows (materialised) and every row is kept; a second merge adds nothing."""
    copied, referenced, _, _ = pair
    whole = tmp_path / "whole.db"
    ok(cli(whole, "db", "merge", str(referenced)))
    assert _fp(whole) == _fp(referenced) == _fp(copied)
    assert rows(whole, "SELECT count(*) FROM runs WHERE source_run_id IS NOT NULL") == [(0,)]
    again = json.loads(ok(cli(whole, "db", "merge", str(referenced), "--json")).stdout)
    assert again["copied"] == [] and len(again["skipped"]) > 16, again
    ok(cli(whole, "db", "merge", str(referenced), "--prefix", "p-"))
    mine = _results(referenced)
    merged = _results(whole)
    for table in ("trials", "samples", "runs"):
        assert [(r[0][2:], *r[1:]) for r in merged[table] if str(r[0]).startswith("p-")] == mine[table]
    assert "profile sets equal a replay" in ok(cli(whole, "db", "check")).stdout


def _results(db: Path) -> dict[str, list[tuple[Any, ...]]]:
    with Store.open(url_of(db), create=False) as s:
        return s.stored_results()


def test_deleting_the_base_study_deletes_its_variants_with_it(pair: tuple[Path, Path, str, str],
                                                             tmp_path: Path) -> None:
    _, referenced, _, _ = pair
    db = tmp_path / "d.db"
    copy_db(referenced, db)
    ok(cli(db, "batches", "delete", "quick-s1", "--with-profiles", "--yes"))
    assert rows(db, "SELECT count(*) FROM runs") == [(0,)] and rows(db, "SELECT count(*) FROM trials") == [(0,)]
    ok(cli(db, "db", "check"))


def test_upgrade_from_0010_keeps_the_data_and_reads_every_run_as_its_own(base: Path, tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    at_revision(db, "0010")
    fresh = tmp_path / "fresh.db"
    ok(cli(fresh, "db", "merge", str(base)))  # the base study's rows in a head store
    # The same rows in a 0010 store: copy every shared column, then upgrade.
    import sqlite3

    con = sqlite3.connect(db)
    con.execute("ATTACH DATABASE ? AS src", (str(fresh),))
    for table in ("knowledge", "studies", "profile_sets", "profiles", "runs", "trials", "samples",
                  "profile_snapshots", "snapshot_entries"):
        cols = [r[1] for r in con.execute(f"PRAGMA main.table_info({table})")]
        con.execute(f"INSERT INTO main.{table} ({', '.join(cols)}) SELECT {', '.join(cols)} FROM src.{table}")
    con.commit()
    con.execute("DETACH DATABASE src")
    con.close()
    before = _fp(fresh)
    assert upgrade(url_of(db)) is not None
    assert rows(db, "SELECT version_num FROM delibctl_schema_version") == [("0011",)]
    assert rows(db, "SELECT count(*) FROM runs WHERE source_run_id IS NOT NULL") == [(0,)]
    assert _fp(db) == before
    ok(cli(db, "db", "check"))
