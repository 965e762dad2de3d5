"""A batch's status is true (issue 28): interrupted the moment its last run is, running again on
resume, completed at the end; a study above it follows; a resumed progress bar counts on from
what is stored."""

from __future__ import annotations

import json
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from faultlib import HOLD_ENV, Proc, cli_env, run_cli
from support import run_ok

from delibctl.store import Store
from delibctl.store.check import check_database


@pytest.fixture
def store(store_url: str) -> Iterator[Store]:
    with Store.open(store_url, create=True) as s:
        yield s


def _run(s: Store, name: str, study: str) -> int:
    return s.create_run(name=name, kind="train", selector="binary", process="binary", profile_set=None, learn=False,
                        config={}, seed=1, run_index=0, trials_planned=3, study=study)


def _status(s: Store, name: str) -> str:
    return s.get_study(name).status


def test_a_batch_is_interrupted_the_moment_its_last_running_run_is_and_running_again_on_resume(store: Store) -> None:
    store.create_study(name="b", config={}, seed=1, kind="train")
    first, second = _run(store, "b/01", "b"), _run(store, "b/02", "b")
    assert _status(store, "b") == "running"
    store.set_run_status(first, "interrupted")
    assert _status(store, "b") == "running"  # the other run still runs
    store.set_run_status(second, "interrupted")
    assert _status(store, "b") == "interrupted"
    store.set_run_status(second, "running")  # resumed
    assert _status(store, "b") == "running"
    store.set_run_status(second, "failed")
    assert _status(store, "b") == "failed"  # a failure outranks an interruption
    store.set_run_status(first, "completed")
    store.set_run_status(second, "completed")
    assert _status(store, "b") == "failed"  # all completed: only what ran it says it is complete
    store.set_study_status("b", "completed")
    assert _status(store, "b") == "completed"


def test_a_study_follows_its_batches_and_a_group_its_members(store: Store) -> None:
    store.create_study(name="G", config={}, seed=1, kind="group")
    store.create_study(name="S", config={}, seed=1, kind="study", parent="G")
    store.create_study(name="S:exp1", config={}, seed=1, kind="train", parent="S")
    run = _run(store, "S:exp1/01", "S:exp1")
    store.set_run_status(run, "interrupted")
    assert [_status(store, n) for n in ("S:exp1", "S", "G")] == ["interrupted"] * 3
    store.set_run_status(run, "running")
    assert [_status(store, n) for n in ("S:exp1", "S", "G")] == ["running"] * 3
    store.set_run_status(run, "completed")
    store.set_study_status("S:exp1", "completed")
    assert [_status(store, n) for n in ("S:exp1", "S", "G")] == ["completed", "running", "running"]


def test_stale_runs_take_their_batch_along_and_a_row_left_running_with_nothing_running_is_interrupted(
        store: Store) -> None:
    store.create_study(name="b", config={}, seed=1, kind="train")
    _run(store, "b/01", "b")
    store.create_study(name="empty", config={}, seed=1, kind="train")  # stopped before its first run
    assert store.mark_stale_runs(3600.0) == []
    assert (_status(store, "b"), _status(store, "empty")) == ("running", "running")
    assert store.mark_stale_runs(0.0) == ["b/01"]
    assert (_status(store, "b"), _status(store, "empty")) == ("interrupted", "interrupted")


def test_a_trial_saved_by_a_run_marked_stale_while_alive_makes_its_batch_running_again(store: Store) -> None:
    from test_store import make_trial  # the store tests' trial maker

    store.create_study(name="b", config={}, seed=1, kind="train")
    run = _run(store, "b/01", "b")
    store.mark_stale_runs(0.0)
    assert _status(store, "b") == "interrupted"
    store.save_trials(run, [(0, make_trial(1, 1))], None, None, None)
    assert _status(store, "b") == "running"


def _held(db: Path, args: list[str], after: int) -> Proc:
    proc = Proc(db, args, env=cli_env(**{HOLD_ENV: str(after)}))
    assert proc.wait_held(300), proc.stderr
    return proc


def _listed(db: Path, what: str) -> dict[str, str]:
    listed = run_cli(db, what, "list", "--json")
    assert listed.returncode == 0, listed.stderr
    return {r["name"]: r["status"] for r in json.loads(listed.stdout)}


def test_train_interrupted_resumed_and_interrupted_again_says_interrupted_then_completed(tmp_path: Path) -> None:
    """The issue's `huge`: Ctrl-C, --resume, Ctrl-C left `studies list` saying running forever."""
    db = tmp_path / "d.db"
    train = ["train", "--process", "binary", "--trials", "5", "--workers", "1", "--name", "huge"]
    for args, after in ((train, 2), (["train", "--resume", "huge", "--workers", "1"], 1)):
        proc = _held(db, args, after)
        proc.signal(signal.SIGINT, group=False)
        assert proc.wait() == 128 + signal.SIGINT
        assert _listed(db, "studies") == {"huge": "interrupted"}
        assert set(_listed(db, "runs").values()) == {"interrupted"}
    # The resumed bar counted on from the 2 stored trials: its first line says 3 of 5, not 1 of 3.
    assert "huge: 3/5 trials" in proc.stderr, proc.stderr
    assert "interrupted: 3 of 5 trials" in proc.stderr
    done = run_cli(db, "train", "--resume", "huge", "--workers", "1")
    assert done.returncode == 0, done.stderr
    assert "huge: 4/5 trials" in done.stderr and "huge: 1/2" not in done.stderr
    assert _listed(db, "studies") == {"huge": "completed"}
    report = check_database(f"sqlite:///{db}")
    assert report.ok and not any("marked running" in n for n in report.notes), report.as_dict()


def test_db_check_notes_a_batch_marked_running_with_no_running_run(tmp_path: Path) -> None:
    db = tmp_path / "d.db"
    run_ok(db, "train", "--process", "binary", "--trials", "1", "--workers", "1", "--json")
    with Store.open(f"sqlite:///{db}", create=False) as s:
        s.set_study_status("train-binary-s1", "running")  # as a store written before revision 0009 may be
    report = check_database(f"sqlite:///{db}")
    assert report.ok
    assert any("'train-binary-s1' is marked running with no running run" in n for n in report.notes), report.notes
