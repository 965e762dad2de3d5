"""`delibctl db merge`: studies computed in other stores come home, whole, once, and checkable."""

from __future__ import annotations

import gc
import hashlib
import json
import sqlite3
from pathlib import Path

import pytest
from faultlib import at_revision
from support import cli, ok

from delibctl.config import DEFAULT
from delibctl.store import merge as merge_mod
from delibctl.store.check import check_database
from delibctl.store.fingerprint import fingerprint, study_rows
from delibctl.store.mergeplan import MergeRefused, SetFacts, StudyFacts, TargetFacts, plan_merge
from delibctl.store.mergesource import open_source
from delibctl.store.sqlstore import Store


def results(db: Path) -> dict:
    with Store.open(f"sqlite:///{db}", create=False) as store:
        return store.stored_results()


def copy(src: Path, dst: Path) -> Path:
    a, b = sqlite3.connect(src), sqlite3.connect(dst)
    a.backup(b)
    a.close()
    b.close()
    return dst


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _source(root: Path, seed: int) -> Path:
    db = root / f"src{seed}.db"
    ok(cli(db, "train", "--trials", "2", "--seed", str(seed), "--workers", "1"))
    ok(cli(db, "evaluate", "--runs", "1", "--trials", "2", "--seed", str(seed), "--workers", "1"))
    # A quick study at its smallest: every batch a study stores (what a merge must carry and
    # rename), with fewer trials in each.
    ok(cli(db, "reproduce", "--quick", "--runs", "2", "--trials", "2", "--train-trials", "6", "--seed", str(seed),
           "--name", "study", "--workers", "1"))
    # The commands ran in this process: a store they left to the garbage collector would
    # checkpoint its WAL into the file whenever it is collected (during a later test, changing
    # the bytes that test holds unchanged). Collect them now and checkpoint, so the file is
    # whole and only the merge could change it.
    gc.collect()
    con = sqlite3.connect(db)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    return db


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two stores of the same commands with different seeds: the same names, other content."""
    root = tmp_path_factory.mktemp("merge")
    return _source(root, 1), _source(root, 2)


# What a source holds: a train batch, an evaluate batch and a quick study's batches (training,
# validation, its seven selectors and the fixed arms that are not the paper's controls: every
# budget of qualitative and quantitative but their largest).
# And the study's own row (revision 0008), which its batches name as their parent.
STUDIES = 2 + 2 + 7 + 2 * (DEFAULT.processes.max_chain - 1) + 1


def studies_of(db: Path) -> dict[str, tuple[list[str], set[str]]]:
    """Study name -> (its run names, the profile sets its runs name), read through the store API."""
    with Store.open(f"sqlite:///{db}", create=False) as store:
        out = {}
        for info in store.list_studies():
            runs = store.list_runs(study=info.name)
            out[info.name] = ([r.name for r in runs], {r.profile_set for r in runs if r.profile_set})
        return out


def test_merge_into_an_empty_store_gives_the_sources_fingerprint(sources, tmp_path: Path) -> None:
    src, _ = sources
    before = sha(src)
    target = tmp_path / "t.db"
    out = cli(target, "db", "merge", str(src))
    ok(out)
    assert f"merged {STUDIES} studies" in out.stdout and "skipped 0 (already here)" in out.stdout
    assert fingerprint(results(target)) == fingerprint(results(src))
    assert sha(src) == before  # the source file is never written
    report = check_database(f"sqlite:///{target}")
    assert report.ok, report.violations
    assert len(report.checked_sets) == 2


def test_a_second_merge_adds_nothing(sources, tmp_path: Path) -> None:
    src, _ = sources
    target = tmp_path / "t.db"
    ok(cli(target, "db", "merge", str(src)))
    first = fingerprint(results(target))
    again = cli(target, "db", "merge", str(src), "--json")
    ok(again)
    data = json.loads(again.stdout)
    assert data["copied"] == [] and len(data["skipped"]) == STUDIES and data["counts"] == {}
    out = cli(target, "db", "merge", str(src))
    ok(out)
    assert "merged 0 studies" in out.stdout and f"skipped {STUDIES} (already here)" in out.stdout
    assert fingerprint(results(target)) == first


def test_a_clash_is_refused_and_a_prefix_merges_a_working_store(sources, tmp_path: Path) -> None:
    src1, src2 = sources
    target = copy(src1, tmp_path / "t.db")
    before = fingerprint(results(target))
    refused = cli(target, "db", "merge", str(src2))
    assert refused.exit_code != 0
    lines = refused.output.strip().splitlines()
    assert len(lines) == 1 and "already in the target with other content" in lines[0] and "--prefix" in lines[0]
    assert "study 'study'" in lines[0]  # the first clash: the study's own row (its seed differs), made before its batches
    assert fingerprint(results(target)) == before

    ok(cli(target, "db", "merge", str(src2), "--prefix", "B/"))
    report = check_database(f"sqlite:///{target}")
    assert report.ok, report.violations
    assert len(report.checked_sets) == 4  # each source's 'default' and 'study', the copies renamed
    ok(cli(target, "report", "--study", "B/study", "-o", str(tmp_path / "report")))
    listed = cli(target, "runs", "list", "--limit", "0")
    ok(listed)
    assert "B/study:exp2:coordinated" in listed.stdout and "study:exp2:coordinated" in listed.stdout
    shown = cli(target, "runs", "show", "B/study:exp1/01-binary")
    ok(shown)
    # Every name was renamed consistently: each source study's rows, renamed, are in the target.
    merged = results(target)
    for name, (runs, sets) in studies_of(src2).items():
        assert name in studies_of(target) or f"B/{name}" in studies_of(target)
        want = study_rows(results(src2), runs, sets)
        got = study_rows(merged, [f"B/{r}" for r in runs], [f"B/{s}" for s in sets])
        assert {t: [_unprefixed(t, r) for r in rows] for t, rows in got.items()} == want, name
    # And merging the same source under the same prefix again adds nothing.
    again = cli(target, "db", "merge", str(src2), "--prefix", "B/")
    ok(again)
    assert f"skipped {STUDIES} (already here)" in again.stdout


def _unprefixed(table: str, row: tuple) -> tuple:
    return (row[0].removeprefix("B/"), *row[1:])


def test_two_sources_merged_into_one_store_keep_each_studys_rows(sources, tmp_path: Path) -> None:
    src1, src2 = sources
    target = tmp_path / "t.db"
    ok(cli(target, "db", "merge", str(src1), "--prefix", "one/"))
    ok(cli(target, "db", "merge", str(src2), "--prefix", "two/"))
    merged = results(target)
    for prefix, src in (("one/", src1), ("two/", src2)):
        source = results(src)
        for name, (runs, sets) in studies_of(src).items():
            want = study_rows(source, runs, sets)
            got = study_rows(merged, [prefix + r for r in runs], [prefix + s for s in sets])
            assert {t: [(r[0].removeprefix(prefix), *r[1:]) for r in rows] for t, rows in got.items()} == want, name
            assert any(want.values()) or not runs  # a study's own row holds no runs: its batches do
    report = check_database(f"sqlite:///{target}")
    assert report.ok, report.violations


def test_start_markers_are_translated_to_the_targets_sample_ids(sources, tmp_path: Path) -> None:
    """A reset set replays from its marker's watermark: a sample id, which the merge must move."""
    src1, _ = sources
    src = tmp_path / "reset.db"
    ok(cli(src, "train", "--process", "binary", "--trials", "1", "--profiles", "r", "--name", "r1", "--workers", "1"))
    ok(cli(src, "profiles", "reset", "r", "--yes"))
    ok(cli(src, "train", "--process", "qualitative", "--trials", "1", "--profiles", "r", "--name", "r2",
           "--workers", "1"))
    target = copy(src1, tmp_path / "t.db")  # thousands of samples already: every copied id moves
    ok(cli(target, "db", "merge", str(src)))
    report = check_database(f"sqlite:///{target}")
    assert report.ok, report.violations
    assert "r" in report.checked_sets


