"""`delibctl db check` against real stores and spoilt copies of them; upgrades from every past
revision; downgrades refused."""

from __future__ import annotations

import json
import re
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from delibctl.config import DEFAULT
from faultlib import at_revision, record, table_digest
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.store import head_revision, storage
from delibctl.store.check import check_database

runner = CliRunner()


def cli(db: Path, *args: str):  # type: ignore[no-untyped-def]
    return runner.invoke(app, ["--db", str(db), *args])


def ok(result) -> None:  # type: ignore[no-untyped-def]
    assert result.exit_code == 0, result.output


def copy(src: Path, dst: Path) -> Path:
    a, b = sqlite3.connect(src), sqlite3.connect(dst)
    a.backup(b)
    b.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    a.close()
    b.close()
    return dst


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with everything a set can go through: training by several runs, learning while
    evaluating, an import then more training, a reset then more training, read-only runs."""
    root = tmp_path_factory.mktemp("check")
    db = root / "s.db"
    ok(cli(db, "train", "--process", "all", "--trials", "3", "--profiles", "p", "--name", "t1", "--workers", "1"))
    ok(cli(db, "evaluate", "--selector", "coordinated", "--learn", "--profiles", "p", "--runs", "1", "--trials", "2",
           "--name", "e-learn", "--workers", "1"))
    ok(cli(db, "profiles", "export", "p", "-o", str(root / "p.json")))
    ok(cli(db, "profiles", "import", str(root / "p.json"), "--name", "imp"))
    ok(cli(db, "train", "--process", "quantitative", "--trials", "2", "--profiles", "imp", "--name", "t-imp",
           "--workers", "1"))
    ok(cli(db, "train", "--process", "binary", "--trials", "2", "--profiles", "r", "--name", "t-r1", "--workers", "1"))
    ok(cli(db, "profiles", "reset", "r", "--yes"))
    ok(cli(db, "train", "--process", "qualitative", "--trials", "2", "--profiles", "r", "--name", "t-r2",
           "--workers", "1"))
    ok(cli(db, "evaluate", "--selector", "random", "--runs", "2", "--trials", "2", "--name", "e-rand", "--workers", "1"))
    ok(cli(db, "evaluate", "--selector", "coordinated", "--profiles", "p", "--runs", "1", "--trials", "2",
           "--name", "e-read", "--workers", "1"))
    con = sqlite3.connect(db)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    return db


def test_a_sound_store_passes(store: Path) -> None:
    report = check_database(f"sqlite:///{store}")
    assert report.ok, report.violations
    assert sorted(report.checked_sets) == ["imp", "p", "r"] and report.skipped_sets == []
    assert report.counts["trials"] == 3 * 3 + 2 + 2 + 2 + 2 + 4 + 2
    result = cli(store, "db", "check")
    ok(result)
    assert result.stdout.startswith("ok: ") and result.stderr == ""
    assert "3 of 3 profile sets equal a replay" in result.stdout
    data = json.loads(cli(store, "db", "check", "--json").stdout)
    assert data["ok"] is True and data["violations"] == []


def _exec(*sql: str) -> Callable[[sqlite3.Connection], None]:
    def run(con: sqlite3.Connection) -> None:
        for statement in sql:
            con.execute(statement)

    return run


# A qualitative training trial scores every budget of its process each cycle (max_chain of them).
SCORED = f"samples != cycles x {DEFAULT.processes.max_chain}"
TRAIN_TRIAL = "(SELECT t.id FROM trials t JOIN runs r ON r.id = t.run_id WHERE r.name = 't1/02-qualitative' AND t.trial_index = 1)"
P_SET = "(SELECT id FROM profile_sets WHERE name = 'p')"
SPOILS: list[tuple[str, Callable[[sqlite3.Connection], None], list[str]]] = [
    ("a sample lost", _exec(f"DELETE FROM samples WHERE id = (SELECT max(id) FROM samples WHERE trial_id = {TRAIN_TRIAL})"),
     [f"{SCORED} scored budget(s): run 2 trial 1", "profile set 'p': 1 entry differs"]),
    ("a sample duplicated", _exec(
        "INSERT INTO samples (trial_id, cycle, problem_class, process, budget_ms, error, reward, modelled_ms, wall_ms, "
        f"exploration, acted) SELECT trial_id, cycle, problem_class, process, budget_ms, error, reward, modelled_ms, "
        f"wall_ms, exploration, acted FROM samples WHERE trial_id = {TRAIN_TRIAL} AND acted = 1 LIMIT 1"),
     [SCORED, "not exactly one acting sample per cycle", "profile set 'p'"]),
    ("a trial's cycle count wrong", _exec(f"UPDATE trials SET cycles = cycles + 1 WHERE id = {TRAIN_TRIAL}"),
     [SCORED, "samples do not cover cycles"]),
    ("an acting flag lost", _exec(f"UPDATE samples SET acted = 0 WHERE trial_id = {TRAIN_TRIAL} AND acted = 1"),
     ["not exactly one acting sample per cycle"]),
    ("a Q off by 1e-15", _exec(f"UPDATE profiles SET q = q + 1e-15 WHERE id = (SELECT min(id) FROM profiles WHERE set_id = {P_SET})"),
     ["profile set 'p': 1 entry differs from a replay of its runs' samples since it was created"]),
    ("a count off by one", _exec(f"UPDATE profiles SET count = count + 1 WHERE id = (SELECT max(id) FROM profiles WHERE set_id = {P_SET})"),
     ["profile set 'p': 1 entry differs"]),
    ("a profile entry lost", _exec(f"DELETE FROM profiles WHERE id = (SELECT min(id) FROM profiles WHERE set_id = {P_SET})"),
     ["profile set 'p': 1 entry differs", "stored none"]),
    ("an imported entry changed", _exec(
        "UPDATE profiles SET q = q * 2 WHERE id = (SELECT min(id) FROM profiles WHERE set_id = (SELECT id FROM profile_sets "
        "WHERE name = 'imp'))"), ["profile set 'imp'", "since its last import"]),
    ("a set's learning after a reset lost", _exec(
        "DELETE FROM profiles WHERE set_id = (SELECT id FROM profile_sets WHERE name = 'r')"),
     ["profile set 'r'", "since its last reset", "stored none"]),
    ("an infinite error", _exec("UPDATE samples SET error = 9e999, reward = -9e999 WHERE id = 5"),
     ["samples.error: 1 NaN or infinite value(s) (id 5)", "samples.reward: 1 NaN or infinite"]),
    ("an infinite Q", _exec("UPDATE profiles SET q = 9e999 WHERE id = 3"), ["profiles.q: 1 NaN or infinite value(s)"]),
    ("a negative error", _exec("UPDATE samples SET error = -0.5, reward = 0.5 WHERE id = 7"),
     ["samples.error: 1 negative prediction error(s) (id 7)"]),
    ("a reward that is not -error", _exec("UPDATE samples SET reward = 0.25 WHERE id = 9"),
     ["samples.reward: 1 reward(s) that are not minus the error (id 9)"]),
    ("an orphan sample", _exec(
        "PRAGMA foreign_keys = OFF",
        "INSERT INTO samples (trial_id, cycle, problem_class, process, budget_ms, error, reward, modelled_ms, wall_ms, "
        "exploration, acted) VALUES (99999, 0, 1, 'binary', 10.0, 0.1, -0.1, 10.0, 0.1, 0, 1)"),
     ["samples: 1 row(s) refer to a missing trials row"]),
    ("a completed run's trial lost", _exec("PRAGMA foreign_keys = ON",
                                           "DELETE FROM trials WHERE run_id = (SELECT id FROM runs WHERE name = 'e-rand/01-random') "
                                           "AND trial_index = 1"),
     ["run 'e-rand/01-random': completed with 1 of its 2 trials"]),
    ("an interception without a touch", _exec(
        "UPDATE trials SET touched = 0, reachable = 1 WHERE id = (SELECT min(id) FROM trials WHERE outcome = 'intercepted')"),
     ["trials: intercepted but not touched: run "]),
    ("a touch the ceiling calls out of reach", _exec(
        "UPDATE trials SET touched = 1, reachable = 0 WHERE id = (SELECT max(id) FROM trials)"),
     ["trials: touched but out of reach by the reachability ceiling: run 10 trial 1"]),
    ("a trial index out of range", _exec(
        "UPDATE trials SET trial_index = 7 WHERE run_id = (SELECT id FROM runs WHERE name = 'e-rand/02-random') "
        "AND trial_index = 1"), ["run 'e-rand/02-random': trial index outside 0..1 (have 0..7)"]),
]


@pytest.mark.parametrize("what, spoil, reasons", SPOILS, ids=[s[0] for s in SPOILS])
def test_a_spoilt_store_fails_with_a_reason_per_violation(
    store: Path, tmp_path: Path, what: str, spoil: Callable[[sqlite3.Connection], None], reasons: list[str]
) -> None:
    db = copy(store, tmp_path / "spoilt.db")
    con = sqlite3.connect(db, isolation_level=None)
    spoil(con)
    con.close()
    result = cli(db, "db", "check")
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert lines and all(line.startswith("error: ") for line in lines), result.stderr
    for reason in reasons:
        assert any(reason in line for line in lines), (reason, lines)
    assert "Traceback" not in result.output
    record(db_check_spoils=1)


def test_damaged_pages_fail_the_integrity_check(store: Path, tmp_path: Path) -> None:
    db = copy(store, tmp_path / "damaged.db")
    page = int.from_bytes(db.read_bytes()[16:18], "big")
    data = bytearray(db.read_bytes())
    for k in range(3, len(data) // page, 2):  # scribble over every other page's header (not the first)
        data[k * page: k * page + 16] = b"\xde\xad\xbe\xef" * 4
    db.write_bytes(bytes(data))
    result = cli(db, "db", "check")
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert lines and all(line.startswith("error: ") for line in lines)
    assert any("integrity_check" in line or "not a delibctl database" in line or "malformed" in line for line in lines)
    record(db_check_spoils=1)


def test_a_reset_during_a_run_is_reported_as_not_checked(store: Path, tmp_path: Path) -> None:
    """A run that learns across a reset: the set cannot be a replay of anything, and says so."""
    db = copy(store, tmp_path / "mid.db")
    con = sqlite3.connect(db)
    # Move the reset marker of set 'r' back to before the samples of its second run's last trial.
    last = con.execute("SELECT min(s.id) FROM samples s JOIN trials t ON t.id = s.trial_id JOIN runs r ON r.id = t.run_id "
                       "WHERE r.name = 't-r2' AND t.trial_index = 1").fetchone()[0]
    con.execute("UPDATE profile_snapshots SET trials_done = ? WHERE trials_done < 0 AND set_id = "
                "(SELECT id FROM profile_sets WHERE name = 'r')", (-1 - (last - 1),))
    con.commit()
    con.close()
    report = check_database(f"sqlite:///{db}")
    assert report.ok and report.skipped_sets == ["r"]
    assert any("reset happened while run" in n for n in report.notes)
    result = cli(db, "db", "check")
    ok(result)
    assert "note: profile set 'r' not checked" in result.stdout and "2 of 3 profile sets" in result.stdout


def test_check_reads_only(store: Path, tmp_path: Path) -> None:
    db = copy(store, tmp_path / "ro.db")
    before = db.read_bytes()
    ok(cli(db, "db", "check"))
    assert db.read_bytes() == before


# --------------------------------------------------------------------------- revisions


def _past_revisions() -> list[str]:
    scripts = storage._scripts()
    head = scripts.get_current_head()
    return [r.revision for r in scripts.walk_revisions() if r.revision != head][::-1]


@pytest.mark.parametrize("revision", _past_revisions())
def test_upgrade_from_every_past_revision_keeps_everything(store: Path, tmp_path: Path, revision: str) -> None:
    """Build the store at ``revision``, fill it with a real store's rows (the columns it has),
    upgrade through the CLI, and find the data whole, a backup of the old file, and db check ok."""
    old = tmp_path / "old.db"
    at_revision(old, revision)
    con = sqlite3.connect(old)
    con.execute("ATTACH DATABASE ? AS src", (str(store),))
    for table in ("studies", "runs", "trials", "samples", "profile_sets", "profiles", "profile_snapshots",
                  "snapshot_entries", "knowledge"):
        have = [r[1] for r in con.execute(f"PRAGMA main.table_info({table})")]
        cols = ", ".join(c for c in have if c in {r[1] for r in con.execute(f"PRAGMA src.table_info({table})")})
        con.execute(f"INSERT INTO main.{table} ({cols}) SELECT {cols} FROM src.{table}")
    con.commit()
    con.execute("DETACH DATABASE src")
    con.close()
    before = table_digest(old)
    refused = cli(old, "runs", "list")
    assert refused.exit_code == 2 and f"schema revision {revision}" in refused.stderr and "db upgrade" in refused.stderr
    result = cli(old, "db", "upgrade")
    ok(result)
    (backup,) = tmp_path.glob("old.db.bak-*")
    assert re.fullmatch(rf"old\.db\.bak-{revision}-\d{{8}}T\d{{6}}Z", backup.name)
    assert str(backup) in result.stdout
    con = sqlite3.connect(backup)
    assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert con.execute("SELECT version_num FROM delibctl_schema_version").fetchall() == [(revision,)]
    con.close()
    assert table_digest(backup) == before  # the backup is the database as it was
    assert table_digest(old) == before  # and the upgrade kept every row
    con = sqlite3.connect(old)
    assert con.execute("SELECT version_num FROM delibctl_schema_version").fetchall() == [(head_revision(),)]
    con.close()
    report = check_database(f"sqlite:///{old}")
    assert report.ok, report.violations
    assert sorted(report.checked_sets) == ["imp", "p", "r"]
    # Revision 0005 records each learnt set's provenance from the first run that learnt into
    # it: exactly what those runs record in a store made at head.
    provenance = "SELECT name, layout_json, knowledge_digest FROM profile_sets WHERE name IN ('p', 'r') ORDER BY name"
    src, new = sqlite3.connect(store), sqlite3.connect(old)
    made, upgraded = src.execute(provenance).fetchall(), new.execute(provenance).fetchall()
    src.close()
    new.close()
    assert upgraded == made and all(layout and digest for _, layout, digest in made)
    ok(cli(old, "runs", "list"))
    again = cli(old, "db", "upgrade")
    ok(again)
    assert "already at this version's schema" in again.stdout and len(list(tmp_path.glob("old.db.bak-*"))) == 1


def test_downgrade_is_refused_and_said_so(store: Path, tmp_path: Path) -> None:
    db = copy(store, tmp_path / "d.db")
    before = db.read_bytes()
    for args in (["db", "downgrade"], ["db", "downgrade", "0001"]):
        result = cli(db, *args)
        assert result.exit_code == 2
        assert result.stderr.strip().startswith("error: downgrades are not supported: restore the backup")
    assert db.read_bytes() == before
    assert "Downgrades are refused" in " ".join(cli(db, "db", "--help").stdout.split())
