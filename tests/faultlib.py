"""A fault harness for delibctl, after the way SQLite tests itself: real processes, real kills.

A scenario is a delibctl command (``train``, ``evaluate``, ``reproduce --quick``, ``db upgrade``)
run as its own process with ``DELIBCTL_REPORT_SAVED=1``, so it says ``saved run=<id>
trial=<index>`` on stderr right after each trial's transaction commits. The harness kills it
with SIGKILL at a random moment (a random delay from the start, or a random fraction of a trial
after the k-th commit), then reopens the file and checks:

* ``PRAGMA integrity_check`` is ``ok`` (else the file counts as corrupted);
* every trial the process reported as saved is stored whole, and so is every other stored trial
  (``delibctl.store.check``: samples = cycles x scored arms, one acting sample per cycle,
  profiles equal to a replay of the samples, no NaN/inf) - nothing half-written;
* each run's stored trials are a prefix 0..k-1 (trials commit in order).

It then runs ``--resume`` (and kills that too, as many times as asked), and at the end compares
the finished store with an uninterrupted run of the same command: ``profiles export`` byte for
byte, each run's sorted (trial_index, seed, outcome, modelled_ms) and all its samples except
the wall-clock time, the profile snapshots, and every status ``completed``.

SIGINT and SIGTERM (:func:`interrupt_and_resume`) are sent at deterministic points instead: the
test hook ``DELIBCTL_TEST_HOLD_AFTER=N`` holds the process once it has committed N trials, and
the signal goes to its process group (a terminal's Ctrl-C, systemd) or to it alone. Beyond the
checks above: exit code 128 + N, exactly one line on stderr (no traceback), no process of its
group left, every unfinished run ``interrupted`` at once, and the resume command the line
prints is what is run next; the last time, verbatim, to the end.

A store is a SQLite file (a Path) or a PostgreSQL database (its URL, a str; tests/conftest.py
makes a fresh one per test): the readers below work on either, and what only a file has (the
integrity check, the WAL file a kill "in a commit" watches) is skipped for a server database.

Counts (kills survived, writers, bad inputs, samples lost, files corrupted) are kept in
:data:`COUNTS` and, when ``DELIBCTL_FAULT_REPORT=path`` is set, added to that JSON file.
"""

from __future__ import annotations

import json
import os
import random
import re
import shlex
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cliserver

REPO = Path(__file__).resolve().parents[1]
DB = Path | str  # a SQLite file, or the URL of a server database
SAVED = re.compile(r"^saved run=(\d+) trial=(\d+)$")
HELD = re.compile(r"^held (after \d+ committed trials|at \w+) \(DELIBCTL_TEST_HOLD_\w+\)$")  # the test hooks' stops
REPORT_ENV = "DELIBCTL_FAULT_REPORT"
COUNTS: Counter[str] = Counter()


# --------------------------------------------------------------------------- counts


def record(**counts: int) -> None:
    """Add to the suite's counts (and to $DELIBCTL_FAULT_REPORT's JSON file when set)."""
    COUNTS.update(counts)
    path = os.environ.get(REPORT_ENV)
    if not path:
        return
    target = Path(path)
    data: dict[str, int] = {}
    if target.exists():
        try:
            data = json.loads(target.read_text())
        except ValueError:
            data = {}
    for key, value in counts.items():
        data[key] = int(data.get(key, 0)) + int(value)
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, target)


# --------------------------------------------------------------------------- processes


def cli_env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    for var in ("DELIBCTL_DB", "DELIBCTL_STALE_S"):
        env.pop(var, None)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["DELIBCTL_REPORT_SAVED"] = "1"
    env.update(extra)
    return env


def command(db: DB, *args: str) -> list[str]:
    return [sys.executable, "-m", "delibctl", "--db", str(db), *args]


def _cwd(db: DB) -> Path | None:
    return db.parent if isinstance(db, Path) else None


