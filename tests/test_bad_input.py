"""Bad input, everywhere: one `error:` line on stderr, a non-zero exit, nothing written.

The table below is every bad input tried by hand (docs/bad-inputs.md is written from it:
``DELIBCTL_WRITE_BAD_INPUTS_DOC=1 pytest tests/test_bad_input.py -k table``); the hypothesis
tests then throw generated numbers at every numeric option and generated values at every
config setting. Legal but awkward names (quotes, spaces, unicode, SQL) must round-trip.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sqlite3
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest
from faultlib import record
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import any_toml_value
from typer.testing import CliRunner

from delibctl.cli.app import app
from delibctl.config import DEFAULT, MAX_SETTING, ConfigError, from_mapping

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bad-inputs.md"
runner = CliRunner()


def invoke(*args: str, env: dict[str, str] | None = None) -> Any:
    return runner.invoke(app, list(args), env=env)


def one_error_line(result: Any) -> str:
    """The single stderr line of a refused command (and no traceback, no stray output)."""
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` with its content digest (a -shm index aside: readers touch it).

    A WAL file that appears empty counts as absent: opening a WAL database creates one, and a
    write would have put frames in it."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.name.endswith("-shm"):
            data = p.read_bytes()
            if p.name.endswith("-wal") and not data:
                continue
            out[str(p.relative_to(folder))] = hashlib.sha256(data).hexdigest()
    return out


# --------------------------------------------------------------------------- stores to spoil


@pytest.fixture(scope="module")
def good_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("good") / "good.db"
    result = invoke("--db", str(db), "train", "--process", "binary", "--trials", "2", "--profiles", "p",
                    "--name", "t", "--workers", "1", "--json")
    assert result.exit_code == 0, result.output
    con = sqlite3.connect(db)  # everything into the one file (the command's engine may still be open)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    return db


def _good(tmp: Path, good: Path) -> Path:
    src, dst = sqlite3.connect(good), sqlite3.connect(tmp / "store.db")
    src.backup(dst)
    dst.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    src.close()
    dst.close()
    return tmp / "store.db"


def _text(tmp: Path, good: Path) -> Path:
    (tmp / "store.db").write_text("these are my notes, not a database\n" * 20)
    return tmp / "store.db"


def _truncated(tmp: Path, good: Path) -> Path:
    data = good.read_bytes()
    (tmp / "store.db").write_bytes(data[: len(data) // 2])
    return tmp / "store.db"


def _foreign(tmp: Path, good: Path) -> Path:
    con = sqlite3.connect(tmp / "store.db")
    con.execute("CREATE TABLE recipes (name TEXT)")
    con.commit()
    con.close()
    return tmp / "store.db"


def _newer(tmp: Path, good: Path) -> Path:
    db = _good(tmp, good)
    con = sqlite3.connect(db)
    con.execute("UPDATE delibctl_schema_version SET version_num = '9999'")
    con.commit()
    con.close()
    return db


def _missing(tmp: Path, good: Path) -> Path:
    return tmp / "none.db"


def _dir(tmp: Path, good: Path) -> Path:
    (tmp / "adir.db").mkdir()
    return tmp / "adir.db"


def _no_folder(tmp: Path, good: Path) -> Path:
    return tmp / "no" / "such" / "folder" / "store.db"


def _proc(tmp: Path, good: Path) -> Path:
    return Path("/proc/delibctl-test/store.db")


def _proc_file(tmp: Path, good: Path) -> Path:
    return Path("/proc/version")


def _learning(tmp: Path, good: Path) -> Path:
    """A good store in which run 'live' is learning into set 'p' (heartbeat now; the cases run
    with DELIBCTL_STALE_S=3600, so it is live however slow the machine)."""
    from delibctl.store import Store

    db = _good(tmp, good)
    with Store.open(f"sqlite:///{db}", create=False) as store:
        store.create_run(name="live", kind="train", selector="binary", process="binary", profile_set="p", learn=True,
                         config=DEFAULT.to_dict(), seed=1, run_index=0, trials_planned=100)
    return db


def _no_sets(tmp: Path, good: Path) -> Path:
    from delibctl.store import Store

    Store.open(f"sqlite:///{tmp / 'store.db'}", create=True).close()
    return tmp / "store.db"


STORES: dict[str, Callable[[Path, Path], Path]] = {
    "good": _good, "text": _text, "truncated": _truncated, "foreign": _foreign, "newer": _newer,
    "missing": _missing, "dir": _dir, "no-folder": _no_folder, "proc": _proc, "proc-file": _proc_file,
    "learning": _learning, "no-sets": _no_sets,
}
STORE_LABELS = {
    "good": "a good store", "learning": "a good store, run 'live' learning into set p",
    "no-sets": "a store with no profile sets", "text": "a text file", "truncated": "a store cut at half its size",
    "foreign": "another program's SQLite file", "newer": "a store of a newer delibctl (revision 9999)",
    "missing": "no file", "dir": "a directory", "no-folder": "a path under a missing folder",
    "proc": "a path under /proc", "proc-file": "/proc/version",
}


def _files(tmp: Path) -> None:
    (tmp / "syntax.toml").write_text("[learning\nalpha = 0.1\n")
    (tmp / "unknown.toml").write_text("[learning]\nalphaa = 0.1\n")
    (tmp / "section.toml").write_text("[learnin]\nalpha = 0.1\n")
    (tmp / "range.toml").write_text("[learning]\nalpha = 1.5\n")
    (tmp / "nan.toml").write_text("[processes]\noverhead_ms = nan\n")
    (tmp / "inf.toml").write_text("[world]\nrobot_max_speed = inf\n")
    (tmp / "huge.toml").write_text("[world]\nfield_width = 1e300\n")
    (tmp / "type.toml").write_text('[world]\nplayers = "ten"\n')
    (tmp / "bool.toml").write_text("[learning]\nalpha = true\n")
    (tmp / "neg.toml").write_text("[experiment]\ntrials = -3\n")
    (tmp / "fine.toml").write_text("[world]\nplan_spacing = 1e-12\n")  # ran forever before it was bounded
    (tmp / "short.toml").write_text("[world]\ntime_limit = 1e-12\n")  # likewise: no collision ever seen
    (tmp / "table.toml").write_text("learning = 3\n")
    (tmp / "binary.toml").write_bytes(bytes(range(256)) * 4)
    (tmp / "prof.json").write_text('{"format": "delibctl-profiles/1", "name": "x", "rows": [[0, "binary", 10.0, NaN, 1]]}\n')
    (tmp / "prof-inf.csv").write_text("problem_class,process,budget_ms,q,count\n0,binary,10.0,inf,1\n")
    (tmp / "prof-neg.csv").write_text("problem_class,process,budget_ms,q,count\n0,binary,10.0,0.1,-4\n")
    (tmp / "prof-ctrl.json").write_text('{"format": "delibctl-profiles/1", "name": "bad\\tname", "rows": []}\n')
    (tmp / "prof-noname.csv").write_text("problem_class,process,budget_ms,q,count\n0,binary,10.0,0.1,4\n")
    (tmp / "prof-garbage.json").write_text("{not json")
    (tmp / "prof-stale.csv").write_text("problem_class,process,budget_ms,q,count\n0,binary,10.0,0.1,4\n")
    (tmp / "prof-stale.csv.json").write_text(
        '{"format": "delibctl-profiles-csv/1", "name": "x", "rows": 1, "csv_sha256": "' + "0" * 64 + '"}\n')


# (what, store kind, command line with $DB $TMP placeholders, expected part of the message, exit code)
CASES: list[tuple[str, str, list[str], str, int]] = [
    # numbers
    ("trials not a number", "missing", ["train", "--trials", "abc"], "Invalid value for '--trials'", 2),
    ("trials NaN", "missing", ["train", "--trials", "nan"], "Invalid value for '--trials'", 2),
    ("trials zero", "missing", ["train", "--trials", "0"], "--trials: must be in 1..1000000", 2),
    ("trials negative", "missing", ["train", "--trials", "-5"], "--trials: must be in 1..1000000", 2),
    ("trials huge", "missing", ["train", "--trials", "10" * 20], "--trials: must be in 1..1000000", 2),
    ("trials float", "missing", ["train", "--trials", "2.5"], "Invalid value for '--trials'", 2),
    ("alpha NaN", "missing", ["train", "--alpha", "nan"], "--alpha: must be a finite number", 2),
    ("alpha inf", "missing", ["train", "--alpha", "inf"], "--alpha: must be a finite number", 2),
    ("alpha overflowing", "missing", ["train", "--alpha", "1e400"], "--alpha: must be a finite number", 2),
    ("alpha zero", "missing", ["train", "--alpha", "0"], "--alpha: must be > 0", 2),
    ("alpha above 1", "missing", ["train", "--alpha", "1.5"], "--alpha: must be <= 1", 2),
    ("seed negative", "missing", ["train", "--seed", "-1"], "--seed: must be >= 0", 2),
    ("seed beyond 64 bits", "missing", ["train", "--seed", str(2**63)], "experiment.seed: must be in 0..", 2),
    ("workers zero", "missing", ["train", "--workers", "0"], "--workers: must be in 1..256", 2),
    ("workers huge", "missing", ["train", "--workers", "100000"], "--workers: must be in 1..256", 2),
    ("budget NaN", "missing", ["evaluate", "--selector", "binary", "--budget", "nan"], "--budget: must be a finite number", 2),
    ("budget negative", "missing", ["evaluate", "--selector", "binary", "--budget", "-10"], "--budget: must be > 0", 2),
    ("budget not offered", "missing", ["evaluate", "--selector", "binary", "--budget", "70"], "no 70 ms budget", 2),
    ("tolerance -inf", "missing", ["evaluate", "--tolerance", "-inf"], "--tolerance: must be a finite number", 2),
    ("tolerance negative", "missing", ["evaluate", "--tolerance", "-0.1"], "--tolerance: must be >= 0", 2),
    ("deadline missing", "missing", ["evaluate", "--rule", "deadline"], "--rule deadline needs --deadline-ms", 2),
    ("quality NaN", "missing", ["evaluate", "--rule", "quality", "--quality", "nan"], "--quality: must be a finite", 2),
    ("runs zero", "missing", ["evaluate", "--runs", "0"], "--runs: must be in 1..1000000", 2),
    ("simulate budget inf", "missing", ["simulate", "--budget", "inf"], "--budget: must be a finite number", 2),
    ("simulate seed negative", "missing", ["simulate", "--seed", "-3"], "--seed: must be >= 0", 2),
    ("class out of range", "good", ["profiles", "show", "p", "--class", "216"], "--class: must be in 0..215", 2),
    ("class negative", "good", ["profiles", "show", "p", "--class", "-1"], "--class: must be in 0..215", 2),
    ("show budget NaN", "good", ["profiles", "show", "p", "--budget", "nan"], "--budget: must be a finite number", 2),
    ("reproduce runs negative", "missing", ["reproduce", "--runs", "-1"], "--runs: must be in 1..1000000", 2),
    ("decompose runs zero", "missing", ["decompose", "--study", "s", "--runs", "0"], "--runs: must be in 1..1000000", 2),
    ("reproduce alpha NaN", "missing", ["reproduce", "--quick", "--alpha", "nan"], "learning.alpha: must be in (0, 1]", 2),
    ("reproduce tolerance inf", "missing", ["reproduce", "--quick", "--tolerance", "inf"], "learning.tolerance", 2),
    ("run id beyond 64 bits", "good", ["runs", "show", "9" * 30], "no run named", 2),
    ("stale age not a number", "good", ["runs", "list"], "DELIBCTL_STALE_S: expected a number", 2),
    ("retry time not a number", "good", ["runs", "list"], "DELIBCTL_RETRY_S: expected a number", 2),
    ("reuse switch not 0 or 1", "good", ["robustness", "--study", "s"], "DELIBCTL_REUSE: expected 0 or 1, got 'yes'", 2),
    # names and choices
    ("unknown process", "missing", ["train", "--process", "psychic"], "unknown process 'psychic'", 2),
    ("unknown selector", "missing", ["evaluate", "--selector", "psychic"], "unknown selector 'psychic'", 2),
    ("unknown rule", "missing", ["evaluate", "--rule", "fastest"], "unknown rule 'fastest'", 2),
    ("unknown option", "missing", ["train", "--trails", "3"], "No such option: --trails", 2),
    ("unknown command", "missing", ["trian"], "No such command 'trian'", 2),
    ("unknown feature", "good", ["profiles", "show", "p", "--feature", "colour=red"], "unknown feature 'colour'", 2),
    ("feature without value", "good", ["profiles", "show", "p", "--feature", "speed"], "expected NAME=VALUE", 2),
    ("unknown export format", "good", ["profiles", "export", "p", "--format", "xml"], "--format: json or csv", 2),
    ("unknown profile set", "good", ["profiles", "show", "nope"], "no profile set named 'nope'", 2),
    ("unknown set to evaluate", "good", ["evaluate", "--profiles", "nope"], "no profile set named 'nope'", 2),
    ("unknown set to export", "good", ["profiles", "export", "nope"], "no profile set named 'nope'", 2),
    ("unknown set to reset", "good", ["profiles", "reset", "nope", "--yes"], "no profile set named 'nope'", 2),
    ("unknown set, none in the store", "no-sets", ["profiles", "show", "nope"], "this store has no profile sets yet", 2),
    ("reset a set being learnt into", "learning", ["profiles", "reset", "p", "--yes"],
     "cannot reset profile set 'p': run 'live' is learning into it", 2),
    ("import over a set being learnt into", "learning", ["profiles", "import", "$TMP/prof-noname.csv", "--name", "p",
                                                         "--replace"],
     "cannot import into profile set 'p': run 'live' is learning into it", 2),
    ("unknown run", "good", ["runs", "show", "nope"], "no run named 'nope'", 2),
    ("unknown batch to resume", "good", ["train", "--resume", "nope"], "no batch or study named 'nope'", 2),
    ("unknown study to report", "good", ["report", "--study", "nope", "-o", "$TMP/r"], "nothing named 'nope' to report", 2),
    ("unknown study to decompose", "good", ["decompose", "--study", "nope"], "no study named 'nope'", 2),
    ("decompose a batch of one's own", "good", ["decompose", "--study", "t"], "no study named 't'", 2),
    ("decompose, no store", "missing", ["decompose", "--study", "s"], "no database at", 2),
    ("study to resume, no store", "missing", ["reproduce", "--quick", "--resume"], "no database at", 2),
    ("batch to resume, no store", "missing", ["evaluate", "--resume", "nope"], "no database at", 2),
    ("reset, no store", "missing", ["profiles", "reset", "p", "--yes"], "no database at", 2),
    ("name with a tab", "missing", ["train", "--profiles", "a\tb"], "--profiles: must be 1-200 printable", 2),
    ("name with a newline", "missing", ["train", "--name", "a\nb"], "--name: must be 1-200 printable", 2),
    ("name with NUL", "missing", ["evaluate", "--name", "a\x00b"], "--name: must be 1-200 printable", 2),
    ("name with ESC", "missing", ["train", "--profiles", "\x1b[31mred"], "--profiles: must be 1-200 printable", 2),
    ("name with DEL", "missing", ["reproduce", "--name", "a\x7fb"], "--name: must be 1-200 printable", 2),
    ("name with U+2028", "missing", ["train", "--name", "a\u2028b"], "--name: must be 1-200 printable", 2),
    ("name all spaces", "missing", ["train", "--profiles", "   "], "--profiles: must be 1-200 printable", 2),
    ("name too long", "missing", ["train", "--name", "n" * 201], "--name: must be 1-200 printable", 2),
    ("downgrade", "good", ["db", "downgrade"], "downgrades are not supported", 2),
    # paths and files
    ("output is a directory", "good", ["profiles", "export", "p", "-o", "$TMP"], "is a directory", 2),
    ("output under a missing folder", "good", ["profiles", "export", "p", "-o", "$TMP/no/x.json"], "does not exist", 2),
    ("output under /proc", "good", ["profiles", "export", "p", "-o", "/proc/x.json"], "/proc/x.json: not writable", 2),
    ("trajectory under /proc", "missing", ["simulate", "--trajectory", "/proc/x.csv"], "not writable", 2),
    ("render to .bmp", "missing", ["simulate", "--render", "$TMP/x.bmp"], "must end in .png or .gif", 2),
    ("report into a file", "good", ["report", "-o", "$TMP/syntax.toml"], "exists and is not a directory", 2),
    ("report with no workers", "good", ["report", "--workers", "0", "-o", "$TMP/r"], "--workers: must be in 1..256", 2),
    ("runs of an unknown kind", "good", ["runs", "list", "--kind", "simulate"], "--kind: unknown kind 'simulate'", 2),
    ("runs of an unknown status", "good", ["runs", "list", "--status", "done"], "--status: unknown status 'done'", 2),
    ("runs of an unknown study", "good", ["runs", "list", "--study", "nope"], "no batch or study named 'nope'", 2),
    ("import a directory", "good", ["profiles", "import", "$TMP"], "is a directory", 2),
    ("import a missing file", "good", ["profiles", "import", "$TMP/none.json"], "no such file", 2),
    ("import NaN", "good", ["profiles", "import", "$TMP/prof.json"], "NaN is not allowed", 2),
    ("import inf", "good", ["profiles", "import", "$TMP/prof-inf.csv"], "q: must be finite", 2),
    ("import negative count", "good", ["profiles", "import", "$TMP/prof-neg.csv"], "count: must be >= 0", 2),
    ("import control-char name", "good", ["profiles", "import", "$TMP/prof-ctrl.json"], "must be 1-200 printable", 2),
    ("import nameless file", "good", ["profiles", "import", "$TMP/prof-noname.csv"], "names no profile set", 2),
    ("import garbage", "good", ["profiles", "import", "$TMP/prof-garbage.json"], "not valid JSON", 2),
    ("import with another CSV's sidecar", "good", ["profiles", "import", "$TMP/prof-stale.csv"],
     "was written for another version of the CSV", 2),
    ("import a CSV's sidecar", "good", ["profiles", "import", "$TMP/prof-stale.csv.json"], "the sidecar of a CSV", 2),
    ("import binary", "good", ["profiles", "import", "$TMP/binary.toml"], "cannot read", 2),
    ("import over a set", "good", ["profiles", "import", "$TMP/prof-noname.csv", "--name", "p"], "pass --replace", 2),
    ("config syntax error", "missing", ["train", "--config", "$TMP/syntax.toml"], "not valid TOML", 2),
    ("config unknown key", "missing", ["train", "--config", "$TMP/unknown.toml"], "learning.alphaa: unknown setting", 2),
    ("config unknown section", "missing", ["train", "--config", "$TMP/section.toml"], "learnin: unknown section", 2),
    ("config out of range", "missing", ["train", "--config", "$TMP/range.toml"], "learning.alpha: must be in (0, 1]", 2),
    ("config NaN", "missing", ["train", "--config", "$TMP/nan.toml"], "processes.overhead_ms: must be a number", 2),
    ("config inf", "missing", ["train", "--config", "$TMP/inf.toml"], "world.robot_max_speed: must be a positive", 2),
    ("config huge", "missing", ["simulate", "--config", "$TMP/huge.toml"], "world.field_width: at most 1e+06", 2),
    ("config wrong type", "missing", ["train", "--config", "$TMP/type.toml"], "world.players: expected a whole number", 2),
    ("config bool for number", "missing", ["train", "--config", "$TMP/bool.toml"], "learning.alpha: expected a number", 2),
    ("config negative count", "missing", ["reproduce", "--config", "$TMP/neg.toml"], "experiment.trials: must be in", 2),
    ("config meeting points too fine", "missing", ["train", "--config", "$TMP/fine.toml"],
     "world.plan_spacing: at least 0.001 m", 2),
    ("config trials too short for a ball", "missing", ["train", "--config", "$TMP/short.toml"],
     "world.time_limit: at least start_distance / speed_max = 0.5 s", 2),
    ("config section not a table", "missing", ["train", "--config", "$TMP/table.toml"], "learning: expected a table", 2),
    ("config binary file", "missing", ["train", "--config", "$TMP/binary.toml"], "cannot read", 2),
    ("config is a directory", "missing", ["train", "--config", "$TMP"], "is a directory", 2),
    ("config missing", "missing", ["train", "--config", "$TMP/none.toml"], "no such config file", 2),
    # stores
    ("read a missing store", "missing", ["runs", "list"], "no database at", 2),
    ("read a text file", "text", ["profiles", "list"], "is not a delibctl database (not an SQLite file)", 2),
    ("write to a text file", "text", ["train", "--trials", "1"], "is not a delibctl database (not an SQLite file)", 2),
    ("check a text file", "text", ["db", "check"], "is not a delibctl database (not an SQLite file)", 1),
    ("upgrade a text file", "text", ["db", "upgrade"], "is not a delibctl database", 2),
    ("read a truncated store", "truncated", ["runs", "list"], "is not a delibctl database (truncated", 2),
    ("write to a truncated store", "truncated", ["train", "--trials", "1"], "(truncated", 2),
    ("check a truncated store", "truncated", ["db", "check"], "(truncated", 1),
    ("upgrade a truncated store", "truncated", ["db", "upgrade"], "(truncated", 2),
    ("another program's SQLite", "foreign", ["train", "--trials", "1"], "no delibctl_schema_version table", 2),
    ("a newer store", "newer", ["runs", "list"], "newer than this delibctl knows", 2),
    ("upgrade a newer store", "newer", ["db", "upgrade"], "newer than this delibctl knows", 2),
    ("store is a directory", "dir", ["train", "--trials", "1"], "is a directory, not a delibctl database", 2),
    ("check a directory", "dir", ["db", "check"], "is a directory", 2),
    ("store under a missing folder", "no-folder", ["train", "--trials", "1"], "does not exist", 2),
    ("store under /proc", "proc", ["train", "--trials", "1"], "does not exist", 2),
    ("store is /proc/version", "proc-file", ["train", "--process", "binary", "--trials", "1"], "cannot open the database", 2),
    ("upgrade a missing store", "missing", ["db", "upgrade"], "no database at", 2),
    ("check a missing store", "missing", ["db", "check"], "no database at", 2),
    ("URL of an unknown kind", "missing", ["--db", "nonsense://x", "runs", "list"], "unknown kind of database 'nonsense'", 2),
    # pg8000: a PostgreSQL driver delibctl does not install (psycopg, which a bare postgresql://
    # URL means on SQLAlchemy 2.1, is in the test extra).
    ("URL without its driver", "missing", ["--db", "postgresql+pg8000://u:secret@127.0.0.1:1/x", "runs", "list"],
     "its driver is not installed", 2),
    ("PostgreSQL server not running", "missing", ["--db", "postgresql+psycopg://u:secret@127.0.0.1:1/x", "runs", "list"],
     "cannot connect to the PostgreSQL server of postgresql+psycopg://u:***@127.0.0.1:1/x: is it running", 2),
]
ENV = {"stale age not a number": {"DELIBCTL_STALE_S": "soon"},
       "retry time not a number": {"DELIBCTL_RETRY_S": "soon"},
       "reuse switch not 0 or 1": {"DELIBCTL_REUSE": "yes"},
       "reset a set being learnt into": {"DELIBCTL_STALE_S": "3600"},
       "import over a set being learnt into": {"DELIBCTL_STALE_S": "3600"}}


def _expand(args: list[str], db: Path, tmp: Path) -> list[str]:
    out = [a.replace("$TMP", str(tmp)).replace("$DB", str(db)) for a in args]
    return out if out and out[0] == "--db" else ["--db", str(db), *out]


@pytest.mark.parametrize("what, kind, args, message, code", CASES, ids=[c[0] for c in CASES])
def test_table_of_bad_inputs(tmp_path: Path, good_db: Path, what: str, kind: str, args: list[str], message: str,
                             code: int) -> None:
    _files(tmp_path)
    db = STORES[kind](tmp_path, good_db)
    before = snapshot(tmp_path)
    proc_before = db.exists() if str(db).startswith("/proc") else None
    result = invoke(*_expand(args, db, tmp_path), env=ENV.get(what))
    line = one_error_line(result)
    assert result.exit_code == code, (result.exit_code, line)
    assert message in line, line
    assert "secret" not in line  # a password in a URL is never echoed
    assert snapshot(tmp_path) == before, "the command wrote something"
    if proc_before is not None:
        assert db.exists() == proc_before
    record(bad_inputs=1)
    shown = [f"[env:{k}={v}]" for k, v in ENV.get(what, {}).items()] + args
    _doc_rows.append((what, STORE_LABELS[kind], shown, _placeholders(line, db, tmp_path), result.exit_code))


_doc_rows: list[tuple[str, str, list[str], str, int]] = []


def _placeholders(line: str, db: Path, tmp: Path) -> str:
    return line.replace(str(db), "$DB").replace(str(tmp), "$TMP")


def test_zz_write_bad_inputs_doc() -> None:
    """With DELIBCTL_WRITE_BAD_INPUTS_DOC=1 (after the table ran), rewrite docs/bad-inputs.md;
    always: every case of the table is in the doc."""
    if os.environ.get("DELIBCTL_WRITE_BAD_INPUTS_DOC") == "1" and len(_doc_rows) == len(CASES):
        DOC.write_text(_render_doc(_doc_rows), encoding="utf-8")
    text = DOC.read_text(encoding="utf-8")
    missing = [what for what, *_ in CASES if f"| {what} |" not in text]
    assert not missing, f"docs/bad-inputs.md lacks {missing}: regenerate it (see its header)"


def _cell(text: str) -> str:
    """``text`` as inline code in a table cell (double backticks when it holds backticks)."""
    text = text.replace("|", "\\|").replace("\n", "\\n").replace("\t", "\\t")
    return f"`` {text} ``" if "`" in text else f"`{text}`"


def _render_doc(rows: list[tuple[str, str, list[str], str, int]]) -> str:
    head = DOC.read_text(encoding="utf-8").split("<!-- table -->")[0] if DOC.exists() else "# Bad inputs\n\n"
    out = [head.rstrip("\n") + "\n\n<!-- table -->\n",
           "| bad input | store | command (after `delibctl --db $DB`) | what the user sees (stderr) | exit |",
           "|---|---|---|---|---|"]
    for what, store, args, line, code in rows:
        shown = " ".join(repr(a) if (not a.isprintable() or " " in a or not a) else a for a in args)
        out.append(f"| {what} | {store} | {_cell(shown)} | {_cell(line)} | {code} |")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- names that are legal


AWKWARD_NAMES = [
    "it's", 'say "hi"', "two  spaces", " padded ", "Δ-ü 名前 🙂", "x'; DROP TABLE runs;--", "%_%", "back\\slash",
    "1", "-dash", "semi;colon,comma", "👨‍👩‍👧",
]


def test_awkward_names_round_trip(tmp_path: Path) -> None:
    db, other = str(tmp_path / "n.db"), str(tmp_path / "other.db")
    for name in AWKWARD_NAMES:
        trained = invoke("--db", db, "train", "--process", "binary", "--trials", "1", "--profiles", name, "--name", name,
                         "--workers", "1", "--json")
        assert trained.exit_code == 0, (name, trained.output)
        assert json.loads(trained.stdout)["batch"] == name
    listed = json.loads(invoke("--db", db, "profiles", "list", "--json").stdout)
    assert sorted(s["name"] for s in listed) == sorted(AWKWARD_NAMES)
    runs = json.loads(invoke("--db", db, "runs", "list", "--json").stdout)
    assert sorted(r["name"] for r in runs) == sorted(AWKWARD_NAMES)
    for name in AWKWARD_NAMES:  # (`--` ends the options: a name may start with a dash)
        shown = invoke("--db", db, "runs", "show", "--json", "--", name)
        assert shown.exit_code == 0 and json.loads(shown.stdout)["name"] == name
        assert json.loads(invoke("--db", db, "profiles", "show", "--json", "--", name).stdout)
        for fmt in ("json", "csv"):
            out = tmp_path / f"e.{fmt}"
            assert invoke("--db", db, "profiles", "export", "--format", fmt, "-o", str(out), "--", name).exit_code == 0
            imported = invoke("--db", other, "profiles", "import", str(out), "--replace")
            assert imported.exit_code == 0, (name, imported.output)
            assert invoke("--db", other, "profiles", "export", "--format", fmt, "--", name).stdout == out.read_text()
        again = invoke("--db", db, "train", "--resume", name, "--workers", "1", "--json")
        assert again.exit_code == 0 and json.loads(again.stdout)["runs"][0]["trials"] == 1
        assert invoke("--db", db, "evaluate", "--profiles", name, "--runs", "1", "--trials", "1", "--name", f"e {name}",
                      "--workers", "1").exit_code == 0
    assert sorted(s["name"] for s in json.loads(invoke("--db", other, "profiles", "list", "--json").stdout)) == sorted(
        AWKWARD_NAMES)
    from delibctl.store.check import check_database

    report = check_database(f"sqlite:///{db}")
    assert report.ok and sorted(report.checked_sets) == sorted(AWKWARD_NAMES)
    record(bad_inputs=len(AWKWARD_NAMES))


# --------------------------------------------------------------------------- generated numbers


def _number_texts() -> st.SearchStrategy[str]:
    floats = st.floats(allow_nan=True, allow_infinity=True).map(repr)
    huge = st.integers(min_value=-(2**200), max_value=2**200).map(str)
    small = st.integers(min_value=-5, max_value=300).map(str)
    odd = st.sampled_from(["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e309", "-1e309", "0x10", "1_000", "",
                           " ", "1e", "--", "abc", "1.5.2", "١٢", "0.0", "-0.0", "1e-320", "5e-324", "\u00bd", "+7"])
    return st.one_of(floats, huge, small, odd, st.text(max_size=8))


# (command before the option, the option, whether it is a float option, the command after it)
NUMERIC_OPTIONS = [
    (["train"], "--trials", False), (["train"], "--seed", False), (["train"], "--alpha", True),
    (["train"], "--workers", False),
    (["evaluate"], "--runs", False), (["evaluate"], "--trials", False), (["evaluate"], "--seed", False),
    (["evaluate", "--selector", "binary"], "--budget", True), (["evaluate"], "--tolerance", True),
    (["evaluate", "--rule", "deadline"], "--deadline-ms", True), (["evaluate", "--rule", "quality"], "--quality", True),
    (["reproduce", "--quick"], "--seed", False), (["reproduce", "--quick"], "--alpha", True),
    (["reproduce", "--quick"], "--tolerance", True), (["reproduce", "--quick"], "--runs", False),
    (["reproduce", "--quick"], "--train-trials", False), (["reproduce", "--quick"], "--workers", False),
    (["report"], "--workers", False),
    (["profiles", "show", "p"], "--class", False), (["profiles", "show", "p"], "--budget", True),
    (["simulate", "--process", "binary"], "--budget", True), (["simulate", "--process", "binary", "--budget", "7"], "--seed", False),
]


def _non_finite(text: str) -> bool:
    try:
        return not math.isfinite(float(text))
    except (ValueError, OverflowError):
        return False


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(spec=st.sampled_from(NUMERIC_OPTIONS), text=_number_texts())
def test_numeric_options_refuse_in_one_line(tmp_path: Path, spec: tuple[list[str], str, bool], text: str) -> None:
    """Any text for any numeric option: accepted, or refused in one line; never a traceback; a
    non-finite number never gets past the option's own check; nothing is written."""
    before, option, _is_float = spec
    db = tmp_path / "no" / "folder" / "x.db"  # valid values fail here, having done nothing
    result = invoke("--db", str(db), *before, f"{option}={text}")
    record(bad_inputs=1)
    if result.exit_code == 0:
        assert before[0] == "simulate" and "Traceback" not in result.output
        return
    line = one_error_line(result)
    assert result.exit_code == 2
    if _non_finite(text):
        assert "folder" not in line and "no database" not in line, line  # refused by the option check
        assert option in line or "learning." in line or "Invalid value" in line, line
    assert not (tmp_path / "no").exists()


