"""Bookkeeping (issue 28): rename, delete, archive, tags and notes, refusing what would break an
invariant (``db check`` passes after every allowed operation); default names that do not
collide; every run records where it ran, and the fingerprint ignores it."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from support import cli, rows, run_ok

from delibctl.coordination.profiles import ProfileTable
from delibctl.store import Store, StoreError
from delibctl.store.check import check_database
from delibctl.store.fingerprint import fingerprint
from delibctl.store.records import parse_tag


@pytest.fixture
def store(store_url: str) -> Iterator[Store]:
    with Store.open(store_url, create=True) as s:
        yield s


def _batch(s: Store, name: str, *, learn_into: str | None = None, runs: int = 2, parent: str | None = None,
           provenance: dict[str, object] | None = None) -> list[int]:
    s.create_study(name=name, config={}, seed=1, kind="train", parent=parent)
    ids = []
    for k in range(runs):  # one after the other: a set has one learner at a time
        ids.append(s.create_run(name=f"{name}/{k:02d}", kind="train", selector="binary", process="binary",
                                profile_set=learn_into, learn=learn_into is not None, config={}, seed=1,
                                run_index=k, trials_planned=1, study=name, provenance=provenance))
        s.set_run_status(ids[-1], "completed")
    s.set_study_status(name, "completed")
    return ids


# --------------------------------------------------------------------------- the store


def test_rename_takes_the_runs_and_their_snapshots_along_and_refuses_a_taken_name(store: Store) -> None:
    first, _ = _batch(store, "a", learn_into="p")
    store.ensure_profile_set("p")
    store.snapshot_profiles("p", "a/00@1", first, 1, ProfileTable())
    _batch(store, "b")
    with pytest.raises(StoreError, match="'b' already exists"):
        store.rename_study("a", "b")
    store.rename_study("a", "c")
    assert store.find_study("a") is None and store.get_study("c").status == "completed"
    assert [r.name for r in store.list_runs(study="c")] == ["c/00", "c/01"]
    assert [label for label, _, _ in store.load_snapshots("p")] == ["c/00@1"]


def test_a_part_is_renamed_deleted_and_archived_only_with_what_it_belongs_to(store: Store) -> None:
    store.create_study(name="S", config={}, seed=1, kind="study")
    _batch(store, "S:exp1", parent="S")
    for action in (lambda: store.rename_study("S:exp1", "x"), lambda: store.delete_studies(["S:exp1"]),
                   lambda: store.archive_study("S:exp1")):
        with pytest.raises(StoreError, match="'S:exp1' is part of 'S'"):
            action()
    with pytest.raises(StoreError, match="has parts"):
        store.rename_study("S", "T")
    gone = store.delete_studies(["S"])
    assert gone == {"studies": ["S", "S:exp1"], "runs": ["S:exp1/00", "S:exp1/01"], "profile_sets": []}
    assert store.list_studies() == [] and store.list_runs() == []


def test_delete_refuses_the_runs_a_profile_set_was_learnt_from_unless_the_set_goes_too(store: Store) -> None:
    _batch(store, "a", learn_into="p")
    store.ensure_profile_set("p")
    with pytest.raises(StoreError, match="profile set 'p' was learnt from these runs"):
        store.delete_studies(["a"])
    _batch(store, "b", learn_into="p")
    with pytest.raises(StoreError, match="also learnt by run 'b/00'"):
        store.delete_studies(["a"], with_profiles=True)
    assert len(store.list_runs()) == 4  # refused: nothing written
    gone = store.delete_studies(["a", "b"], with_profiles=True)
    assert gone["profile_sets"] == ["p"] and store.profile_set_names() == []


def test_a_batch_with_a_live_run_is_neither_renamed_nor_deleted(store: Store) -> None:
    store.create_study(name="live", config={}, seed=1, kind="train")
    store.create_run(name="live", kind="train", selector="binary", process="binary", profile_set=None, learn=False,
                     config={}, seed=1, run_index=0, trials_planned=1, study="live")
    for action in (lambda: store.rename_study("live", "x"), lambda: store.delete_studies(["live"])):
        with pytest.raises(StoreError, match="run 'live' is running"):
            action()


def test_tags_notes_and_archive_are_read_back_by_any_reader(store: Store) -> None:
    _batch(store, "a")
    store.tag_study("a", add=dict(map(parse_tag, ["paper", "exp=1"])))
    store.tag_study("a", add={"exp": "2"})  # a key given again is replaced
    store.note_study("a", "first try")
    store.archive_study("a")
    info = store.get_study("a")
    assert (info.tag_labels, info.note, info.archived_at is not None) == (["exp=2", "paper"], "first try", True)
    assert info.has_tag("exp") and info.has_tag("exp=2") and not info.has_tag("exp=1") and info.has_tag("paper")
    store.tag_study("a", remove=["paper"])
    with pytest.raises(StoreError, match="has no tag 'paper'"):
        store.tag_study("a", remove=["paper"])
    store.archive_study("a", False)
    store.note_study("a", None)
    info = store.get_study("a")
    assert (info.tag_labels, info.note, info.archived_at) == (["exp=2"], None, None)


def test_runs_record_where_they_ran_and_the_fingerprint_does_not(tmp_path: Path) -> None:
    from test_store import make_trial

    digests = []
    for k, host in enumerate(("one", "two")):
        where = {"commit": f"{k}" * 40, "dirty": bool(k), "python": f"3.1{k}", "pymunk": "7", "numpy": "2",
                 "sqlalchemy": "2", "host": host}
        with Store.open(f"sqlite:///{tmp_path / f'{host}.db'}", create=True) as s:
            store_run = _batch(s, "a", runs=1, provenance=where)[0]
            s.save_trials(store_run, [(0, make_trial(3, 2))], None, None, None)
            assert s.get_run("a/00").provenance == where
            digests.append(fingerprint(s.stored_results())["sha256"])
    assert digests[0] == digests[1]


def test_merge_copies_tags_notes_and_provenance(tmp_path: Path) -> None:
    src, dst = f"sqlite:///{tmp_path / 'src.db'}", f"sqlite:///{tmp_path / 'dst.db'}"
    with Store.open(src, create=True) as s:
        _batch(s, "a", provenance={"host": "h"})
        s.tag_study("a", add={"paper": None})
        s.note_study("a", "n")
    with Store.open(dst, create=True) as t, Store.open(src, create=False) as s:
        t.merge_from(s)
        info = t.get_study("a")
        assert (info.tag_labels, info.note, t.get_run("a/00").provenance) == (["paper"], "n", {"host": "h"})


# --------------------------------------------------------------------------- the commands


def _check(db: Path) -> None:
    report = check_database(f"sqlite:///{db}")
    assert report.ok, report.violations


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("bk") / "d.db"
    args = ["train", "--process", "binary", "--trials", "2", "--workers", "1", "--json"]
    run_ok(db, *args)
    run_ok(db, *args, "--profiles", "big")  # was refused: train-binary-s1 exists
    again = run_ok(db, *args)
    assert "a batch named 'train-binary-s1' exists: this one is train-binary-s1-2" in again.stderr
    return db


def _names(db: Path, *args: str) -> list[str]:
    return [r["name"] for r in json.loads(run_ok(db, "studies", "list", "--json", *args).stdout)]


def test_default_names_name_the_profile_set_or_take_a_numbered_suffix(trained: Path) -> None:
    assert _names(trained) == ["train-binary-s1", "train-binary-big-s1", "train-binary-s1-2"]
    assert json.loads(run_ok(trained, "runs", "show", "train-binary-big-s1", "--json").stdout)["profile_set"] == "big"


def test_batches_commands_each_leave_a_store_db_check_passes(tmp_path: Path, trained: Path) -> None:
    import sqlite3

    db = tmp_path / "d.db"
    # A copy of the module's store with sqlite3's backup API (its WAL included, which a byte copy misses).
    with sqlite3.connect(trained) as src, sqlite3.connect(db) as dst:
        src.backup(dst)
    run_ok(db, "batches", "tag", "train-binary-s1", "paper", "exp=1")
    run_ok(db, "batches", "note", "train-binary-s1", "the first try")
    _check(db)
    assert _names(db, "--tag", "paper") == _names(db, "--tag", "exp=1") == ["train-binary-s1"]
    assert _names(db, "--tag", "exp=2") == []
    assert {r["study"] for r in json.loads(run_ok(db, "runs", "list", "--json", "--tag", "paper").stdout)} == {
        "train-binary-s1"}
    shown = run_ok(db, "runs", "show", "train-binary-s1").stdout
    assert "tags           exp=1 paper" in shown and "note           train-binary-s1: the first try" in shown
    assert "host" in shown and "python" in shown
    assert json.loads(run_ok(db, "runs", "show", "train-binary-s1", "--json").stdout)["provenance"]["python"]
    run_ok(db, "batches", "rename", "train-binary-s1-2", "mine")
    _check(db)
    run_ok(db, "batches", "archive", "mine")
    assert "mine" not in _names(db) and _names(db, "--archived") == ["mine"] and "mine" in _names(db, "--all")
    assert "mine" not in {r["study"] for r in json.loads(run_ok(db, "runs", "list", "--json").stdout)}
    run_ok(db, "batches", "unarchive", "mine")
    assert "mine" in _names(db)
    refused = cli(db, "batches", "delete", "train-binary-big-s1", "--yes")
    assert refused.exit_code == 2 and "pass --with-profiles" in refused.output and "Traceback" not in refused.output
    assert "train-binary-big-s1" in _names(db)
    out = run_ok(db, "batches", "delete", "train-binary-big-s1", "--yes", "--with-profiles").stdout
    assert "profile set(s) big" in out
    assert rows(db, "SELECT count(*) FROM profile_sets WHERE name = 'big'") == [(0,)]
    _check(db)
    for args, said in ((["rename", "mine", "train-binary-s1"], "already exists"),
                       (["rename", "nothing", "x"], "no batch or study named 'nothing'"),
                       (["tag", "mine", "=x"], "a tag is key=value or a word"),
                       (["untag", "mine", "absent"], "has no tag 'absent'")):
        result = cli(db, "batches", *args)
        assert result.exit_code != 0 and "error: " in result.output and said in result.output, result.output
    _check(db)


def test_runs_stored_before_revision_0009_show_provenance_not_recorded(tmp_path: Path) -> None:
    from faultlib import at_revision

    from delibctl.store.versions import upgrade

    db = tmp_path / "d.db"
    at_revision(db, "0008")
    from sqlalchemy import create_engine, text

    engine = create_engine(f"sqlite:///{db}")
    with engine.begin() as conn:
        conn.execute(text("INSERT INTO studies (name, config_json, seed, status, created_at, updated_at, kind) VALUES "
                          "('old', '{}', 1, 'running', '2024-01-01 00:00:00', '2024-01-01 00:00:00', 'train')"))
        conn.execute(text(
            "INSERT INTO runs (name, study_id, kind, selector, learn, config_json, seed, run_index, trials_planned, "
            "package_version, status, created_at, updated_at) VALUES ('old', 1, 'train', 'binary', 0, '{}', 1, 0, 1, "
            "'0.0.1', 'interrupted', '2024-01-01 00:00:00', '2024-01-01 00:00:00')"))
    engine.dispose()
    upgrade(f"sqlite:///{db}")
    _check(db)
    assert "ran on         not recorded" in run_ok(db, "runs", "show", "old").stdout
    # The store: a batch left 'running' by an old delibctl while its run is interrupted.
    run_ok(db, "runs", "list")  # what a user lists first marks it, as it marks stale runs
    with Store.open(f"sqlite:///{db}", create=False) as s:
        info = s.get_study("old")
    assert (info.status, info.tags, info.note, info.archived_at) == ("interrupted", (), None, None)


def test_the_commit_comes_from_the_checkout_or_from_what_pip_installed_from_a_repository(tmp_path: Path) -> None:
    from delibctl.experiments.environment import source_commit, vcs_commit

    # Run from this checkout (an editable install, as tests run): its HEAD, dirty or not.
    here = Path(__file__).resolve().parents[1] / "delibctl"
    commit, dirty = source_commit(here)
    if (here.parent / ".git").exists():
        assert commit is not None and len(commit) == 40 and dirty in (True, False)
    # A folder in no checkout of delibctl records nothing rather than some other repository's commit.
    assert source_commit(tmp_path) == (None, None)
    # pip install git+URL@REV writes the commit it checked out (PEP 610); a folder install does not.
    assert vcs_commit({"url": "https://example.org/d.git", "vcs_info": {"vcs": "git", "commit_id": "ab" * 20}}) == "ab" * 20
    assert vcs_commit({"url": "file:///src/delibctl", "dir_info": {}}) is None