def run_cli(db: DB, *args: str, timeout: float = 600, env: dict[str, str] | None = None,
            cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """The command as its own process (forked from the pre-imported server, tests/cliserver.py)."""
    return cliserver.run(command(db, *args), timeout=timeout, env=env or cli_env(), cwd=cwd or _cwd(db))


class Proc:
    """A delibctl process whose stderr is read as it comes: the trials it says it saved, and when."""

    def __init__(self, db: DB, args: Sequence[str], *, env: dict[str, str] | None = None, nice: int = 0) -> None:
        """``nice``: the process's niceness, for one that only has to stay alive and at work
        beside the test's other commands (a learner holding its set): it then takes the cores
        the suite's other workers leave idle, not their share."""
        self.args = list(args)
        self.started = time.monotonic()

        # terminal: SIGINT and SIGTERM at their defaults, as a command typed at a terminal has
        # them. A test run started in the background of a non-interactive shell (a CI script's
        # `cmd &`, nohup) inherits SIGINT ignored, which delibctl rightly keeps ignored: the
        # tests' SIGINT stops would then never land, and the test would hang.
        self.popen = cliserver.popen(
            command(db, *args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=env or cli_env(), cwd=_cwd(db), new_session=True, nice=nice, terminal=True,
        )
        self.saved: list[tuple[int, int]] = []
        self.saved_at: list[float] = []
        self.err_lines: list[str] = []
        self.all_err: list[str] = []  # every line, the hooks' too
        self.out_chunks: list[str] = []
        self.killed = False
        self.held = False
        self._cond = threading.Condition()
        self._threads = [
            threading.Thread(target=self._read_err, daemon=True),
            threading.Thread(target=self._read_out, daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _read_err(self) -> None:
        assert self.popen.stderr is not None
        for line in self.popen.stderr:
            line = line.rstrip("\n")
            with self._cond:
                self.all_err.append(line)
                m = SAVED.match(line)
                if m:
                    self.saved.append((int(m.group(1)), int(m.group(2))))
                    self.saved_at.append(time.monotonic())
                elif HELD.match(line):
                    self.held = True
                else:
                    self.err_lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def _read_out(self) -> None:
        assert self.popen.stdout is not None
        for chunk in self.popen.stdout:
            self.out_chunks.append(chunk)

    def _wait_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Until ``done()`` (True), or the process has ended and said all it will, or timeout (False)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not done():
                if self.popen.poll() is not None and not self._threads[0].is_alive():
                    return False
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.05))
            return True

    def wait_saved(self, n: int, timeout: float) -> bool:
        """Until the process has reported ``n`` saved trials (True) or ended / timed out (False)."""
        return self._wait_until(lambda: len(self.saved) >= n, timeout)

    def wait_held(self, timeout: float) -> bool:
        """Until a test hook holds the process (True) or it ends / times out (False)."""
        return self._wait_until(lambda: self.held, timeout)

    def signal(self, signum: int, *, group: bool) -> None:
        """Send ``signum`` to the process's group (as a terminal's Ctrl-C does) or to it alone."""
        if group:
            os.killpg(self.popen.pid, signum)
        else:
            os.kill(self.popen.pid, signum)

    def group_left(self) -> bool:
        """Whether any process of its group (a worker) is still there after it ended."""
        try:
            os.killpg(self.popen.pid, 0)
        except ProcessLookupError:
            return False
        return True

    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill(self) -> bool:
        """SIGKILL the process (and its group); True if it was still running."""
        was_alive = self.alive()
        if was_alive:
            try:
                os.killpg(self.popen.pid, signal.SIGKILL)
            except ProcessLookupError:
                was_alive = False
        self.wait()
        self.killed = was_alive and self.popen.returncode == -signal.SIGKILL
        return self.killed

    def wait(self, timeout: float = 600) -> int:
        try:
            self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait()
            raise
        for t in self._threads:
            t.join(10)
        return self.popen.returncode

    @property
    def stdout(self) -> str:
        return "".join(self.out_chunks)

    @property
    def stderr(self) -> str:
        return "\n".join(self.err_lines)

    def trial_interval(self, default: float = 0.2) -> float:
        gaps = [b - a for a, b in zip(self.saved_at, self.saved_at[1:])]
        return sum(gaps) / len(gaps) if gaps else default


# --------------------------------------------------------------------------- reading a store


def url_of(db: DB) -> str:
    return f"sqlite:///{db}" if isinstance(db, Path) else db


def rows(db: DB, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
    """The rows of a query on either kind of store (support.rows: through SQLAlchemy)."""
    from support import rows as read

    return read(db, sql, params)


def reset_server(url: str) -> None:
    """Empty a server database (a fresh store, as deleting the file is for SQLite)."""
    from sqlalchemy import create_engine
    from sqlalchemy.pool import NullPool

    engine = create_engine(url, poolclass=NullPool)
    try:
        with engine.begin() as conn:
            conn.exec_driver_sql("DROP SCHEMA public CASCADE")
            conn.exec_driver_sql("CREATE SCHEMA public")
    finally:
        engine.dispose()


def has_tables(db: DB) -> bool:
    if not isinstance(db, Path):
        return bool(rows(db, "SELECT count(*) FROM information_schema.tables WHERE table_schema = 'public'")[0][0])
    if not db.exists():
        return False
    con = sqlite3.connect(db)
    try:
        return bool(con.execute("SELECT count(*) FROM sqlite_master WHERE type = 'table'").fetchone()[0])
    finally:
        con.close()


def integrity(db: DB) -> str:
    if not isinstance(db, Path):
        return "ok"  # a server keeps its own pages: no file to check
    con = sqlite3.connect(db)
    try:
        return "; ".join(r[0] for r in con.execute("PRAGMA integrity_check"))
    except sqlite3.DatabaseError as exc:
        return f"not a database ({exc})"
    finally:
        con.close()


def study_exists(db: DB, name: str) -> bool:
    if not has_tables(db):
        return False
    try:
        return rows(db, "SELECT count(*) FROM studies WHERE name = ?", (name,))[0][0] > 0
    except Exception as exc:  # schema not built yet (sqlite3's or the server's "no such table")
        if "studies" in str(exc):
            return False
        raise


def stored_trials(db: DB) -> dict[int, list[int]]:
    """run id -> its stored trial indices, sorted."""
    out: dict[int, list[int]] = {}
    for run_id, index in rows(db, "SELECT run_id, trial_index FROM trials ORDER BY run_id, trial_index"):
        out.setdefault(run_id, []).append(index)
    return out


def results(db: DB) -> dict[str, Any]:
    """Everything a run computed, by run name, without row ids, timestamps or wall-clock times.

    (Compared across kinds of store, a PostgreSQL boolean True equals SQLite's 1 and -0.0
    equals 0.0, so the rows compare equal as Python values.)"""
    runs = {}
    for run_id, name, status in rows(db, "SELECT id, name, status FROM runs ORDER BY id"):
        trials = sorted(rows(db,
            "SELECT trial_index, seed, outcome, modelled_ms, duration_s, steps, extra_steps, cycles "
            "FROM trials WHERE run_id = ?", (run_id,)))
        samples = rows(db,
            "SELECT t.trial_index, s.cycle, s.problem_class, s.process, s.budget_ms, s.error, s.reward, "
            "s.modelled_ms, s.exploration, s.acted FROM samples s JOIN trials t ON t.id = s.trial_id "
            "WHERE t.run_id = ? ORDER BY t.trial_index, s.id", (run_id,))
        runs[name] = {"status": status, "trials": trials, "samples": samples}
    # Sorted here, not by ORDER BY: Python's order of strings is SQLite's (code points), and
    # a server's collation may differ.
    snaps = sorted(rows(db,
        "SELECT p.name, n.label, n.trials_done, e.problem_class, e.process, e.budget_ms, e.q, e.count "
        "FROM snapshot_entries e JOIN profile_snapshots n ON n.id = e.snapshot_id "
        "JOIN profile_sets p ON p.id = n.set_id"))
    studies = dict(rows(db, "SELECT name, status FROM studies"))
    return {"runs": runs, "snapshots": snaps, "studies": studies}


def export_profiles(db: DB, name: str) -> bytes:
    """``delibctl profiles export NAME --format json``, in process (the same code as the CLI)."""
    from typer.testing import CliRunner

    from delibctl.cli.app import app

    result = CliRunner().invoke(app, ["--db", str(db), "profiles", "export", name, "--format", "json"])
    assert result.exit_code == 0, result.output
    return result.stdout_bytes


def sample_multiset(res: dict[str, Any]) -> Counter[tuple[Any, ...]]:
    return Counter((run, *s) for run, r in res["runs"].items() for s in r["samples"])


# --------------------------------------------------------------------------- one kill, checked


@dataclass
class Scenario:
    """A command that commits trials, with how to start it fresh and how to resume it."""

    label: str
    fresh: list[str]
    resume: list[str]
    study: str  # the study whose existence means: resume
    profile_sets: tuple[str, ...] = ()  # sets its runs learn into (db check must replay them)
    trials: int = 10  # about how many trials it commits in all

    def args(self, db: DB) -> list[str]:
        return self.resume if study_exists(db, self.study) else self.fresh


@dataclass
class Tally:
    kills: int = 0
    kills_before_first_save: int = 0
    reported_saved: int = 0
    trials_checked: int = 0
    corrupted: int = 0
    samples_lost: int = 0
    completions: int = 0
    problems: list[str] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    modes: Counter[str] = field(default_factory=Counter)

    def fail(self, message: str) -> None:
        self.problems.append(message)


def check_after_kill(db: DB, proc: Proc, scenario: Scenario, tally: Tally) -> None:
    """What must hold whenever a delibctl process has just died."""
    if not has_tables(db):
        if proc.saved:
            tally.fail(f"{scenario.label}: {len(proc.saved)} trials reported saved but the store has no tables")
        return
    state = integrity(db)
    if state != "ok":
        tally.corrupted += 1
        tally.fail(f"{scenario.label}: integrity_check after a kill: {state}")
        return
    from delibctl.store.check import check_database

    report = check_database(url_of(db))
    for v in report.violations:
        if "no delibctl data" in v:  # killed while the empty schema was being built: nothing stored
            continue
        tally.fail(f"{scenario.label}: db check after a kill: {v}")
    for name in scenario.profile_sets:
        if name in report.skipped_sets:
            tally.fail(f"{scenario.label}: profile set {name!r} is not a replay of its samples after a kill")
    stored = stored_trials(db)
    for run_id, index in proc.saved:
        if index not in stored.get(run_id, []):
            tally.fail(f"{scenario.label}: run {run_id} trial {index} was reported saved but is not stored")
    for run_id, indices in stored.items():
        if indices != list(range(len(indices))):
            tally.fail(f"{scenario.label}: run {run_id} stores trials {indices}, not a prefix")
    tally.reported_saved += len(proc.saved)
    tally.trials_checked += report.counts.get("trials", 0)


def _wal_state(db: DB) -> tuple[int, int]:
    try:
        st = os.stat(f"{db}-wal")
    except FileNotFoundError:
        return (-1, -1)
    return (st.st_size, st.st_mtime_ns)


def kill_somewhere(proc: Proc, db: DB, rng: random.Random, remaining: int, startup_s: float) -> str:
    """Kill ``proc`` at a random point; returns how the point was chosen.

    * ``start-up``: a random delay from the start (imports, schema creation, the first trial);
    * ``between commits``: a random fraction of a trial after its k-th commit (k up to the
      trials left, so some kills land after the last commit, before the run is marked done);
    * ``in a commit``: after its k-th commit, the moment the WAL file next changes (the next
      transaction's pages being written), polled every 0.2 ms. A server database has no WAL
      file to watch: there the kill comes a random fraction of 1/20 of a trial after the
      commit, where the next transaction is being sent.
    """
    u = rng.random()
    if u < 0.2:
        mode = "start-up"
        time.sleep(rng.uniform(0.0, startup_s * 1.2))
    else:
        mode = "between commits" if u < 0.6 else "in a commit"
        k = rng.randint(1, max(1, remaining))
        if not proc.wait_saved(k, timeout=300):
            return mode  # it finished (or failed) first
        if mode == "between commits":
            time.sleep(rng.uniform(0.0, 1.5 * proc.trial_interval()))
        elif not isinstance(db, Path):
            mode = "just after a commit"
            time.sleep(rng.uniform(0.0, proc.trial_interval() / 20))
        else:
            before = _wal_state(db)
            wait_for(lambda: _wal_state(db) != before or not proc.alive(), 30, every=0.0002)
    proc.kill()
    return mode


def crash_and_resume(db: DB, scenario: Scenario, kills: int, rng: random.Random,
                     reference: Callable[[], Path], *, startup_s: float = 2.5) -> Tally:
    """Start / resume ``scenario`` and kill it until ``kills`` kills have happened, checking the
    store after each one; every time it gets to finish, the store is compared with the
    uninterrupted ``reference()`` and a fresh store is started. Returns the tally."""
    tally = Tally()
    attempts = 0
    while attempts < kills * 4 + 4:
        attempts += 1
        last = tally.kills >= kills
        proc = Proc(db, scenario.args(db))
        if not last:
            done = sum(len(v) for v in stored_trials(db).values()) if has_tables(db) and study_exists(db, scenario.study) else 0
            mode = kill_somewhere(proc, db, rng, scenario.trials - done, startup_s)
        if proc.killed:
            tally.kills += 1
            tally.modes[mode] += 1
            tally.kills_before_first_save += not proc.saved
            check_after_kill(db, proc, scenario, tally)
            tally.log.append(f"kill {tally.kills} ({mode}) after {time.monotonic() - proc.started:.2f} s, "
                             f"{len(proc.saved)} trials saved by this process, {proc.args[:2]}")
            continue
        code = proc.wait()
        if code != 0:
            tally.fail(f"{scenario.label}: {proc.args} exited {code}: {proc.stderr[-2000:]}")
            return tally
        problems, lost = compare_with_reference(db, reference(), scenario)
        tally.problems.extend(problems)
        tally.samples_lost += lost
        tally.completions += 1
        tally.log.append(f"finished and identical to the uninterrupted run ({proc.args[:2]})")
        if last:
            return tally
        if not isinstance(db, Path):
            reset_server(db)
            continue
        for f in [db, *db.parent.glob(db.name + "-*")]:
            f.unlink(missing_ok=True)
    tally.fail(f"{scenario.label}: only {tally.kills} of {kills} kills landed in {attempts} attempts")
    return tally


# --------------------------------------------------------------------------- SIGINT and SIGTERM

HOLD_ENV = "DELIBCTL_TEST_HOLD_AFTER"  # experiments/batch.py's test hook
LINE = re.compile(r"^interrupted: (\d+) of (\d+) trials of (?:batch|study) .+ are saved; resume with: (delibctl .+)$")
NEVER_STALE = {"DELIBCTL_STALE_S": "1000000000"}  # statuses seen are never the stale-run timeout's


@dataclass(frozen=True)
class Stop:
    """A signal at a deterministic point: once the process has committed ``after`` trials of a
    batch (the test hook holds it there), to its process group or to it alone."""

    signum: int
    after: int
    group: bool = True

    def __str__(self) -> str:
        return f"{signal.Signals(self.signum).name} to its {'group' if self.group else 'process'} after {self.after}"


def with_workers(args: Sequence[str], workers: int) -> list[str]:
    out = list(args)
    out[out.index("--workers") + 1] = str(workers)
    return out


def statuses(db: DB) -> dict[str, str]:
    return {name: r["status"] for name, r in results(db)["runs"].items()}


def check_after_signal(db: DB, proc: Proc, scenario: Scenario, stop: Stop, tally: Tally) -> list[str] | None:
    """What must hold once a signalled delibctl has exited; returns the resume command it printed
    (as words after ``delibctl``), or None when something is wrong (said in ``tally``)."""
    where = f"{scenario.label}, {stop}"
    code = proc.popen.returncode
    before = len(tally.problems)
    problems = []
    if code != 128 + stop.signum:
        problems.append(f"exit code {code}, not {128 + stop.signum}")
    if any("Traceback" in line for line in proc.all_err):
        problems.append("a traceback on stderr")
    if len(proc.err_lines) != 1:
        problems.append(f"{len(proc.err_lines)} lines on stderr, not one")
    if proc.group_left():
        problems.append("a process of its group outlived it")
    found = statuses(db)
    if sorted(found.values()).count("interrupted") != 1 or set(found.values()) - {"completed", "interrupted"}:
        problems.append(f"run statuses {found}: one interrupted, the others completed, expected")
    still = sorted(name for name, status in rows(db, "SELECT name, status FROM studies") if status == "running")
    if still:  # issue 28: a batch (or study) said running forever after its process stopped
        problems.append(f"{', '.join(still)} still marked running after the signal")
    check_after_kill(db, proc, scenario, tally)
    m = LINE.match(proc.err_lines[-1]) if proc.err_lines else None
    stored = sum(len(v) for v in stored_trials(db).values())
    if m is None:
        problems.append(f"stderr {proc.err_lines!r} is not the interrupt's line")
    elif (int(m.group(1)), int(m.group(2))) != (stored, scenario.trials):
        problems.append(f"the line says {m.group(1)} of {m.group(2)} trials saved; {stored} of {scenario.trials} are")
    words = shlex.split(m.group(3)) if m else []
    if m and words[:3] != ["delibctl", "--db", str(db)]:
        problems.append(f"the resume command {m.group(3)!r} does not name the store")
    for p in problems:
        tally.fail(f"{where}: {p}: {proc.stderr[-1500:]}")
    tally.log.append(f"{stop}: exit {code}, {stored} trials stored, {proc.err_lines[-1] if proc.err_lines else ''}")
    return words[3:] if len(tally.problems) == before else None


def interrupt_and_resume(db: DB, scenario: Scenario, stops: Sequence[Stop], reference: Callable[[], Path], *,
                         workers: int) -> Tally:
    """Start ``scenario`` with ``workers`` and stop it with each of ``stops`` in turn, each time
    checking the store and what the process said and running next the resume command it
    printed; then run the last one verbatim and compare the store with ``reference()``."""
    tally = Tally()
    args = with_workers(scenario.fresh, workers)
    resume: list[str] | None = None
    for stop in stops:
        proc = Proc(db, args, env=cli_env(**{HOLD_ENV: str(stop.after)}))
        if not proc.wait_held(300):
            proc.wait()
            tally.fail(f"{scenario.label}, {stop}: never held (exit {proc.popen.returncode}): {proc.stderr[-1500:]}")
            return tally
        proc.signal(stop.signum, group=stop.group)
        proc.wait()
        tally.kills += 1
        tally.modes[signal.Signals(stop.signum).name] += 1
        resume = check_after_signal(db, proc, scenario, stop, tally)
        if resume is None:
            return tally
        if stop is stops[0]:  # what a user sees: `runs list`, which marks stale runs first
            listed = run_cli(db, "runs", "list", "--json", env=cli_env(**NEVER_STALE))
            if listed.returncode != 0 or {r["name"]: r["status"] for r in json.loads(listed.stdout)} != statuses(db):
                tally.fail(f"{scenario.label}, {stop}: `runs list` shows {listed.stdout or listed.stderr}")
        args = [*resume, "--workers", str(workers), "--json"]  # the printed command, quiet
    assert resume is not None
    done = run_cli(db, *resume)  # verbatim: `delibctl --db DB ...` as printed
    if done.returncode != 0:
        tally.fail(f"{scenario.label}: the printed resume command exited {done.returncode}: {done.stderr[-1500:]}")
        return tally
    problems, lost = compare_with_reference(db, reference(), scenario)
    tally.problems.extend(problems)
    tally.samples_lost += lost
    tally.completions += 1
    tally.log.append("the printed command finished it, identical to the uninterrupted run")
    return tally


def compare_with_reference(db: DB, ref: Path, scenario: Scenario) -> tuple[list[str], int]:
    """(differences, samples lost) between a killed-and-resumed store and an uninterrupted one."""
    problems: list[str] = []
    got, want = results(db), results(ref)
    lost = sum((sample_multiset(want) - sample_multiset(got)).values())
    extra = sum((sample_multiset(got) - sample_multiset(want)).values())
    if lost or extra:
        problems.append(f"{scenario.label}: {lost} samples lost, {extra} extra against the uninterrupted run")
    if set(got["runs"]) != set(want["runs"]):
        problems.append(f"{scenario.label}: runs {sorted(got['runs'])} != {sorted(want['runs'])}")
    for name, w in want["runs"].items():
        g = got["runs"].get(name)
        if g is None:
            continue
        if g["trials"] != w["trials"]:
            problems.append(f"{scenario.label}: run {name!r}: trials differ from the uninterrupted run")
        if g["samples"] != w["samples"]:
            problems.append(f"{scenario.label}: run {name!r}: samples differ from the uninterrupted run")
        if g["status"] != "completed":
            problems.append(f"{scenario.label}: run {name!r} ends {g['status']}")
    if got["snapshots"] != want["snapshots"]:
        problems.append(f"{scenario.label}: profile snapshots differ from the uninterrupted run")
    if got["studies"] != want["studies"] or set(got["studies"].values()) != {"completed"}:
        problems.append(f"{scenario.label}: studies {got['studies']} != {want['studies']}")
    for name in scenario.profile_sets:
        if export_profiles(db, name) != export_profiles(ref, name):
            problems.append(f"{scenario.label}: `profiles export {name}` differs from the uninterrupted run")
    return problems, lost


# --------------------------------------------------------------------------- schema revision 0001


def at_revision(path: Path, revision: str) -> None:
    """A database built by running the migrations only up to ``revision``."""
    from alembic import command as alembic_command
    from sqlalchemy import create_engine

    from delibctl.store import versions

    engine = create_engine(url_of(path))
    with engine.begin() as conn:
        cfg = versions.alembic_config()
        cfg.attributes["connection"] = conn
        alembic_command.upgrade(cfg, revision)
    engine.dispose()


def fill_revision_0001(path: Path, *, trials: int, cycles: int, seed: int = 7) -> dict[str, int]:
    """Fill a revision-0001 store with consistent data (so `db check` holds once upgraded):
    evaluation runs of one acting sample per cycle, and a training run whose profile set equals
    the replay of its samples. Returns row counts."""
    from delibctl.config import DEFAULT
    from delibctl.coordination.profiles import ProfileTable

    rng = random.Random(seed)
    config = json.dumps({"format": "delibctl-batch/1", "config": DEFAULT.to_dict()})
    stamp = "2024-01-01 00:00:00.000000"
    con = sqlite3.connect(path)
    con.execute("INSERT INTO studies (id, name, config_json, seed, status, created_at, updated_at) "
                "VALUES (1, 'old-study', ?, 1, 'completed', ?, ?)", (config, stamp, stamp))
    runs = [(1, "old-train", "train", "binary", "binary", "old", 1), (2, "old-eval", "evaluate", "random", None, None, 0)]
    per_run = {1: max(1, trials // 10), 2: trials}
    for rid, name, kind, selector, process, pset, learn in runs:
        con.execute(
            "INSERT INTO runs (id, name, study_id, kind, selector, process, profile_set, learn, config_json, seed, "
            "run_index, trials_planned, package_version, status, created_at, updated_at) "
            "VALUES (?, ?, 1, ?, ?, ?, ?, ?, ?, 1, 0, ?, '0.0.1', 'completed', ?, ?)",
            (rid, name, kind, selector, process, pset, learn, config, per_run[rid], stamp, stamp))
    table = ProfileTable()
    trial_id = 0
    trial_rows, sample_rows = [], []
    for rid, *_ in runs:
        for index in range(per_run[rid]):
            trial_id += 1
            trial_rows.append((trial_id, rid, index, rng.randrange(2**62), "intercepted", 1.5, 1500, 0, 10.0 * cycles, cycles))
            for k in range(cycles):
                cls = rng.randrange(72)
                process, budget = ("binary", 10.0) if rid == 1 else rng.choice(
                    [("binary", 10.0), ("qualitative", 20.0), ("quantitative", 100.0)])
                error = rng.random() * 0.5
                sample_rows.append((trial_id, k, cls, process, budget, error, -error, budget, 0.25, 0, 1))
                if rid == 1:
                    table.learn(cls, process, budget, error, DEFAULT.learning.alpha)
    con.executemany("INSERT INTO trials (id, run_id, trial_index, seed, outcome, duration_s, steps, extra_steps, "
                    "modelled_ms, cycles) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", trial_rows)
    con.executemany("INSERT INTO samples (trial_id, cycle, problem_class, process, budget_ms, error, reward, "
                    "modelled_ms, wall_ms, exploration, acted) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", sample_rows)
    con.execute("INSERT INTO profile_sets (id, name, created_at, updated_at, alpha) VALUES (1, 'old', ?, ?, ?)",
                (stamp, stamp, DEFAULT.learning.alpha))
    con.executemany("INSERT INTO profiles (set_id, problem_class, process, budget_ms, q, count) VALUES (1, ?, ?, ?, ?, ?)",
                    [(c, d, t, p.q, p.count) for (c, d, t), p in table])
    con.commit()
    con.close()
    return {"trials": len(trial_rows), "samples": len(sample_rows), "profiles": len(table)}


# Columns later revisions added (an upgrade fills them with NULL): left out of table_digest.
ADDED_COLUMNS = {"runs": {"heartbeat_at", "provenance_json",
                          "source_run_id"},  # revision 0011: NULL, the run's trials are its own
                 "trials": {"touched", "goal_bound", "reachable"},
                 "profile_sets": {"layout_json", "knowledge_digest"},  # revision 0005: filled by the upgrade
                 "samples": {"propensity", "features_json"},  # revision 0010: NULL, not recorded
                 "studies": {"kind", "parent_id",  # revision 0008: filled by the upgrade
                             "tags_json", "note", "archived_at"},  # revision 0009: NULL, not recorded
                 }


def _columns(db: DB, table: str) -> list[str]:
    if isinstance(db, Path):
        return [r[1] for r in rows(db, f"PRAGMA table_info({table})")]
    return [r[0] for r in rows(db, "SELECT column_name FROM information_schema.columns WHERE table_schema = 'public' "
                                   "AND table_name = ? ORDER BY ordinal_position", (table,))]


def table_digest(db: DB) -> dict[str, Any]:
    """The data of every table in the columns common to every revision (what an upgrade must keep)."""
    out: dict[str, Any] = {}
    for table in ("studies", "runs", "trials", "samples", "profile_sets", "profiles", "profile_snapshots",
                  "snapshot_entries", "knowledge"):
        added = ADDED_COLUMNS.get(table, set())
        cols = [c for c in _columns(db, table) if c not in added]
        out[table] = hash(tuple(rows(db, f"SELECT {', '.join(cols)} FROM {table} ORDER BY 1")))
    return out


def revision(db: DB) -> str | None:
    found = rows(db, "SELECT version_num FROM delibctl_schema_version")
    return found[0][0] if found else None


def copy_db(src: Path, dst: Path) -> None:
    shutil.copyfile(src, dst)
    for suffix in ("-wal", "-shm"):
        extra = Path(f"{src}{suffix}")
        if extra.exists():
            shutil.copyfile(extra, Path(f"{dst}{suffix}"))


def wait_for(predicate: Callable[[], bool], timeout: float, every: float = 0.002) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(every)
    return False