SETTINGS = [(s.name, f.name) for s in fields(DEFAULT) for f in fields(getattr(DEFAULT, s.name))]
_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, -1, 1, 0.5, 1e300, -1e300, 2**63, 1e-300, 5e-324]),
    st.booleans(),
    st.text(max_size=6),
    st.lists(st.floats(allow_nan=True), max_size=3),
    st.lists(st.text(max_size=4), max_size=3),
    st.just({"x": 1}),
)


def _numbers_in(cfg: Any) -> list[tuple[str, float]]:
    out = []
    for s in fields(cfg):
        section = getattr(cfg, s.name)
        for f in fields(section):
            value = getattr(section, f.name)
            for v in value if isinstance(value, tuple) else (value,):
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    out.append((f"{s.name}.{f.name}", v))
    return out


@settings(max_examples=400, deadline=None)
@given(setting=st.sampled_from(SETTINGS), value=_values)
def test_every_config_value_is_checked(setting: tuple[str, str], value: Any) -> None:
    """Any value for any setting: refused with a message naming the setting, or accepted with
    every number finite (and no positive setting beyond MAX_SETTING)."""
    section, key = setting
    record(bad_inputs=1)
    try:
        cfg = from_mapping({section: {key: value}})
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith(f"{section}."), message
        assert key in message, message
        return
    for where, number in _numbers_in(cfg):
        assert math.isfinite(number), (where, number)
    v = getattr(getattr(cfg, section), key)
    if section in ("world", "perception", "processes") and isinstance(v, float) and not key.endswith("_edges"):
        assert v <= MAX_SETTING, (setting, v)  # physical settings: positive and at most 1e6


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(setting=st.sampled_from(SETTINGS), value=_values)
def test_config_files_through_the_cli(tmp_path: Path, setting: tuple[str, str], value: Any) -> None:
    """The same through `--config FILE`: one line naming the file and the key, nothing written."""
    section, key = setting
    config = tmp_path / "c.toml"
    config.write_text(f"[{section}]\n{key} = {any_toml_value(value)}\n")
    db = tmp_path / "none.db"
    result = invoke("--db", str(db), "evaluate", "--config", str(config), "--profiles", "p")
    record(bad_inputs=1)
    line = one_error_line(result)
    assert result.exit_code == 2
    try:
        from_mapping({section: {key: value}})
    except ConfigError as exc:
        assert line == f"error: {config}: {exc}"
    else:
        assert "no database at" in line  # the config was fine: the missing store is the error
    assert not db.exists()
