"""`delibctl db check` against real stores and spoilt copies of them; upgrades from every past
revision; downgrades refused."""

from __future__ import annotations

import json
import re
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest
from faultlib import at_revision, record, table_digest
from support import cli, ok

from delibctl.config import DEFAULT
from delibctl.deliberation import PROCESS_NAMES
from delibctl.deliberation.base import DeliberativeProcess, Vec
from delibctl.registry import PROCESSES
from delibctl.store import head_revision, versions
from delibctl.store.check import check_database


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
SCORED = f"samples != cycles x {DEFAULT.processes.max_chain} scored arm(s)"
TRAIN_TRIAL = "(SELECT t.id FROM trials t JOIN runs r ON r.id = t.run_id WHERE r.name = 't1/02-qualitative' AND t.trial_index = 1)"
P_SET = "(SELECT id FROM profile_sets WHERE name = 'p')"
SPOILS: list[tuple[str, Callable[[sqlite3.Connection], None], list[str]]] = [
    ("a sample lost", _exec(f"DELETE FROM samples WHERE id = (SELECT max(id) FROM samples WHERE trial_id = {TRAIN_TRIAL})"),
     [f"{SCORED}: run 2 trial 1", "profile set 'p': 1 entry differs"]),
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


# --------------------------------------------------------------------------- a plugin's process


class Mirror(DeliberativeProcess):
    """A plugin's predictor (as examples/plugin's specular): every collision a mirror reflection."""

    name = "mirror"
    elements = 25  # budgets of 12.5, 15, ... ms: none of the paper's processes has them

    def respond(self, velocity: Vec, normal: Vec, kind: str) -> Vec:
        along = velocity[0] * normal[0] + velocity[1] * normal[1]
        return (velocity[0] - 2 * along * normal[0], velocity[1] - 2 * along * normal[1])


MIRROR_ARMS = [["mirror", b] for b in Mirror.budgets_of(DEFAULT.processes)]
EVERY_ARM = sum(len(PROCESSES.load(n).budgets_of(DEFAULT.processes)) for n in PROCESS_NAMES) + len(MIRROR_ARMS)


@pytest.fixture(scope="module")
def plugin_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A plugin's process, registered as a notebook does, trained (every budget a cycle), trained
    from every arm (learning.from_all_arms) and evaluated scoring every arm, and the perfect
    selector asked to score every arm; then the registry forgets the plugin, so `db check`
    knows of it only what the batches recorded."""
    root = tmp_path_factory.mktemp("plugin-check")
    db = root / "m.db"
    every = root / "every.toml"
    every.write_text("[learning]\nfrom_all_arms = true\n", encoding="utf-8")
    PROCESSES.register("mirror", Mirror)
    try:
        ok(cli(db, "train", "--process", "mirror", "--trials", "2", "--profiles", "m", "--name", "t-m",
               "--workers", "1"))
        ok(cli(db, "train", "--process", "mirror", "--trials", "1", "--profiles", "m-every", "--name", "t-every",
               "--config", str(every), "--workers", "1"))
        ok(cli(db, "evaluate", "--selector", "mirror", "--score-all-arms", "--runs", "1", "--trials", "1",
               "--name", "e-every", "--workers", "1"))
        # The perfect selector makes its own prediction: the one it scores, whatever is asked.
        ok(cli(db, "evaluate", "--selector", "perfect", "--score-all-arms", "--runs", "1", "--trials", "1",
               "--name", "e-perfect", "--workers", "1"))
    finally:
        PROCESSES.unregister("mirror")
    con = sqlite3.connect(db)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    return db


def _recorded(db: Path, run: str) -> dict[str, object]:
    con = sqlite3.connect(db)
    (config,) = con.execute("SELECT config_json FROM runs WHERE name = ?", (run,)).fetchone()
    con.close()
    data = json.loads(config)
    scored: dict[str, object] = data["plans"][data["plan_index"]]["scored"]
    return scored


def test_a_plugins_runs_are_checked_against_the_arms_their_batches_recorded(plugin_store: Path) -> None:
    assert "mirror" not in PROCESSES  # checked without the plugin: from the record alone
    assert _recorded(plugin_store, "t-m") == {"per_cycle": len(MIRROR_ARMS), "arms": MIRROR_ARMS}
    every = _recorded(plugin_store, "t-every")
    assert every["per_cycle"] == EVERY_ARM and MIRROR_ARMS[0] in every["arms"]  # type: ignore[operator]
    assert _recorded(plugin_store, "e-every") == every  # score_all_arms: every arm of the processes built
    assert _recorded(plugin_store, "e-perfect") == {"per_cycle": 1, "arms": None}
    report = check_database(f"sqlite:///{plugin_store}")
    assert report.ok, report.violations
    assert report.counts["trials"] == 5 and sorted(report.checked_sets) == ["m", "m-every"]


def _trial(run: str, index: int) -> str:
    return (f"(SELECT t.id FROM trials t JOIN runs r ON r.id = t.run_id WHERE r.name = '{run}' "
            f"AND t.trial_index = {index})")


def _sample(run: str, index: int, pick: str = "max", only: str = "1") -> str:
    """The id of the first or last sample (``pick`` min or max) of a trial, of those ``only`` allows."""
    return f"(SELECT {pick}(id) FROM samples WHERE trial_id = {_trial(run, index)} AND {only})"


def _spoil(db: Path, spoil: str | Callable[[sqlite3.Connection], None]) -> None:
    con = sqlite3.connect(db, isolation_level=None)
    (_exec(spoil) if isinstance(spoil, str) else spoil)(con)
    con.close()


PLUGIN_SPOILS: list[tuple[str, Callable[[sqlite3.Connection], None], list[str]]] = [
    ("a plugin's sample lost", _exec(f"DELETE FROM samples WHERE id = {_sample('t-m', 1)}"),
     [f"samples != cycles x {len(MIRROR_ARMS)} scored arm(s): run 1 trial 1"]),
    ("a plugin's sample given another budget",
     _exec(f"UPDATE samples SET budget_ms = 99.0 WHERE id = {_sample('t-m', 0, only='NOT acted')}"),
     ["samples are not cycles x each recorded arm: run 1 trial 0 (mirror "]),
    ("an every-arm training sample lost",
     _exec(f"DELETE FROM samples WHERE id = {_sample('t-every', 0, 'min', 'NOT acted')}"),
     [f"samples != cycles x {EVERY_ARM} scored arm(s): run 2 trial 0", "samples are not cycles x each recorded arm"]),
    ("an every-arm evaluation sample lost",
     _exec(f"DELETE FROM samples WHERE id = {_sample('e-every', 0, 'min', 'NOT acted')}"),
     [f"samples != cycles x {EVERY_ARM} scored arm(s): run 3 trial 0"]),
]


@pytest.mark.parametrize("what, spoil, reasons", PLUGIN_SPOILS, ids=[s[0] for s in PLUGIN_SPOILS])
def test_a_plugins_spoilt_samples_are_caught(
    plugin_store: Path, tmp_path: Path, what: str, spoil: Callable[[sqlite3.Connection], None], reasons: list[str]
) -> None:
    db = copy(plugin_store, tmp_path / "spoilt.db")
    _spoil(db, spoil)
    lines = check_database(f"sqlite:///{db}").violations
    for reason in reasons:
        assert any(reason in line for line in lines), (reason, lines)
    record(db_check_spoils=1)


def test_a_spoilt_record_is_a_violation(plugin_store: Path, tmp_path: Path) -> None:
    db = copy(plugin_store, tmp_path / "record.db")
    con = sqlite3.connect(db)
    (config,) = con.execute("SELECT config_json FROM runs WHERE name = 't-m'").fetchone()
    spoilt = json.dumps({**json.loads(config), "plan_index": 5})
    con.execute("UPDATE runs SET config_json = ? WHERE name = 't-m'", (spoilt,))
    con.commit()
    con.close()
    assert check_database(f"sqlite:///{db}").violations == [
        "run 1: its record of the arms scored per cycle is unreadable (plan_index 5 names no stored plan)"]


def _unrecorded(src: Path, dst: Path) -> Path:
    """A copy of ``src`` as a delibctl from before batches recorded their scored arms wrote it."""
    db = copy(src, dst)
    con = sqlite3.connect(db)
    for table in ("runs", "studies"):
        for rid, config in con.execute(f"SELECT id, config_json FROM {table}").fetchall():
            data = json.loads(config)
            data.pop("plan_index", None)
            for plan in data.get("plans", ()):
                plan.pop("scored", None)
            con.execute(f"UPDATE {table} SET config_json = ? WHERE id = ?", (json.dumps(data), rid))
    con.commit()
    con.close()
    return db


def test_a_store_from_before_the_record_is_counted_from_its_config(
    store: Path, plugin_store: Path, tmp_path: Path
) -> None:
    """The paper's processes are counted from the stored config, as before; a plugin's process,
    which that count never knew, only as whole cycles."""
    old = _unrecorded(store, tmp_path / "old.db")
    assert check_database(f"sqlite:///{old}").ok
    _spoil(old, f"DELETE FROM samples WHERE id = {_sample('t1/02-qualitative', 1)}")
    assert any(f"{SCORED}: run 2 trial 1" in v for v in check_database(f"sqlite:///{old}").violations)
    old_plugin = _unrecorded(plugin_store, tmp_path / "old-plugin.db")
    assert check_database(f"sqlite:///{old_plugin}").ok
    _spoil(old_plugin, f"DELETE FROM samples WHERE id = {_sample('t-m', 1)}")
    assert any("samples not a whole number per cycle: run 1 trial 1" in v
               for v in check_database(f"sqlite:///{old_plugin}").violations)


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
    scripts = versions.alembic_scripts()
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