def test_a_failure_mid_merge_writes_nothing(sources, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src1, src2 = sources
    target = copy(src1, tmp_path / "t.db")
    before = sha(target), fingerprint(results(target))
    real = merge_mod._copy_samples

    def copy_then_fail(*args, **kwargs):  # type: ignore[no-untyped-def]
        real(*args, **kwargs)  # studies, runs, trials and samples are in the transaction by now
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(merge_mod, "_copy_samples", copy_then_fail)
    with Store.open(f"sqlite:///{target}", create=False) as store, open_source(
            f"sqlite:///{src2}", f"sqlite:///{target}") as source:
        with pytest.raises(RuntimeError, match="disk on fire"):
            store.merge_from(source, prefix="B/")
    assert fingerprint(results(target)) == before[1]
    assert check_database(f"sqlite:///{target}").ok
    with Store.open(f"sqlite:///{target}", create=False) as store:
        assert not [s for s in store.list_studies() if s.name.startswith("B/")]


def test_a_live_learner_in_the_target_is_refused(sources, tmp_path: Path) -> None:
    src1, _ = sources
    target = tmp_path / "t.db"
    with Store.open(f"sqlite:///{target}", create=True) as store:
        store.create_study(name="mine", config={}, seed=1)
        store.create_run(name="mine-run", kind="train", selector="binary", process="binary", profile_set="default",
                         learn=True, config={}, seed=1, run_index=0, trials_planned=1, study="mine")
    out = cli(target, "db", "merge", str(src1))
    assert out.exit_code != 0
    assert "being learnt into by run 'mine-run'" in out.output


@pytest.mark.parametrize("case", ["missing", "directory", "not-a-store", "same", "old-revision"])
def test_bad_sources_are_one_line_and_write_nothing(case: str, tmp_path: Path) -> None:
    target = tmp_path / "t.db"
    source = tmp_path / "s.db"
    expected = {"missing": "no store at", "directory": "is a directory", "not-a-store": "not a delibctl database",
                "same": "is the target store itself", "old-revision": "db upgrade"}[case]
    if case == "directory":
        source.mkdir()
    elif case == "not-a-store":
        source.write_text("hello\n" * 50)
    elif case == "same":
        ok(cli(target, "train", "--trials", "1", "--process", "binary", "--workers", "1"))
        source = target
    elif case == "old-revision":
        at_revision(source, "0003")
    before = sha(target) if target.exists() else None
    out = cli(target, "db", "merge", str(source))
    assert out.exit_code != 0
    lines = out.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and expected in lines[0], out.output
    assert (sha(target) if target.exists() else None) == before  # not created, not written
    if case == "old-revision":
        assert f"--db {source} db upgrade" in lines[0]


def _study(name: str, digest: str = "d", runs: tuple[str, ...] = (), reads: tuple[str, ...] = (),
           learns: tuple[str, ...] = ()) -> StudyFacts:
    return StudyFacts(name, digest, runs or (f"{name}/01",), reads, learns)


def test_plan_a_set_learnt_by_studies_of_which_only_some_are_new_is_refused() -> None:
    studies = [_study("a", learns=("p",)), _study("b", learns=("p",))]
    sets = [SetFacts("p", "x")]
    with pytest.raises(MergeRefused, match="only some are new"):
        plan_merge(studies, sets, TargetFacts({"a": "d"}, {}, {}))
    plan = plan_merge(studies, sets, TargetFacts({}, {}, {}))
    assert plan.copy == ("a", "b") and plan.sets == ("p",)
    assert plan_merge(studies, sets, TargetFacts({"a": "d", "b": "d"}, {}, {"p": "x"})).skip == ("a", "b")


def test_plan_reading_an_identical_set_is_fine_learning_into_it_is_not() -> None:
    sets = [SetFacts("p", "x")]
    target = TargetFacts({}, {}, {"p": "x"})
    assert plan_merge([_study("e", reads=("p",))], sets, target).sets == ()
    with pytest.raises(MergeRefused, match="learns into profile set 'p'"):
        plan_merge([_study("t", learns=("p",))], sets, target)
    with pytest.raises(MergeRefused, match="profile set 'p' is already in the target with other content"):
        plan_merge([_study("e", reads=("p",))], sets, TargetFacts({}, {}, {"p": "y"}))


def test_plan_a_run_name_taken_by_another_study_is_a_clash() -> None:
    with pytest.raises(MergeRefused, match="run 'a/01' is already in the target \\(of study 'z'\\)"):
        plan_merge([_study("a")], [], TargetFacts({}, {"a/01": "z"}, {}))
